# Thesis Table 3.3: planar biped and quadruped (Tables 4.2-4.5 repeat it for every gait).
# Front legs (biped `front`, quadruped front_left/front_right) take the front values, rear legs
# the rear ones. The printed tables mislabel one K_m row; these are the consistent reading
# (MODEL.md §12). Units SI.
source: thesis Table 3.3 (= Tables 4.2-4.5)
parameters:
  C_m: 10.0         # F, enters as shunt R_sh = 1/C_m (MODEL.md §3)
  lambda: 7.0       # differentiability constant: kept for the record, no role (MODEL.md §3)
  I_m: 1.0          # kg m^2, rotor inertia (each motor)
  I_b: 10.0         # kg m^2, body yaw inertia
  I_w: 5.0          # kg m^2, link inertia (each link)
  K_1: 10.0         # N m/rad, knee spring of every leg
  R_m: 0.1          # ohm, armature resistance (each motor)
  L_leg: 0.6        # m, complete leg length, L1 = L2 = L_leg/2 (MODEL.md §2)
  l1: 0.5           # m, front hips ahead of the centre of gravity
  l2: 0.5           # m, rear hips behind it
  M_b: 600.0        # kg, body mass
  K_m:              # rotor-to-link damping b = K_m, N m s/rad
    front: {link1: 1.0e+8, link2: 1.0e+7}
    rear: {link1: 1.0e+8, link2: 1.0e+6}
  mu:               # gyrator moduli mu1..mu4, N m/A
    front: {link1: 2.1, link2: 0.7}
    rear: {link1: 1.95, link2: 0.64}
