# The gait-parameter optimisation of the quad trot (issue 16): which step period and joint-servo
# gains walk farthest per joule of electrical energy in 10 s. `optimise` searches the intervals
# below with Optuna (TPE); `sweep` runs the same file as a 20-point Latin hypercube. Nominal (the
# thesis' gait): the knot table's 1 s step, servo.yaml's 130 rad/s and 0.7.
#   optimise ros_ws/src/quad_bg_sim/config/studies/trot_optimisation.yaml --trials 96
# Results: docs/studies.md, "Study 3".
name: trot_optimisation
model: quad
gait: trot
duration: 10.0
parameters:
  gait.step_period: {from: 0.6, to: 1.6, steps: 5}          # s per step (nominal 1.0)
  servo.natural_frequency: {from: 80.0, to: 180.0, steps: 5}  # rad/s (nominal 130)
  servo.damping_ratio: {from: 0.4, to: 1.2, steps: 5}        # - (nominal 0.7)
design: lhs
samples: 20
seed: 16
metrics: [distance_x_m, mean_speed_mps, energy_J.positive, cost_of_transport, slip_mean_mps,
          distance_per_joule_m_per_J, energy_balance_rel]
objective: {maximise: distance_per_joule_m_per_J}
