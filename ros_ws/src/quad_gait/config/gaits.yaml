# Gaits as data: add a gait here and every gait node can run it.
#
# A gait cycle has N slots of one step period T each (T from the knot table: 1 s). For every leg
# a gait lists one pattern per slot; all legs list the same number of slots. A pattern drives a
# two-link leg's joints <leg>_link1 and <leg>_link2 with one schedule each; a single-link leg
# (model biped_single) has the one joint <leg>_link, driven by the pattern's link2 schedule
# (MODEL.md section 6). The pattern `hold` keeps the angle the leg's most recent non-hold slot
# ended at (looking back cyclically), at rest.
#
# Gait names are the standard ones of thesis chapter 1 (MODEL.md section 9); chapter 4 swaps the
# labels "pace" and "bound", and each note says so.

# Schedules named by the patterns below (file in this config directory).
knot_table: knots_table_3_1.yaml

# The model table: every model id of the project (quad_bg_sim builds each; its servo data is in
# servo.yaml; the tests check all three list the same ids), with its legs (MODEL.md sections 1-2;
# thesis numbering: Leg 1 front_left, Leg 2 front_right, Leg 3 rear_left, Leg 4 rear_right) and
# the gait it runs when none is named. A gait must define every leg of each model it lists, and no
# other. (A row may also be just the list of legs: then the default is the first gait listing the
# model.)
models:
  leg: {legs: [leg], default_gait: swing}
  biped_single: {legs: [front, rear], default_gait: walk}
  biped: {legs: [front, rear], default_gait: walk}
  quad: {legs: [front_left, front_right, rear_left, rear_right], default_gait: trot}
  # The thesis ran its 3D model with the pace only (MODEL.md section 9).
  quad3d: {legs: [front_left, front_right, rear_left, rear_right], default_gait: pace}
  quad3d_held: {legs: [front_left, front_right, rear_left, rear_right], default_gait: pace}

patterns:
  first_step: {link1: SF1, link2: SF2}    # thesis Eq. 3.9 / 3.10
  second_step: {link1: SF3, link2: SF4}   # thesis Eq. 3.11 / 3.12
  hold: hold

gaits:
  swing:
    models: [leg]
    note: 'thesis section 3.3: the leg alone swings freely on the first-step pattern'
    legs:
      leg: [first_step]

  walk:
    models: [biped_single, biped]
    note: 'thesis sections 3.4.2-3.4.3: front leg on the first step, rear leg on the second'
    legs:
      front: [first_step]
      rear: [second_step]

  trot:
    models: [quad, quad3d, quad3d_held]
    note: 'thesis section 4.4.1 (same label): diagonal pairs, Legs 1+4 then Legs 2+3'
    legs:
      front_left: [first_step]     # Leg 1
      front_right: [second_step]   # Leg 2
      rear_left: [second_step]     # Leg 3
      rear_right: [first_step]     # Leg 4

  pace:
    models: [quad, quad3d, quad3d_held]
    note: 'thesis section 4.4.2 calls this gait "bound": lateral pairs, Legs 1+3 then Legs 2+4'
    legs:
      front_left: [first_step]     # Leg 1
      front_right: [second_step]   # Leg 2
      rear_left: [first_step]      # Leg 3
      rear_right: [second_step]    # Leg 4

  bound:
    models: [quad, quad3d, quad3d_held]
    note: 'thesis section 4.4.3 calls this gait "pace": front pair, then rear pair'
    legs:
      front_left: [first_step]     # Leg 1
      front_right: [first_step]    # Leg 2
      rear_left: [second_step]     # Leg 3
      rear_right: [second_step]    # Leg 4

  amble:
    models: [quad, quad3d, quad3d_held]
    note: >-
      thesis section 4.4.4 (same label): one leg at a time in the order 1-4-2-3, one slot
      each, the other three held; statically stable
    legs:
      front_left: [first_step, hold, hold, hold]     # Leg 1
      rear_right: [hold, first_step, hold, hold]     # Leg 4
      front_right: [hold, hold, first_step, hold]    # Leg 2
      rear_left: [hold, hold, hold, first_step]      # Leg 3
