# Thesis Table 4.6: the three-dimensional quadruped (model `quad3d`). Units SI.
# mu1..mu4 are front Link1, front Link2, rear Link1, rear Link2 (MODEL.md §4, §12).
source: thesis Table 4.6
parameters:
  C_m: 10.0         # F, enters as shunt R_sh = 1/C_m (MODEL.md §3)
  lambda: 7.0       # differentiability constant: kept for the record, no role (MODEL.md §3)
  I_bx: 10.0        # kg m^2, body roll inertia
  I_by: 10.0        # kg m^2, body pitch inertia
  I_bz: 10.0        # kg m^2, body yaw inertia
  I_leg_xx: 0.1     # kg m^2, leg inertia about x (not used: the legs swing about y only)
  I_leg_yy: 0.2     # kg m^2, leg inertia about y: the link inertia I_w and the link masses follow
  I_leg_zz: 0.1     # kg m^2, leg inertia about z (not used)
  I_m: 1.0          # kg m^2, rotor inertia
  K_1: 10.0         # N m/rad, knee spring
  K_f1: 1.0e+10     # N/m, front suspension stiffness
  R_f: 500.0        # N s/m, front suspension damping
  K_r1: 1.0e+6      # N/m, rear suspension stiffness
  R_r: 360.0        # N s/m, rear suspension damping
  L_leg: 0.6        # m, L1 = L2 = L_leg/2
  l1: 0.5           # m, front hips ahead of the centre of gravity (a in Eq. 4.15-4.17)
  l2: 0.5           # m, rear hips behind it
  R_m: 0.2          # ohm
  M_b: 540.0        # kg
  K_m:              # rotor-to-link damping b = K_m, N m s/rad
    front: {link1: 1.0e+8, link2: 1.0e+7}
    rear: {link1: 1.0e+8, link2: 1.0e+7}
  mu:
    front: {link1: 1.95, link2: 0.64}
    rear: {link1: 2.1, link2: 0.7}
