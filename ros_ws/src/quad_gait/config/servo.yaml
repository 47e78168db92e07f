# Joint servo: default gains and, per model id, the actuator constants of the servo's plant model.
# The servo (quad_gait/servo.py) is a computed-torque PD: tau_d = J theta_ref'' + kp e + kd e'
# minus the knee-spring torque, inverted through the motor law
# tau = mu (R_sh i_m - mu omega) / (R_sh + R_m) into a source current, clipped to +-current_limit.
# Every number below is checked by test/test_servo.py on a rigid actuator+inertia plant, sampled
# every 2 ms with a zero-order hold, with and without one period of (DDS) delay.

gains:
  # rad/s. kp = J omega_n^2 = 1.01e5 N m/rad for J = 6 kg m^2 (I_m + I_w), so a stance load of
  # 700-1400 N m (M_b g mu_f L/2 per foot) deflects a link by only 0.007-0.014 rad (< 0.02 rad);
  # with the 2 ms hold plus one period of delay (3 ms effective lag) the sampled loop keeps a gain
  # margin of 2.4 and a phase margin of about 30 deg (crossover near 200 rad/s); faster than this
  # the margins shrink quickly (omega_n = 200 rad/s goes unstable at a loop-gain error of 1.4).
  natural_frequency: 130.0
  # 0.7: the usual compromise of little overshoot and fast settling; higher damping buys phase
  # margin but lowers the sampled loop's gain margin (kd dominates at high frequency).
  damping_ratio: 0.7
  # Model terms on: J theta_ref'' keeps the error small through the schedule's accelerations
  # (up to 82 rad/s^2, about 500 N m), the back-EMF and knee-spring terms cancel the known
  # torques. No integral action: the PD already holds the worst stance load within 0.014 rad,
  # and an integrator would wind up at every touchdown and lift-off.
  feedforward: true
  # A. Torque budget of the weakest joint (mu = 0.64, current gain mu R_sh/(R_sh + R_m) = 0.32 N m/A):
  # stance load up to 1400 N m plus schedule inertia about 500 N m, and, the largest need, turning
  # the link round at the step-boundary kinks of the schedules: the rate of SF4 jumps by 17 rad/s
  # (12.2 -> -4.9 rad/s), an impulse J dw = 103 N m s. 40000 A gives 12800 N m on that joint,
  # 6.7 times the stance budget and enough to reverse SF4's kink within the servo's own response
  # time 1/(zeta omega_n) = 11 ms; with 10000 A (stance budget only) the kink saturates the drive
  # for about 30 ms and SF4's RMS error rises to 0.05 rad. The limit binds only in those first
  # milliseconds of a kink, and caps the command if a run goes wrong.
  current_limit: 40000.0

# Per model id: R_m (Ohm), C_m (F; the shunt resistance is R_sh = 1/C_m, MODEL.md section 3),
# I_m rotor and I_w link inertia (kg m^2; the servo's J = I_m + I_w, the rotor-link coupling
# being very stiff), K_1 knee spring (N m/rad; omitted for single-link legs) and the gyrator
# modulus mu (N m/A) of every joint. Optional `gains` override the defaults above per model.
models:
  leg:
    source: 'thesis Table 3.2 (leg alone)'
    r_m: 0.1
    c_m: 10.0
    i_m: 1.0
    i_w: 5.0
    k1: 10.0
    mu:
      leg_link1: 0.7     # mu1, Link1
      leg_link2: 1.95    # mu2, Link2

  biped_single:
    source: 'thesis Table 3.3; one link per leg, with the Link2 motor of each leg (mu2, mu4)'
    r_m: 0.1
    c_m: 10.0
    i_m: 1.0
    i_w: 5.0
    mu:
      front_link: 0.7    # mu2, front Link2
      rear_link: 0.64    # mu4, rear Link2

  biped:
    source: 'thesis Table 3.3 (planar biped)'
    r_m: 0.1
    c_m: 10.0
    i_m: 1.0
    i_w: 5.0
    k1: 10.0
    mu:
      front_link1: 2.1   # mu1, front Link1
      front_link2: 0.7   # mu2, front Link2
      rear_link1: 1.95   # mu3, rear Link1
      rear_link2: 0.64   # mu4, rear Link2

  quad:
    source: 'thesis Tables 4.2-4.5 (= Table 3.3): front legs mu1/mu2, rear legs mu3/mu4'
    r_m: 0.1
    c_m: 10.0
    i_m: 1.0
    i_w: 5.0
    k1: 10.0
    mu:
      front_left_link1: 2.1
      front_left_link2: 0.7
      front_right_link1: 2.1
      front_right_link2: 0.7
      rear_left_link1: 1.95
      rear_left_link2: 0.64
      rear_right_link1: 1.95
      rear_right_link2: 0.64

  # Both 3D models (foot contact, hips held) have the same actuators.
  quad3d: &quad3d
    # Table 4.6 gives no I_w: the link inertia is the table's leg I_yy (the pitch axis the
    # motors drive), as the 3D model's own I_w (quad_bg_sim config/quad3d_contact.yaml).
    # With J = 1.2 kg m^2 the default gains give kp = 2.0e4 N m/rad: the sampled loop's margins do
    # not depend on J, so a lighter link cannot be made stiffer without losing stability.
    source: 'thesis Table 4.6 (3D quadruped): R_m 0.2, mu1 1.95, mu2 0.64, mu3 2.1, mu4 0.7'
    r_m: 0.2
    c_m: 10.0
    i_m: 1.0
    i_w: 0.2
    k1: 10.0
    mu:
      front_left_link1: 1.95
      front_left_link2: 0.64
      front_right_link1: 1.95
      front_right_link2: 0.64
      rear_left_link1: 2.1
      rear_left_link2: 0.7
      rear_right_link1: 2.1
      rear_right_link2: 0.7

  quad3d_held: *quad3d
