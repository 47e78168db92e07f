# Closed-loop steering (quad_gait/steering.py, docs/model.md "Steering"): how a velocity command
# and the odometry modulate the thesis schedules. Every loop acts once per step, at the step
# boundary, on what the odometry measured over the last step; its new stride and frequency
# targets are reached over the next step along a smoothstep, so the references stay C1.
max_stride: 1.25          # largest stride factor of a side (1: the thesis' link excursion)
max_frequency: 1.5        # largest step-frequency factor (1: the thesis' 1 s step)
speed_integral: 1.0       # stride x frequency per step, per unit of speed error / no-slip speed
yaw_rate_integral: 0.5    # stride difference per step, per rad/s of yaw-rate error
heading_gain: 0.5         # rad/s of yaw rate commanded per rad of heading error (heading hold)
lateral_gain: 2.0         # rad of heading correction per m of sideways offset (inside an atan)
yaw_feedforward: 0.085    # fraction of the no-slip yaw rate a stride difference gives
max_difference: 0.6       # largest stride difference between the two sides
min_stride: 0.15          # smallest stride of a walking side (Link1 excursion above the contact hysteresis)
difference_rate: 0.15     # largest change of the stride difference from one step to the next
