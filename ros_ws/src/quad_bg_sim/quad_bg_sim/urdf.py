"""
URDF text of a model, for the simulator's ``robot_description`` topic.

The tree is ``base_link`` (a box spanning the hips) with one chain per leg. The link angles
the simulator publishes on ``joint_states`` are absolute (from the vertical, MODEL.md §2),
while a URDF joint turns its child relative to its parent; so below every link but the last a
``<joint>_upright`` joint mimics the link's joint with multiplier −1, which turns the next frame
back to the body's orientation, and the next link's joint then takes the absolute angle. A
``robot_state_publisher`` fed with ``joint_states`` therefore draws the legs as the simulator
has them. Joint axes are −y: a positive angle swings the link forward (+x). The tree is
:func:`quad_bg_sim.geometry.frame_tree`'s, which the simulator's own TF also carries, so either
source gives the same frames.
"""

from xml.sax.saxutils import quoteattr

from .geometry import BASE_LINK, frame_tree, FrameJoint, hips_3d
from .models import Model

_LINK_RADIUS = 0.02
_FOOT_RADIUS = 0.035
_BODY_THICKNESS = 0.08


def _f(value: float) -> str:
    return f'{float(value):.6g}'


def _box(name: str, size: tuple[float, float, float], material: str) -> list[str]:
    sx, sy, sz = (_f(v) for v in size)
    return [f'  <link name={quoteattr(name)}>',
            '    <visual>',
            f'      <geometry><box size="{sx} {sy} {sz}"/></geometry>',
            f'      <material name="{material}"/>',
            '    </visual>',
            '  </link>']


def _joint(model: Model, joint: FrameJoint, prefix: str) -> list[str]:
    x, y, z = (_f(v) for v in joint.origin)
    kind = 'fixed' if joint.kind == 'fixed' else 'revolute'
    lines = [f'  <joint name={quoteattr(joint.name)} type="{kind}">',
             f'    <parent link={quoteattr(prefix + joint.parent)}/>',
             f'    <child link={quoteattr(prefix + joint.child)}/>',
             f'    <origin xyz="{x} {y} {z}" rpy="0 0 0"/>']
    if kind == 'revolute':
        lines += ['    <axis xyz="0 -1 0"/>',
                  '    <limit lower="-3.14159" upper="3.14159" effort="1e6" velocity="100"/>']
    if joint.kind == 'upright':
        mimic = model.joints[joint.index]
        lines.append(f'    <mimic joint={quoteattr(mimic)} multiplier="-1" offset="0"/>')
    lines.append('  </joint>')
    return lines


def urdf_from_model(model: Model, frame_prefix: str = '') -> str:
    """
    Write the URDF of ``model``: body box, legs as cylinders, feet as spheres.

    The links and joints are :func:`quad_bg_sim.geometry.frame_tree`'s, the frames the
    simulator's TF carries (quad_bg_sim/messages.py, ``TransformMessages``).

    :param model: a built model (hips and link lengths are read from it).
    :param frame_prefix: prepended to every link name (the TF frames of a namespaced robot,
        e.g. ``robot1/``); joint names, which ``joint_states`` uses, are never prefixed.
    :return: the URDF document.
    """
    hips = hips_3d(model)
    xs = [h[0] for h in hips.values()]
    ys = [h[1] for h in hips.values()]
    size = (max(max(xs) - min(xs), 0.1), max(max(ys) - min(ys), 0.1), _BODY_THICKNESS)
    lines = ['<?xml version="1.0"?>',
             f'<robot name={quoteattr(model.name)}>',
             '  <material name="body"><color rgba="0.6 0.6 0.65 1"/></material>',
             '  <material name="link"><color rgba="0.2 0.4 0.8 1"/></material>',
             '  <material name="foot"><color rgba="0.1 0.7 0.2 1"/></material>']
    lines += _box(frame_prefix + BASE_LINK, size, 'body')
    for joint in frame_tree(model):
        lines += _joint(model, joint, frame_prefix)
        child = quoteattr(frame_prefix + joint.child)
        if joint.kind == 'revolute':
            length = model.link_lengths[joint.name]
            lines += [f'  <link name={child}>',
                      '    <visual>',
                      f'      <origin xyz="0 0 {_f(-length / 2)}" rpy="0 0 0"/>',
                      f'      <geometry><cylinder radius="{_f(_LINK_RADIUS)}" '
                      f'length="{_f(length)}"/></geometry>',
                      '      <material name="link"/>',
                      '    </visual>',
                      '  </link>']
        elif joint.kind == 'upright':
            lines += [f'  <link name={child}/>']
        else:
            lines += [f'  <link name={child}>',
                      '    <visual>',
                      f'      <geometry><sphere radius="{_f(_FOOT_RADIUS)}"/></geometry>',
                      '      <material name="foot"/>',
                      '    </visual>',
                      '  </link>']
    lines.append('</robot>')
    return '\n'.join(lines) + '\n'
