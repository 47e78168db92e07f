# Joint-angle schedule knots of the thesis, Table 3.1 (section 3.3).
# A link's angle over one step is the quartic through these five knots (thesis Eq. 3.1-3.8);
# the fitted polynomials are printed in the thesis as Eq. 3.9-3.12, which the fit reproduces
# (test/test_schedule.py). Angles are absolute link angles from the vertical, in rad, positive
# when the link swings forward (MODEL.md section 2).
# Reviewed data: change a value only together with the thesis reference it comes from.

source: 'thesis Table 3.1, section 3.3 (polynomials Eq. 3.9-3.12)'

# s; every step lasts T = 1 s and the schedule repeats every step (thesis Eq. 3.13-3.17).
step_period: 1.0

# s; the rows of Table 3.1, times since the start of the step.
knot_times: [0.0, 0.25, 0.5, 0.75, 1.0]

schedules:
  SF1:
    name: 'Link1, first step'
    link: link1
    pattern: first_step
    values: [0.1047, 0.2097, 0.2967, 0.3839, 0.1047]
  SF2:
    name: 'Link2, first step'
    link: link2
    pattern: first_step
    values: [0.1047, -0.2960, 0.3850, 0.8832, 0.1047]
  SF3:
    name: 'Link1, second step'
    link: link1
    pattern: second_step
    values: [0.3839, 0.2967, 0.2094, 0.1047, 0.3839]
  SF4:
    name: 'Link2, second step'
    link: link2
    pattern: second_step
    values: [0.8832, 0.3850, 0.1047, -0.2960, 0.8832]
