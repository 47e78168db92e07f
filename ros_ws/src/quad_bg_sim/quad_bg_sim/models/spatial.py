"""
The three-dimensional quadruped (thesis §4.3, MODEL.md §10).

Body: six velocity 1-junctions in the body frame, ``body_vx/vy/vz`` with the total mass and
``body_wx/wy/wz`` with the principal inertias, joined by the Euler junction structure: modulated
gyrators ``ejs_t_xy``, ``ejs_t_yz``, ``ejs_t_zx`` (moduli −m ω_k) give m v̇ = F − ω × m v
(thesis Eq. 4.9-4.11) and ``ejs_r_xy``, ``ejs_r_yz``, ``ejs_r_zx`` (moduli h_k = J_k ω_k) give
J ω̇ = M − ω × J ω (Eq. 4.12-4.14). Orientation is a unit quaternion (signal states qw, qx, qy,
qz, no gimbal lock), position x, y, z in the world; gravity is an effort source on each linear
junction, m g rotated into the body frame.

A point of a leg at r = hip + r_rel(θ) (hip at (±a, ±c, −h)) moves with the body-frame velocity
v + ω × r + ṙ_rel (thesis Eq. 4.15-4.17 plus the leg's own motion): three 0-junctions sum those
flows (TFs and MTFs from the body junctions and the link junctions), and MTFs with the rotation
matrix entries R_ik(q) project them on the world axes. On the foot, the world z axis carries the
leg's suspension, which is the penalty contact with the ground z = 0: the thesis' spring in
series with a foot pad, a C1 law (the force and its slope are continuous at touchdown, so the
linearly implicit integrator's Jacobian sees the contact coming), and a damper that fades in
with it; world x and y carry regularised Coulomb friction with the normal force of that spring.
While a leg swings (the plant's touchdown/lift-off rule) the suspension's rest length shortens by
``swing_lift``, through a first-order lift state driving a flow source, so the spring is loaded
smoothly at touchdown and the lift's work appears in the power balance. The links' weights act
at their centres through the same kinematics.
"""

from .legs import add_two_link_leg, JointParts
from ..bondgraph import BondGraph

_AXES = ('x', 'y', 'z')
_W = {'x': 'w_x', 'y': 'w_y', 'z': 'w_z'}
# Rotation matrix body → world from the quaternion states.
_R = {
    ('x', 'x'): '1 - 2*(qy**2 + qz**2)', ('x', 'y'): '2*(qx*qy - qw*qz)',
    ('x', 'z'): '2*(qx*qz + qw*qy)',
    ('y', 'x'): '2*(qx*qy + qw*qz)', ('y', 'y'): '1 - 2*(qx**2 + qz**2)',
    ('y', 'z'): '2*(qy*qz - qw*qx)',
    ('z', 'x'): '2*(qx*qz - qw*qy)', ('z', 'y'): '2*(qy*qz + qw*qx)',
    ('z', 'z'): '1 - 2*(qx**2 + qy**2)',
}


def _omega(axis: str) -> str:
    return f'(p_body_w{axis}_inertia/I_b{axis})'


def _velocity(axis: str) -> str:
    return f'(p_body_v{axis}_inertia/M_total)'


