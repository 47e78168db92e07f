"""
Planar walking models: a 3-DOF body (u, v, ω) carrying legs, with regularised Coulomb traction.

Body (MODEL.md §6): 1-junctions ``body_u``, ``body_v``, ``body_w`` with inertias M_b, M_b, I_b;
the body-frame coupling M u̇ = M ω v + ΣF_x, M v̇ = −M ω u + ΣF_y is the modulated gyrator
``body_coupling`` between ``body_u`` and ``body_v`` with modulus −M_b ω. World pose x, y, ψ are
signal states integrated from the body velocities.

Each foot has two slip 0-junctions (tangential and normal to the leg's plane, which is turned by
δ for front legs): their flows add the hip velocity (transformers for l1, l2, ±c and cos δ,
sin δ) and, tangentially, the foot velocity relative to the hip (modulated transformers
L_k cos θ_k). The traction resistor on each slip junction opposes the slip with regularised
Coulomb friction μ_f N s/√(|s|² + v_reg²), N = stance · M_b g / (number of stance feet), so the
same force acts on the body and back on the links through the same transformers.
"""

import sympy as sp

from .legs import add_actuated_link, add_two_link_leg, JointParts
from ..bondgraph import BondGraph


def add_body(g: BondGraph) -> None:
    """Add the body's three velocity junctions, inertias, gyrator coupling and world pose."""
    for axis, inertia, role in (('u', 'M_b', 'body_mass'), ('v', 'M_b', 'body_mass'),
                                ('w', 'I_b', 'body_yaw_inertia')):
        g.add('1', f'body_{axis}')
        g.add('I', f'body_{axis}_inertia', inertia=inertia, role=role)
        g.add('Df', f'body_{axis}_rate')
        g.connect(f'body_{axis}', f'body_{axis}_inertia')
        g.connect(f'body_{axis}', f'body_{axis}_rate')
    g.add('MGY', 'body_coupling', modulus='-M_b*p_body_w_inertia/I_b')
    g.connect('body_u', 'body_coupling')
    g.connect('body_coupling', 'body_v')
    g.add_state('x', 'body_u_rate*cos(psi) - body_v_rate*sin(psi)')
    g.add_state('y', 'body_u_rate*sin(psi) + body_v_rate*cos(psi)')
    g.add_state('psi', 'body_w_rate')


def _hip_transformer(g: BondGraph, name: str, source: str, modulus: str, junction: str) -> None:
    g.add('TF', name, modulus=modulus)
    g.connect(source, name)
    g.connect(name, junction)


def add_foot(g: BondGraph, leg: str, hip: tuple[str, str], links: list[tuple[JointParts, str]],
             turning: bool, n_stance: str) -> None:
    """
    Add a foot's slip junctions and traction resistors.

    :param hip: parameter expressions of the hip position (x_h, y_h) in the body frame.
    :param links: each link's parts and its length expression; the foot velocity relative to
        the hip is Σ L_k cos θ_k ω_k.
    :param turning: rotate the leg's plane by the parameter δ (front legs).
    :param n_stance: expression of the number of stance feet (the weight is shared by them).
    """
    xh, yh = hip
    cd, sd = ('cos(delta)', 'sin(delta)') if turning else ('1', '0')
    # Hip velocity (u − ω y_h, v + ω x_h) rotated into the leg's plane by δ.
    axes = {
        't': {'body_u': cd, 'body_v': sd, 'body_w': f'({xh})*{sd} - ({yh})*{cd}'},
        'n': {'body_u': f'-{sd}', 'body_v': cd, 'body_w': f'({xh})*{cd} + ({yh})*{sd}'},
    }
    slip = {}
    for axis, moduli in axes.items():
        junction = f'{leg}_slip_{axis}'
        g.add('0', junction)
        for body, modulus in moduli.items():
            if _is_zero(modulus):
                continue
            _hip_transformer(g, f'{leg}_hip_{axis}_{body[-1]}', body, modulus, junction)
        slip[axis] = junction
    for parts, length in links:
        name = f'{parts.joint}_foot'
        g.add('MTF', name, modulus=f'({length})*cos({parts.angle})')
        g.connect(parts.link, name)
        g.connect(name, slip['t'])
    stance = g.add_input(f'stance_{leg}')
    normal = f'{stance}*M_b*g/max(1, {n_stance})'
    speeds = {axis: _slip_speed(g, slip_axis=axis, leg=leg, hip=hip, cd=cd, sd=sd, links=links)
              for axis in ('t', 'n')}
    for axis, other in (('t', 'n'), ('n', 't')):
        g.add('R', f'{leg}_traction_{axis}', role='foot_friction',
              effort_law=f'mu_f*{normal}*f/sqrt(f**2 + ({speeds[other]})**2 + v_reg**2)')
        g.connect(slip[axis], f'{leg}_traction_{axis}')


def _is_zero(expr: str) -> bool:
    return sp.sympify(expr) == 0


def _slip_speed(g: BondGraph, slip_axis: str, leg: str, hip, cd, sd, links) -> str:
    """Write the slip speed along one axis as a state expression (for the other axis' law)."""
    xh, yh = hip
    u, v, w = 'p_body_u_inertia/M_b', 'p_body_v_inertia/M_b', 'p_body_w_inertia/I_b'
    if slip_axis == 't':
        terms = [f'({cd})*{u}', f'({sd})*{v}', f'(({xh})*{sd} - ({yh})*{cd})*{w}']
        terms += [f'({length})*cos({parts.angle})*p_{parts.joint}_link_inertia/I_w'
                  for parts, length in links]
    else:
        terms = [f'-({sd})*{u}', f'({cd})*{v}', f'(({xh})*{cd} + ({yh})*{sd})*{w}']
    return str(sp.sympify(' + '.join(terms)))


def build_planar(g: BondGraph, legs: dict[str, tuple[str, tuple[str, str], bool]],
                 links_per_leg: int) -> dict[str, list[JointParts]]:
    """
    Add body, legs and feet to ``g``.

    :param legs: leg name → (parameter group, hip position expressions, turning with δ).
    :param links_per_leg: 2 for complete legs, 1 for the single-link biped.
    :return: each leg's joint parts, upper link first.
    """
    add_body(g)
    n_stance = ' + '.join(f'stance_{leg}' for leg in legs)
    parts: dict[str, list[JointParts]] = {}
    for leg, (group, hip, turning) in legs.items():
        if links_per_leg == 2:
            upper, lower = add_two_link_leg(g, leg, group)
            parts[leg] = [upper, lower]
            links = [(upper, 'L_leg/2'), (lower, 'L_leg/2')]
        else:
            # One link of length L_leg, with the Link2 motor of its group (MODEL.md §6).
            link = add_actuated_link(g, f'{leg}_link', f'mu_{group}_link2', f'K_m_{group}_link2')
            parts[leg] = [link]
            links = [(link, 'L_leg')]
        add_foot(g, leg, hip, links, turning, n_stance)
    return parts
