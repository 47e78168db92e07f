# Physical range of every plant parameter of the tables (table_*.yaml, planar_contact.yaml,
# quad3d_contact.yaml; names as MODEL.md §12 and the tables spell them, nested groups flattened
# with underscores). A parameter file may name only parameters listed here (and, for a model,
# only those of the model's own tables); a value outside its range is refused, naming the
# parameter, the value, the range and where it came from (file, --set or parameter_overrides).
#
# range: '(a, b)' open, '[a, b]' closed, mixed allowed; inf for unbounded. The bounds are
# physics, not tuning: masses, inertias and lengths > 0; stiffnesses, dampings, resistances
# and friction >= 0; > 0 where a model divides by the parameter (C_m in R_sh = 1/C_m, v_reg in
# the friction law's sqrt, lift_time, pad_depth, K_pad in the pad-suspension series law).
# Every value must also be finite. Names may be fnmatch patterns (quote them).
source: project decisions (reviewed against MODEL.md §2-§4, §12 and models/*.py)
parameters:
  C_m: {range: '(0, inf)', unit: F, description: "motor capacitance with a differentiator; enters as the shunt R_sh = 1/C_m"}
  lambda: {range: '(-inf, inf)', unit: '-', description: "thesis differentiability constant; NOT USED by any model (kept for the record, MODEL.md §3)"}
  I_m: {range: '(0, inf)', unit: kg m^2, description: rotor inertia of each motor}
  I_w: {range: '(0, inf)', unit: kg m^2, description: inertia of each link}
  I_b: {range: '(0, inf)', unit: kg m^2, description: body yaw inertia (planar models)}
  I_bx: {range: '(0, inf)', unit: kg m^2, description: body roll inertia (3D)}
  I_by: {range: '(0, inf)', unit: kg m^2, description: body pitch inertia (3D)}
  I_bz: {range: '(0, inf)', unit: kg m^2, description: body yaw inertia (3D)}
  I_leg_xx: {range: '(0, inf)', unit: kg m^2, description: "leg inertia about x (Table 4.6; not used: the legs swing about y only)"}
  I_leg_yy: {range: '(0, inf)', unit: kg m^2, description: leg inertia about y (Table 4.6)}
  I_leg_zz: {range: '(0, inf)', unit: kg m^2, description: "leg inertia about z (Table 4.6; not used)"}
  K_1: {range: '[0, inf)', unit: N m/rad, description: knee spring stiffness}
  R_m: {range: '[0, inf)', unit: ohm, description: armature resistance of each motor}
  L_leg: {range: '(0, inf)', unit: m, description: "complete leg length, L1 = L2 = L_leg/2"}
  'K_m_*_link[12]': {range: '[0, inf)', unit: N m s/rad, description: "rotor-to-link damping b = K_m (thesis K_m with a differentiator)"}
  'mu_*_link[12]': {range: '(0, inf)', unit: N m/A, description: "gyrator modulus (motor constant); positive: the servo's sign convention"}
  l1: {range: '[0, inf)', unit: m, description: front hips ahead of the centre of gravity}
  l2: {range: '[0, inf)', unit: m, description: rear hips behind the centre of gravity}
  M_b: {range: '(0, inf)', unit: kg, description: body mass}
  K_f1: {range: '[0, inf)', unit: N/m, description: front suspension stiffness}
  R_f: {range: '[0, inf)', unit: N s/m, description: front suspension damping}
  K_r1: {range: '[0, inf)', unit: N/m, description: rear suspension stiffness}
  R_r: {range: '[0, inf)', unit: N s/m, description: rear suspension damping}
  c: {range: '[0, inf)', unit: m, description: lateral half-spacing of the feet or hips}
  h: {range: '[0, inf)', unit: m, description: hips below the centre of gravity (3D)}
  g: {range: '[0, inf)', unit: m/s^2, description: gravitational acceleration (downwards)}
  m_link: {range: '(0, inf)', unit: kg, description: mass of each link (3D)}
  mu_f: {range: '[0, inf)', unit: '-', description: foot-ground friction coefficient}
  v_reg: {range: '(0, inf)', unit: m/s, description: "friction regularisation speed (the friction law divides by sqrt(v^2 + v_reg^2))"}
  delta: {range: '[-1.5708, 1.5708]', unit: rad, description: "front-leg turning angle (beyond +-pi/2 the leg points backwards)"}
  hysteresis: {range: '[0, inf)', unit: rad, description: contact switching hysteresis on Link1}
  swing_lift: {range: '[0, inf)', unit: m, description: rest-length shortening in swing (3D)}
  lift_time: {range: '(0, inf)', unit: s, description: "time constant of the lift (the lift rate divides by it)"}
  pad_depth: {range: '(0, inf)', unit: m, description: "depth over which the pad comes into full contact (the force law divides by it)"}
  K_pad: {range: '(0, inf)', unit: N/m, description: "foot pad stiffness, in series with the suspension (K K_pad/(K + K_pad))"}
  quaternion_gain: {range: '[0, inf)', unit: 1/s, description: pull of the orientation quaternion back to unit norm}
