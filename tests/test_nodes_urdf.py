"""
The URDF of ``robot_description``.

A tree of the model's joints whose forward kinematics, fed with the absolute link angles of
``joint_states``, puts every foot where the simulator has it.
"""

import math
import pathlib
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support  # noqa: E402,F401,I100  (puts the packages on sys.path)

from quad_bg_sim.geometry import leg_points  # noqa: E402,I100
from quad_bg_sim.models import build_model  # noqa: E402
from quad_bg_sim.urdf import urdf_from_model  # noqa: E402


def _axis_rotation(axis, angle):
    x, y, z = axis / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + s * k + (1 - c) * k @ k


def forward_kinematics(urdf: str, positions: dict[str, float]) -> dict[str, np.ndarray]:
    """Every link's origin in base_link, as robot_state_publisher computes it (mimic too)."""
    root = ET.fromstring(urdf)
    joints = {j.get('name'): j for j in root.findall('joint')}
    child_of = {j.find('child').get('link'): j for j in joints.values()}

    def position(joint):
        mimic = joint.find('mimic')
        if mimic is not None:
            return float(mimic.get('multiplier')) * positions[mimic.get('joint')] + float(
                mimic.get('offset'))
        return positions.get(joint.get('name'), 0.0)

    frames = {'base_link': (np.zeros(3), np.eye(3))}

    def frame(link):
        if link not in frames:
            joint = child_of[link]
            p, r = frame(joint.find('parent').get('link'))
            xyz = np.array([float(v) for v in joint.find('origin').get('xyz').split()])
            rot = np.eye(3)
            if joint.get('type') == 'revolute':
                axis = np.array([float(v) for v in joint.find('axis').get('xyz').split()])
                rot = _axis_rotation(axis, position(joint))
            frames[link] = (p + r @ xyz, r @ rot)
        return frames[link]

    return {link.get('name'): frame(link.get('name'))[0] for link in root.findall('link')}


@pytest.mark.parametrize('model_id', ['leg', 'biped_single', 'biped', 'quad', 'quad3d',
                                      'quad3d_held'])
def test_urdf_feet_are_where_the_simulator_has_them(model_id):
    model = build_model(model_id)
    urdf = urdf_from_model(model)
    root = ET.fromstring(urdf)
    assert root.tag == 'robot' and root.get('name') == model_id
    revolute = [j.get('name') for j in root.findall('joint') if j.get('type') == 'revolute'
                and j.find('mimic') is None]
    assert revolute == list(model.joints)
    rng = np.random.default_rng(7)
    for _ in range(5):
        theta = rng.uniform(-1.0, 1.0, len(model.joints))
        frames = forward_kinematics(urdf, dict(zip(model.joints, theta)))
        for leg, points in leg_points(model, theta).items():
            # Planar hips are (x, y) at the body's height; the 3D model's are 0.1 m below it.
            hx, hy, hz = (*model.hips[leg], 0.0)[:3]
            foot = frames[f'{leg}_foot']
            assert foot == pytest.approx([hx + points[-1][0], hy, hz + points[-1][1]], abs=1e-9)


def test_urdf_mimic_joints_undo_the_upper_link():
    urdf = urdf_from_model(build_model('leg'))
    root = ET.fromstring(urdf)
    mimics = {j.get('name'): j.find('mimic') for j in root.findall('joint')
              if j.find('mimic') is not None}
    assert list(mimics) == ['leg_link1_upright']
    assert mimics['leg_link1_upright'].get('joint') == 'leg_link1'
    assert float(mimics['leg_link1_upright'].get('multiplier')) == -1.0
