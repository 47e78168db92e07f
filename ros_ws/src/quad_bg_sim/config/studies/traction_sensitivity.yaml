# How distance and slip depend on the traction parameters (config/planar_contact.yaml: the
# foot-ground friction coefficient mu_f and the friction law's regularisation speed v_reg) and
# on the joint-servo gains (quad_gait config/servo.yaml), for the trot, pace and bound of the
# planar quadruped. A Latin hypercube of 32 points per gait, 5 s runs (96 runs: about 30 s on
# two cores). docs/studies.md has the results.
#
#   sweep traction_sensitivity.yaml --out out/traction --plot
name: traction_sensitivity
model: quad
gait: [trot, pace, bound]
duration: 5.0
parameters:
  # Rubber on wet stone (0.3) to rubber on dry concrete (1.0); the table's is 0.7.
  mu_f: {distribution: uniform, low: 0.3, high: 1.0}
  # The speed below which a foot counts as sticking, 2 mm/s to 5 cm/s (the table's 1 cm/s).
  v_reg: {distribution: loguniform, low: 0.002, high: 0.05}
  # The servo's bandwidth, rad/s: 130 is the default; above about 200 the sampled loop loses
  # its margins (config/servo.yaml).
  servo.natural_frequency: {distribution: uniform, low: 80.0, high: 170.0}
  servo.damping_ratio: {distribution: uniform, low: 0.5, high: 1.0}
design: lhs
samples: 32
seed: 16
metrics: [distance_x_m, slip_mean_mps, mean_speed_mps, cost_of_transport, drift_y_m,
          energy_J.positive, energy_balance_rel]
