# Physics-step and control-period limits of each model (read by quad_bg_sim/runner.py: simulate
# and the sim node check their step and control/publish period against them before a run).
#
# Outside max_physics_step or max_control_period the run is refused: the servo or the
# integrator diverges and the metrics are garbage. Inside, with the step above
# accurate_physics_step, or with a measured energy-balance error above energy_tolerance, the
# run goes on and a warning gives the error.
#
# How they were measured (not tuned to any test): bench/step_limits.py, the default gait and
# integrator (ros2), 4 s and 10 s runs, steps 0.1 ms .. 100 ms (control period = max(step,
# 2 ms)) and control periods 1 ms .. 100 ms at a 1 ms step, refined at 10, 12, 15 ms:
#     python bench/step_limits.py > /tmp/step_limits.jsonl
#     python bench/step_limits.py --duration 10 --steps 0.01 0.012 0.015 \
#         --periods 0.01 0.012 0.015 -- leg biped_single biped quad
#     python bench/step_limits.py --duration 10 --steps 0.0005 0.001 0.002 0.004 \
#         --periods 0.004 0.005 0.01 -- quad3d quad3d_held
# - stable: the run completes with every quantity finite and the links' largest excursion
#   within 10 % of the finest run's (0.1 ms step, 2 ms control): a diverging servo swings
#   the legs further (at 12 ms the planar models' links reach 1.10-1.15 rad, at 20 ms
#   8-12 rad, against 0.92 rad; the leg's 0.96 rad at 12 ms is within 10 % of its 0.88,
#   2.0 rad at 15 ms is not). quad3d's pace falls and its trajectory is
#   chaotic (0.1 and 0.2 ms steps end 2 m apart), so for quad3d stable means finite with no
#   link beyond pi rad. Over 10 s (the thesis' run length) it fails at a 2 ms step (t = 5.7 s)
#   and at a 4 ms control period with a 1 ms step (t = 5.1 s), so its limits are the defaults;
#   4 s runs alone would have allowed a 4 ms step and a 10 ms period.
#   max_* is the largest value of the grid at or below which every measured run was stable.
#   The physics step cannot exceed the control period, so above ~10 ms a step limit and a
#   control-period limit cannot be told apart; both are the measured value.
# - accurate: the metrics' energy_balance_rel (energy unaccounted for / energy through the
#   plant) at most energy_tolerance, 0.1 %. accurate_physics_step is the largest step of the
#   grid at or below which every run met it. Measured errors: leg 2e-5 at 10 ms, planar models
#   3e-4..6e-4 at 10 ms, quad3d_held 1.2e-3 at 5 ms (1.5e-5 at 4 ms), quad3d over 10 s
#   4.9e-5 at 0.5 ms and 2.3e-3 at 1 ms (it falls; a default quad3d run warns). (The energy
#   balance does not see every error: the planar models' distance at a 10 ms step differs by
#   up to 30 % from the 1 ms one.)
# Limits were measured with ros2; the other methods are held to the same ones.
energy_tolerance: 1.0e-3
# s; below it a run is a million steps per 10 s (the sim node's parameter range).
min_physics_step: 1.0e-5
models:
  leg: {max_physics_step: 0.012, max_control_period: 0.012, accurate_physics_step: 0.012}
  biped_single: {max_physics_step: 0.01, max_control_period: 0.01, accurate_physics_step: 0.01}
  biped: {max_physics_step: 0.01, max_control_period: 0.01, accurate_physics_step: 0.01}
  quad: {max_physics_step: 0.01, max_control_period: 0.01, accurate_physics_step: 0.01}
  quad3d: {max_physics_step: 0.001, max_control_period: 0.002, accurate_physics_step: 0.0005}
  quad3d_held: {max_physics_step: 0.01, max_control_period: 0.01, accurate_physics_step: 0.004}
