# Parameters the thesis does not give, added by this project for the planar walking models
# (docs/model.md explains each). None is tuned to reach a distance.
source: project decisions (docs/model.md, "Ground contact")
parameters:
  c: 0.25           # m, lateral half-spacing of the quadruped's feet: a 1 m body about 0.5 m wide
  g: 9.81           # m/s^2
  mu_f: 0.7         # -, foot-ground friction coefficient: rubber foot on concrete or asphalt
  v_reg: 0.01       # m/s, friction regularisation speed: 1 cm/s counts as sticking
  delta: 0.0        # rad, front-leg turning angle (0 = straight walking, thesis §3.4)
  hysteresis: 0.02  # rad, Link1 must move back this far from an extreme before the leg switches