def add_rigid_body(g: BondGraph, gravity: bool = True) -> None:
    """
    Add the 6-DOF body: inertias, Euler junction structure, gravity, pose states.

    Needs parameters ``M_total``, ``I_bx``, ``I_by``, ``I_bz``, ``quaternion_gain`` (and ``M_b``
    and ``g`` with gravity).
    """
    for axis in _AXES:
        for kind, inertia, role in (('v', 'M_total', 'body_mass'),
                                    ('w', f'I_b{axis}', 'body_inertia')):
            g.add('1', f'body_{kind}{axis}')
            g.add('I', f'body_{kind}{axis}_inertia', inertia=inertia, role=role)
            g.add('Df', f'body_{kind}{axis}_rate')
            g.connect(f'body_{kind}{axis}', f'body_{kind}{axis}_inertia')
            g.connect(f'body_{kind}{axis}', f'body_{kind}{axis}_rate')
    for a, b, c in (('x', 'y', 'z'), ('y', 'z', 'x'), ('z', 'x', 'y')):
        g.add('MGY', f'ejs_t_{a}{b}', modulus=f'-M_total*{_omega(c)}')
        g.connect(f'body_v{a}', f'ejs_t_{a}{b}')
        g.connect(f'ejs_t_{a}{b}', f'body_v{b}')
        g.add('MGY', f'ejs_r_{a}{b}', modulus=f'p_body_w{c}_inertia')
        g.connect(f'body_w{a}', f'ejs_r_{a}{b}')
        g.connect(f'ejs_r_{a}{b}', f'body_w{b}')
    if gravity:
        # The body's own weight; the links weigh at their centres (add_spatial_leg), although
        # their mass moves with the body's translational inertia M_total.
        for axis in _AXES:
            g.add('Se', f'body_weight_{axis}', effort=f'-M_b*g*({_R[("z", axis)]})',
                  role='gravity')
            g.connect(f'body_weight_{axis}', f'body_v{axis}')
    wx, wy, wz = 'body_wx_rate', 'body_wy_rate', 'body_wz_rate'
    norm = 'quaternion_gain*(1 - qw**2 - qx**2 - qy**2 - qz**2)'
    g.add_state('qw', f'0.5*(-qx*{wx} - qy*{wy} - qz*{wz}) + {norm}*qw', initial=1.0)
    g.add_state('qx', f'0.5*(qw*{wx} + qy*{wz} - qz*{wy}) + {norm}*qx')
    g.add_state('qy', f'0.5*(qw*{wy} - qx*{wz} + qz*{wx}) + {norm}*qy')
    g.add_state('qz', f'0.5*(qw*{wz} + qx*{wy} - qy*{wx}) + {norm}*qz')
    for axis in _AXES:
        rate = ' + '.join(f'({_R[(axis, k)]})*body_v{k}_rate' for k in _AXES)
        g.add_state(axis, rate)


def _point(g: BondGraph, name: str, hip: tuple[str, str, str], rel: dict[str, str],
           rel_rates: dict[str, list[tuple[JointParts, str]]], world_axes: tuple[str, ...]):
    """
    Add the velocity of a body-fixed-plus-leg point and its world components.

    :param hip: hip position expressions (x, y, z) in the body frame.
    :param rel: the point's position relative to the hip, expressions for 'x' and 'z'.
    :param rel_rates: per axis, the (link, ∂r/∂θ) pairs of the relative velocity.
    :return: the names of the world-axis 0-junctions, by axis.
    """
    r = {'x': f'({hip[0]} + {rel["x"]})', 'y': f'({hip[1]})', 'z': f'({hip[2]} + {rel["z"]})'}
    # (ω × r) per axis as (ω component, lever expression).
    cross = {'x': (('y', r['z']), ('z', f'-{r["y"]}')),
             'y': (('z', r['x']), ('x', f'-{r["z"]}')),
             'z': (('x', r['y']), ('y', f'-{r["x"]}'))}
    body = {}
    for axis in _AXES:
        total = f'{name}_b{axis}'
        g.add('0', total)
        g.connect(f'body_v{axis}', total)
        for w_axis, lever in cross[axis]:
            kind = 'MTF' if 'theta' in lever else 'TF'
            g.add(kind, f'{total}_w{w_axis}', modulus=lever)
            g.connect(f'body_w{w_axis}', f'{total}_w{w_axis}')
            g.connect(f'{total}_w{w_axis}', total)
        for parts, derivative in rel_rates.get(axis, []):
            g.add('MTF', f'{total}_{parts.joint}', modulus=derivative)
            g.connect(parts.link, f'{total}_{parts.joint}')
            g.connect(f'{total}_{parts.joint}', total)
        common = f'{name}_v{axis}'
        g.add('1', common)
        g.connect(total, common)
        body[axis] = common
    world = {}
    for i in world_axes:
        junction = f'{name}_world_{i}'
        g.add('0', junction)
        for k in _AXES:
            g.add('MTF', f'{junction}_{k}', modulus=_R[(i, k)])
            g.connect(body[k], f'{junction}_{k}')
            g.connect(f'{junction}_{k}', junction)
        world[i] = junction
    return world


