# Thesis Table 3.2: one complete leg (two links) on a fixed hip, no ground (model `leg`).
# Units SI. Names follow MODEL.md §12; per-link values are keyed by link.
source: thesis Table 3.2
parameters:
  C_m: 10.0         # F, motor capacitance "with a differentiator": enters as shunt R_sh = 1/C_m (MODEL.md §3)
  lambda: 7.0       # differentiability constant: kept for the record, no role (MODEL.md §3 decision)
  I_m: 1.0          # kg m^2, rotor inertia
  I_w: 5.0          # kg m^2, link inertia
  K_1: 10.0         # N m/rad, knee spring on theta2 - theta1
  R_m: 0.1          # ohm, armature resistance
  L_leg: 0.6        # m, complete leg length (MODEL.md §2), split L1 = L2 = L_leg/2
  K_m:              # K_m "with a differentiator": rotor-to-link damping b = K_m, N m s/rad
    leg: {link1: 1.0e+8, link2: 1.0e+7}
  mu:               # gyrator modulus (motor constant), N m/A
    leg: {link1: 0.7, link2: 1.95}
