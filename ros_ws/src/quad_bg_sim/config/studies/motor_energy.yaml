# The motor constants' effect on the electrical energy of a trot: the armature resistance R_m
# (thesis Table 3.3: 0.1 ohm) and the motor constant (motor.mu_scale multiplies every gyrator
# modulus mu_*_link*, 0.64-2.1 N m/A in the table). Today more than 99.9 % of the energy is
# I2R loss (i2r_share: the armature and shunt resistances' share of all dissipation). The servo
# keeps its own model of the motors (quad_gait config/servo.yaml), as a controller tuned for the
# nominal motors would. A 5 x 5 grid of 5 s trots (25 runs). docs/studies.md has the results.
#
#   sweep motor_energy.yaml --out out/motor --plot
name: motor_energy
model: quad
gait: trot
duration: 5.0
parameters:
  R_m: {from: 0.025, to: 0.4, steps: 5, scale: log}
  motor.mu_scale: {from: 0.5, to: 2.0, steps: 5, scale: log}
design: grid
metrics: [energy_J.positive, i2r_J, i2r_share, dissipated_J, distance_x_m, mean_speed_mps,
          cost_of_transport, distance_per_joule_m_per_J, energy_balance_rel]
