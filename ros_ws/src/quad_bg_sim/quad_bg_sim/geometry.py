"""
The robot's geometry from a model and its link angles: leg chains, knee and foot points, hips.

Pure numpy (no message packages): the URDF and the markers draw the robot from it.
"""

from dataclasses import dataclass
import math
from typing import Sequence, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .models import Model


def leg_chains(model: 'Model') -> dict[str, tuple[int, ...]]:
    """Each leg's joint indices from the hip down."""
    chains: dict[str, list[int]] = {}
    for i, joint in enumerate(model.joints):
        chains.setdefault(model.leg_of(joint), []).append(i)
    return {leg: tuple(idx) for leg, idx in chains.items()}


def leg_points(model: 'Model', theta: np.ndarray) -> dict[str, np.ndarray]:
    """
    Knee and foot positions relative to each hip, in the leg's sagittal plane.

    Every link adds L_k (sin θ_k, −cos θ_k) (absolute angles from the vertical, positive
    forward), so the foot is at x = L1 sin θ1 + L2 sin θ2, z = −(L1 cos θ1 + L2 cos θ2).

    :return: per leg an array of shape (links + 1, 2): (x, z) of the hip, knee(s), foot.
    """
    out = {}
    for leg, idx in leg_chains(model).items():
        points = np.zeros((len(idx) + 1, 2))
        for k, i in enumerate(idx):
            length = model.link_lengths[model.joints[i]]
            points[k + 1] = points[k] + length * np.array([math.sin(theta[i]),
                                                           -math.cos(theta[i])])
        out[leg] = points
    return out


def hip_height(model: 'Model', theta: np.ndarray) -> float:
    """
    Return the height at which the markers draw the hips.

    The planar models have no vertical freedom, so the body is drawn where the deepest foot of
    the pose ``theta`` touches the ground z = 0.
    """
    return float(max(-p[-1, 1] for p in leg_points(model, theta).values()))


def rotation(q: Sequence[float]) -> np.ndarray:
    """Return the rotation matrix of a unit quaternion (w, x, y, z); shape (3, 3)."""
    w, x, y, z = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def hips_3d(model: 'Model') -> dict[str, np.ndarray]:
    """Return each leg's hip in the body frame (x, y, z); the planar models' hips have z = 0."""
    out = {}
    for leg in leg_chains(model):
        h = tuple(model.hips.get(leg, (0.0, 0.0)))
        out[leg] = np.array((h + (0.0, 0.0, 0.0))[:3], dtype=float)
    return out


def robot_points(model: 'Model', pose: np.ndarray, theta: np.ndarray,
                 lift: float = 0.0) -> dict[str, np.ndarray]:
    """
    Return hip, knee(s) and foot of every leg in ``odom``, from the body pose and link angles.

    Links swing in the body's x-z plane through the hip (the legs' sagittal planes).

    :param pose: x, y, z and quaternion w, x, y, z; shape (7,).
    :param lift: height added to the body (the planar models' hip height, see
        :func:`hip_height`).
    :return: per leg an array of shape (links + 1, 3).
    """
    r = rotation(pose[3:7])
    origin = np.asarray(pose[:3], dtype=float) + np.array([0.0, 0.0, lift])
    hips = hips_3d(model)
    out = {}
    for leg, points in leg_points(model, theta).items():
        body = np.column_stack([hips[leg][0] + points[:, 0],
                                np.full(len(points), hips[leg][1]),
                                hips[leg][2] + points[:, 1]])
        out[leg] = origin + body @ r.T
    return out


BASE_LINK = 'base_link'
ODOM = 'odom'


@dataclass(frozen=True)
class FrameJoint:
    """
    One joint of the robot's frame tree (the URDF's joints, the TF transforms).

    :param name: joint name (URDF; ``joint_states`` names the revolute ones).
    :param parent: parent link (frame) name, without any frame prefix.
    :param child: child link (frame) name.
    :param origin: the child's origin in the parent frame, m.
    :param kind: ``revolute`` (turns the child by the link's absolute angle θ about −y),
        ``upright`` (turns it back by −θ, a mimic joint of multiplier −1) or ``fixed``.
    :param index: index in ``model.joints`` of the angle θ (None for ``fixed``).
    """

    name: str
    parent: str
    child: str
    origin: tuple[float, float, float]
    kind: str
    index: int | None = None


def frame_tree(model: 'Model') -> list[FrameJoint]:
    """
    Return the joints of the robot's tree, parents before children.

    Per leg: ``base_link`` → ``<joint>`` (revolute at the hip; the link's frame, the link along
    its −z), then below every link but the last ``<joint>`` → ``<joint>_upright`` (at the
    link's end, turning back to the body's orientation, so the next revolute joint takes the
    next absolute angle), and after the last ``<joint>`` → ``<leg>_foot`` (fixed, at the end).
    """
    joints = []
    hips = hips_3d(model)
    for leg, idx in leg_chains(model).items():
        parent, origin = BASE_LINK, tuple(float(v) for v in hips[leg])
        for k, i in enumerate(idx):
            name = model.joints[i]
            end = (0.0, 0.0, -float(model.link_lengths[name]))
            joints.append(FrameJoint(name, parent, name, origin, 'revolute', i))
            if k + 1 < len(idx):
                upright = f'{name}_upright'
                joints.append(FrameJoint(upright, name, upright, end, 'upright', i))
                parent, origin = upright, (0.0, 0.0, 0.0)
            else:
                joints.append(FrameJoint(f'{leg}_foot', name, f'{leg}_foot', end, 'fixed'))
    return joints


def joint_quaternion(angle: float) -> tuple[float, float, float, float]:
    """Return the rotation (w, x, y, z) of a joint turned by ``angle`` about its −y axis."""
    half = 0.5 * float(angle)
    return (math.cos(half), 0.0, -math.sin(half), 0.0)


def joint_angle(joint: FrameJoint, theta: Sequence[float]) -> float:
    """Return the angle of a revolute or upright joint for the link angles ``theta``."""
    if joint.index is None:
        return 0.0
    angle = float(theta[joint.index])
    return angle if joint.kind == 'revolute' else -angle
