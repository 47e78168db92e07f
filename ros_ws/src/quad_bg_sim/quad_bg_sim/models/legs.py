r"""
Leg sub-models: the actuated link (thesis Fig. 3.2) and the complete two-link leg (Fig. 3.3).

Actuated link, source to link (MODEL.md §3, with the project's decisions)::

    Sf(i_m) -> 0_elec -> 1_coil -> GY(mu) -> 1_rotor -> 0_coupling -> 1_link
                 |          |                  |           |            |  \\
             R(R_sh)     R(R_m)             I(I_m)     R(b = K_m)    I(I_w)  Df (rate, integral θ)

``R_sh = 1/C_m`` stands for the thesis' capacitor "with a differentiator", ``b = K_m`` for its
stiffness "with a differentiator". Names are ``<joint>_<part>``; the joint's current input is
``i_<joint>`` and its angle state ``theta_<joint>``.
"""

from dataclasses import dataclass

from ..bondgraph import BondGraph


@dataclass(frozen=True)
class JointParts:
    """Element names of one actuated link."""

    joint: str
    current: str        # input: motor current i_m
    source: str         # Sf: the motor drive (its bond power is the electrical power)
    motor: str          # GY: current to torque
    rotor: str          # 1-junction of the rotor speed
    link: str           # 1-junction of the link angular velocity, where loads attach
    rate: str           # Df sensor of the link angular velocity
    angle: str          # state: link angle (integral of the rate sensor)


def add_actuated_link(g: BondGraph, joint: str, mu: str, damping: str) -> JointParts:
    """
    Add one motor-driven link to ``g``.

    :param mu: name of the gyrator-modulus parameter.
    :param damping: name of the rotor-to-link damping parameter (thesis K_m).
    """
    j = joint
    current = g.add_input(f'i_{j}')
    g.add('Sf', f'{j}_source', flow=current, role='motor_drive')
    g.add('0', f'{j}_elec')
    g.add('R', f'{j}_shunt', r='R_sh', role='shunt_resistance')
    g.add('1', f'{j}_coil')
    g.add('R', f'{j}_armature', r='R_m', role='armature_resistance')
    g.add('GY', f'{j}_motor', modulus=mu)
    g.add('1', f'{j}_rotor')
    g.add('I', f'{j}_rotor_inertia', inertia='I_m', role='rotor_inertia')
    g.add('0', f'{j}_coupling')
    g.add('R', f'{j}_coupling_damper', r=damping, role='coupling_damping')
    g.add('1', f'{j}_link')
    g.add('I', f'{j}_link_inertia', inertia='I_w', role='link_inertia')
    g.add('Df', f'{j}_rate', integral=f'theta_{j}')
    for tail, head in [('source', 'elec'), ('elec', 'shunt'), ('elec', 'coil'),
                       ('coil', 'armature'), ('coil', 'motor'), ('motor', 'rotor'),
                       ('rotor', 'rotor_inertia'), ('rotor', 'coupling'),
                       ('coupling', 'coupling_damper'), ('coupling', 'link'),
                       ('link', 'link_inertia'), ('link', 'rate')]:
        g.connect(f'{j}_{tail}', f'{j}_{head}')
    return JointParts(joint=j, current=current, source=f'{j}_source', motor=f'{j}_motor',
                      rotor=f'{j}_rotor', link=f'{j}_link', rate=f'{j}_rate',
                      angle=f'theta_{j}')


def add_two_link_leg(g: BondGraph, leg: str, group: str) -> tuple[JointParts, JointParts]:
    """
    Add a complete leg: two actuated links joined by the knee spring K_1 on θ2 − θ1.

    :param group: the parameter group of the leg's motors (``leg``, ``front`` or ``rear``):
        parameters ``mu_<group>_link1``, ``K_m_<group>_link1`` and likewise for link2.
    """
    upper = add_actuated_link(g, f'{leg}_link1', f'mu_{group}_link1', f'K_m_{group}_link1')
    lower = add_actuated_link(g, f'{leg}_link2', f'mu_{group}_link2', f'K_m_{group}_link2')
    # Spring displacement q = θ1 − θ2 (its flow is ω1 − ω2): torque K_1 (θ2 − θ1) on link1.
    g.add('0', f'{leg}_knee')
    g.add('C', f'{leg}_knee_spring', k='K_1', role='knee_spring')
    g.connect(upper.link, f'{leg}_knee')
    g.connect(f'{leg}_knee', f'{leg}_knee_spring')
    g.connect(f'{leg}_knee', lower.link)
    return upper, lower