def add_spatial_leg(g: BondGraph, leg: str, group: str, hip: tuple[str, str, str],
                    suspension: tuple[str, str],
                    held: bool = False) -> tuple[JointParts, JointParts]:
    """
    Add a complete leg with its suspension, foot contact, friction and link weights.

    :param suspension: parameter names of the leg's suspension stiffness and damping.
    :param held: hold the hip by its suspension instead (``quad3d_held``, see
        :func:`_add_held_suspension`): no foot contact, no lift.
    """
    upper, lower = add_two_link_leg(g, leg, group)
    t1, t2 = upper.angle, lower.angle
    half = 'L_leg/2'
    foot = _point(g, f'{leg}_foot', hip,
                  {'x': f'({half}*sin({t1}) + {half}*sin({t2}))',
                   'z': f'(-{half}*cos({t1}) - {half}*cos({t2}))'},
                  {'x': [(upper, f'{half}*cos({t1})'), (lower, f'{half}*cos({t2})')],
                   'z': [(upper, f'{half}*sin({t1})'), (lower, f'{half}*sin({t2})')]},
                  ('x', 'y') if held else ('x', 'y', 'z'))
    if held:
        normal = _add_held_suspension(g, leg, hip, suspension)
    else:
        normal = _add_foot_contact(g, leg, suspension, foot['z'])
    for axis, other in (('x', 'y'), ('y', 'x')):
        other_speed = _world_speed(other, hip, leg, t1, t2)
        g.add('R', f'{leg}_traction_{axis}', role='foot_friction',
              effort_law=f'mu_f*{normal}*f/sqrt(f**2 + ({other_speed})**2 + v_reg**2)')
        g.connect(foot[axis], f'{leg}_traction_{axis}')
    for parts, rel, rates in (
            (upper, {'x': f'L_leg/4*sin({t1})', 'z': f'-L_leg/4*cos({t1})'},
             {'x': [(upper, f'L_leg/4*cos({t1})')], 'z': [(upper, f'L_leg/4*sin({t1})')]}),
            (lower, {'x': f'({half}*sin({t1}) + L_leg/4*sin({t2}))',
                     'z': f'(-{half}*cos({t1}) - L_leg/4*cos({t2}))'},
             {'x': [(upper, f'{half}*cos({t1})'), (lower, f'L_leg/4*cos({t2})')],
              'z': [(upper, f'{half}*sin({t1})'), (lower, f'L_leg/4*sin({t2})')]})):
        centre = _point(g, f'{parts.joint}_centre', hip, rel, rates, ('z',))
        # On a 1-junction of the centre's world vertical velocity (the 0-junction's outgoing
        # bond), so the weight's power is -m g v_z.
        g.add('1', f'{parts.joint}_centre_height')
        g.connect(centre['z'], f'{parts.joint}_centre_height')
        g.add('Se', f'{parts.joint}_weight', effort='-m_link*g', role='gravity')
        g.connect(f'{parts.joint}_weight', f'{parts.joint}_centre_height')
    return upper, lower


def _add_held_suspension(g: BondGraph, leg: str, hip: tuple[str, str, str],
                         suspension: tuple[str, str]) -> str:
    """
    Hold the hip's world height by the leg's suspension; return the friction's normal force.

    The thesis' reading of the suspension (``quad3d_held``): a linear spring-damper between the
    hip's vertical motion and the ground, acting at every instant (bilateral, deflection zero
    at the starting pose), so the body rests on four springs whatever the legs' reach. The
    spring is the suspension in series with the foot pad, as in the foot contact: what holds
    the hip up is the leg standing on its pad. The stance foot's friction takes the spring's
    compression force as its normal force; a swinging foot has none (the planar models' rule,
    with the normal load from the 3D dynamics).
    """
    spring, damping = suspension
    stiffness = _series_stiffness(spring)
    stance = g.add_input(f'stance_{leg}')
    point = _point(g, f'{leg}_hip', hip, {'x': '0', 'z': '0'}, {}, ('z',))
    g.add('1', f'{leg}_suspension_joint')
    g.connect(point['z'], f'{leg}_suspension_joint')
    g.add('C', f'{leg}_suspension', role='suspension_spring', k=stiffness)
    g.add('R', f'{leg}_suspension_damper', role='suspension_damping', r=damping)
    g.connect(f'{leg}_suspension_joint', f'{leg}_suspension')
    g.connect(f'{leg}_suspension_joint', f'{leg}_suspension_damper')
    return f'{stance}*max(0, -{stiffness}*q_{leg}_suspension)'


def _series_stiffness(spring: str) -> str:
    # The thesis' suspension spring in series with the foot pad's contact compliance.
    return f'({spring}*K_pad/({spring} + K_pad))'


