# One actuated link of thesis Fig. 3.2, written as a declarative bond graph: an example of the
# YAML format users write their own graphs in. `equations --graph` prints its equations; the test
# suite checks they equal those of the Python-built link (quad_bg_sim.models.legs).
name: actuated_link
description: Current-driven DC motor on a stiffly coupled link (thesis Fig. 3.2, MODEL.md §3)
parameters:
  R_sh: 0.1       # ohm, shunt standing for C_m = 10 F "with a differentiator"
  R_m: 0.1        # ohm, armature
  mu: 0.7         # N m/A
  I_m: 1.0        # kg m^2
  I_w: 5.0        # kg m^2
  K_m: 1.0e+8     # N m s/rad, rotor-to-link damping
inputs: [i_m]
elements:
  source: {kind: Sf, flow: i_m, role: motor_drive}
  elec: {kind: '0'}
  shunt: {kind: R, r: R_sh, role: shunt_resistance}
  coil: {kind: '1'}
  armature: {kind: R, r: R_m, role: armature_resistance}
  motor: {kind: GY, modulus: mu}
  rotor: {kind: '1'}
  rotor_inertia: {kind: I, inertia: I_m}
  coupling: {kind: '0'}
  coupling_damper: {kind: R, r: K_m, role: coupling_damping}
  link: {kind: '1'}
  link_inertia: {kind: I, inertia: I_w}
  rate: {kind: Df, integral: theta}
bonds:
  - [source, elec]
  - [elec, shunt]
  - [elec, coil]
  - [coil, armature]
  - [coil, motor]
  - [motor, rotor]
  - [rotor, rotor_inertia]
  - [rotor, coupling]
  - [coupling, coupling_damper]
  - [coupling, link]
  - [link, link_inertia]
  - [link, rate]
