# Parameters the thesis does not give for the 3D quadruped, added by this project
# (docs/model.md, "The three-dimensional quadruped"). None is tuned to reach a distance.
source: project decisions (docs/model.md)
parameters:
  c: 0.25           # m, lateral half-spacing of the hips (as the planar quadruped)
  h: 0.1            # m, hips below the centre of gravity: a body about 0.2 m thick
  g: 9.81           # m/s^2
  I_w: 0.2          # kg m^2, link inertia: the leg's I_yy of Table 4.6 (Table 4.6 gives no I_w)
  m_link: 0.8333    # kg, each link: complete leg as a uniform rod about the hip, I_yy = m L^2/3
  mu_f: 0.7         # -, foot-ground friction coefficient (as the planar models)
  v_reg: 0.01       # m/s, friction regularisation speed (as the planar models)
  swing_lift: 0.05  # m, the suspension's rest length shortens by this much while a leg swings
  hysteresis: 0.02  # rad, contact switching hysteresis on Link1 (as the planar models)
  quaternion_gain: 1.0   # 1/s, pulls the orientation quaternion back to unit norm