def _add_foot_contact(g: BondGraph, leg: str, suspension: tuple[str, str], foot_z: str) -> str:
    """Add the foot's penalty contact through the suspension; return its normal force."""
    spring, damping = suspension
    stiffness = _series_stiffness(spring)
    # The suspension's rest length shortens by the lift state: a signal state that follows
    # swing_lift while the leg swings and returns to zero in stance, with time constant
    # lift_time, so a touchdown loads the spring smoothly instead of with a step.
    stance = g.add_input(f'stance_{leg}')
    lift_rate = f'(swing_lift*(1 - {stance}) - lift_{leg})/lift_time'
    g.add_state(f'lift_{leg}', lift_rate)
    g.add('1', f'{leg}_foot_contact')
    g.connect(foot_z, f'{leg}_foot_contact')
    # Spring and damper deflect with the foot's height plus the lift: a 0-junction adds the
    # lift's rate (a flow source, the suspension's actuator) to the foot's vertical velocity, so
    # the spring's state is the foot's height above the ground plus the lift.
    g.add('0', f'{leg}_suspension_travel')
    g.add('Sf', f'{leg}_suspension_lift', flow=lift_rate, role='suspension_lift')
    g.add('1', f'{leg}_suspension_joint')
    g.connect(f'{leg}_foot_contact', f'{leg}_suspension_travel')
    g.connect(f'{leg}_suspension_lift', f'{leg}_suspension_travel')
    g.connect(f'{leg}_suspension_travel', f'{leg}_suspension_joint')
    height = f'q_{leg}_suspension'
    # C1 penalty law: the pad stiffens over its first pad_depth of compression (its rounded face
    # comes into full contact), so the force and the linearly implicit integrator's Jacobian
    # are continuous at touchdown. With s = min(max(-q, 0), w), r = max(-q - w, 0):
    # N = K (s^2/(2w) + r), stored energy K (s^3/(6w) + r^2/2 + s r/2).
    s_depth, r_depth = 'min(max(-q, 0), pad_depth)', 'max(-q - pad_depth, 0)'
    g.add('C', f'{leg}_suspension', role='suspension_spring',
          effort_law=f'-{stiffness}*(({s_depth})**2/(2*pad_depth) + {r_depth})',
          energy=f'{stiffness}*(({s_depth})**3/(6*pad_depth) + ({r_depth})**2/2'
                 f' + ({s_depth})*({r_depth})/2)')
    g.add('R', f'{leg}_suspension_damper', role='suspension_damping',
          effort_law=f'{damping}*f*min(max(-{height}, 0), pad_depth)/pad_depth')
    g.connect(f'{leg}_suspension_joint', f'{leg}_suspension')
    g.connect(f'{leg}_suspension_joint', f'{leg}_suspension_damper')
    s_h = f'min(max(-{height}, 0), pad_depth)'
    return f'{stiffness}*(({s_h})**2/(2*pad_depth) + max(-{height} - pad_depth, 0))'


def _world_speed(axis: str, hip, leg: str, t1: str, t2: str) -> str:
    """Write the foot's world velocity along ``axis`` as a state expression (friction laws)."""
    half = 'L_leg/2'
    rx = f'({hip[0]} + {half}*sin({t1}) + {half}*sin({t2}))'
    ry = f'({hip[1]})'
    rz = f'({hip[2]} - {half}*cos({t1}) - {half}*cos({t2}))'
    w1 = f'(p_{leg}_link1_link_inertia/I_w)'
    w2 = f'(p_{leg}_link2_link_inertia/I_w)'
    w = {k: _omega(k) for k in _AXES}
    body = {
        'x': f'{_velocity("x")} + {w["y"]}*{rz} - {w["z"]}*{ry}'
             f' + {half}*cos({t1})*{w1} + {half}*cos({t2})*{w2}',
        'y': f'{_velocity("y")} + {w["z"]}*{rx} - {w["x"]}*{rz}',
        'z': f'{_velocity("z")} + {w["x"]}*{ry} - {w["y"]}*{rx}'
             f' + {half}*sin({t1})*{w1} + {half}*sin({t2})*{w2}',
    }
    return ' + '.join(f'({_R[(axis, k)]})*({body[k]})' for k in _AXES)


QUAD3D_LEGS = {
    'front_left': ('front', ('l1', 'c', '-h'), ('K_f1', 'R_f')),
    'front_right': ('front', ('l1', '-c', '-h'), ('K_f1', 'R_f')),
    'rear_left': ('rear', ('-l2', 'c', '-h'), ('K_r1', 'R_r')),
    'rear_right': ('rear', ('-l2', '-c', '-h'), ('K_r1', 'R_r')),
}


def build_spatial(g: BondGraph, held: bool = False) -> dict[str, list[JointParts]]:
    """
    Add body and the four legs of ``quad3d`` to ``g``; return each leg's joint parts.

    :param held: the hips held by their suspensions (``quad3d_held``) instead of foot contact.
    """
    add_rigid_body(g)
    return {leg: list(add_spatial_leg(g, leg, group, hip, suspension, held))
            for leg, (group, hip, suspension) in QUAD3D_LEGS.items()}
