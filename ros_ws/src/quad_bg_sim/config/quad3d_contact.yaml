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
  swing_lift: 0.13  # m, rest-length shortening in swing: the schedules' reach range, 0.598 - 0.469
  lift_time: 0.02   # s, the lift's time constant: a tenth of the shortest stance (0.2 s)
  pad_depth: 0.001  # m, the pad's rounded face comes into full contact over it (C1 force law)
  K_pad: 2.0e+6     # N/m, rubber foot pad in series with the suspension (E 4 MPa, 50 cm^2, 1 cm)
  hysteresis: 0.02  # rad, contact switching hysteresis on Link1 (as the planar models)
  quaternion_gain: 1.0   # 1/s, pulls the orientation quaternion back to unit norm
