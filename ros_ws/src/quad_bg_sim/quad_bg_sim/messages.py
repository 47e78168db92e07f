"""
The ROS messages the simulator publishes, built from observations; and the joint states read.

The only quad_bg_sim module that builds ROS messages (it never imports ``rclpy``); stamps and
labelled arrays follow :mod:`quad_gait.protocol`.
"""

import math
from typing import Sequence

from geometry_msgs.msg import Point, TransformStamped
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, MultiArrayDimension, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from quad_gait.protocol import labelled_array, stamp, stamp_label

from .geometry import (BASE_LINK, frame_tree, hips_3d, joint_angle, joint_quaternion, ODOM,
                       robot_points, rotation)
from .models import Model
from .observation import Observation


def clock_msg(ns: int) -> Clock:
    """``rosgraph_msgs/Clock`` at ``ns``."""
    return Clock(clock=stamp(ns))


def joint_state_msg(ns: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float], effort: Sequence[float] = ()) -> JointState:
    """``sensor_msgs/JointState`` stamped ``ns``."""
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def read_joint_state(msg: JointState, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """
    Positions and velocities of ``names`` from a JointState, in that order.

    :raises ValueError: a joint is missing, a field has the wrong length or is not finite.
    """
    n = len(msg.name)
    if len(msg.position) != n or len(msg.velocity) != n:
        raise ValueError(f'joint_states: {n} names but {len(msg.position)} positions and '
                         f'{len(msg.velocity)} velocities')
    if tuple(msg.name) == tuple(names):
        theta, omega = np.array(msg.position), np.array(msg.velocity)
    else:
        where = {name: i for i, name in enumerate(msg.name)}
        missing = [j for j in names if j not in where]
        if missing:
            raise ValueError(f'joint_states: no joint {missing[0]!r} (names: '
                             f'{", ".join(msg.name)})')
        idx = [where[j] for j in names]
        theta, omega = np.array(msg.position)[idx], np.array(msg.velocity)[idx]
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(omega))):
        raise ValueError('joint_states: a position or velocity is not finite')
    return theta, omega


# Odometry variances. A simulator's odometry is its ground truth: a DOF the model has is exact
# (a tiny variance, kept positive so a filter can invert it); one a planar model does not have
# (z, roll, pitch and their rates) is fixed by the model, not measured: a huge variance says
# "ignore", the convention of planar odometry (docs/model.md, "Frames").
EXACT_VARIANCE = 1e-12
UNMODELLED_VARIANCE = 1e6


def odometry_covariance(spatial: bool) -> list[float]:
    """
    Return the 6x6 row-major covariance of odom's pose and of its twist (the same diagonal).

    Order x, y, z, roll, pitch, yaw; the planar models lack z, roll and pitch.
    """
    diag = [EXACT_VARIANCE] * 6 if spatial else [
        EXACT_VARIANCE, EXACT_VARIANCE, UNMODELLED_VARIANCE, UNMODELLED_VARIANCE,
        UNMODELLED_VARIANCE, EXACT_VARIANCE]
    cov = [0.0] * 36
    for i, v in enumerate(diag):
        cov[7 * i] = v
    return cov


def odometry_msg(ns: int, pose: np.ndarray, twist: np.ndarray, prefix: str = '',
                 spatial: bool = True) -> Odometry:
    """
    Build the ``nav_msgs/Odometry`` of the body: pose in ``odom``, twist in ``base_link``.

    :param pose: x, y, z [m] (base_link's origin, planar models: at their drawing height) and
        the orientation quaternion w, x, y, z; shape (7,).
    :param twist: body-frame linear [m/s] and angular [rad/s] velocity; shape (6,).
    :param prefix: the frame prefix (``robot1/``).
    :param spatial: whether the model has all six DOFs (see :func:`odometry_covariance`).
    """
    msg = Odometry()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = prefix + ODOM
    msg.child_frame_id = prefix + BASE_LINK
    msg.pose.covariance = msg.twist.covariance = odometry_covariance(spatial)
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in pose[:3])
    q = p.orientation
    q.w, q.x, q.y, q.z = (float(v) for v in pose[3:7])
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in twist[:3])
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in twist[3:6])
    return msg


def yaw_of(msg: Odometry) -> float:
    """Return the yaw angle of an odometry pose."""
    q = msg.pose.pose.orientation
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def contact_fields(axes: Sequence[str] = ('t', 'n')) -> tuple[str, ...]:
    """
    Return the quantities of ``foot_contacts`` per leg, in order.

    :param axes: the model's traction axes: ``('t', 'n')`` (leg plane, tangential and normal)
        for the planar models, ``('x', 'y')`` (world) for the 3D one.
    :return: stance, then the traction force and the slip along each axis.
    """
    a, b = axes
    return ('stance', f'F_{a}', f'F_{b}', f'slip_{a}', f'slip_{b}')


def contact_labels(legs: Sequence[str], axes: Sequence[str] = ('t', 'n')) -> list[str]:
    """Return the labels of ``foot_contacts``: ``<leg>/<quantity>`` per leg and quantity."""
    return [f'{leg}/{q}' for leg in legs for q in contact_fields(axes)]


def contact_values(obs: Observation) -> np.ndarray:
    """Return ``foot_contacts`` data: per leg stance (1/0), 2 forces [N], 2 slips [m/s]."""
    table = np.vstack([obs.stance.astype(float), obs.traction])
    return table.T.reshape(-1)


def energy_labels(power_names: Sequence[str]) -> list[str]:
    """Labels of ``energy``: every plant group, then the stored change and the residual."""
    return list(power_names) + ['stored_change', 'power_balance_residual']


def energy_values(obs: Observation) -> np.ndarray:
    """``energy`` data: cumulative J per group, stored energy change J, relative residual."""
    return np.concatenate([obs.energies, [obs.stored_change, obs.residual]])


class StateMessages:
    """
    The per-tick messages, built once and refilled at every tick.

    Constructing an Odometry (two 36-element covariances) and five other messages at every tick
    costs as much as publishing them.

    rclpy serializes a message when it is published, so refilling it afterwards is safe.

    :param joints: joint names (``joint_states``, ``motor_power`` labels).
    :param legs: leg names of ``foot_contacts`` (empty: no such topic).
    :param axes: the model's traction axes.
    :param power_names: the plant's power groups (``energy`` labels).
    :param lift: height added to the pose's z on ``odom``: the planar models' hip height (see
        :func:`quad_bg_sim.geometry.hip_height`), 0 for the 3D model.
    :param prefix: the TF frame prefix of ``odom``'s frames (``robot1/``).
    :param spatial: whether the model has all six DOFs (odom's covariances).
    """

    def __init__(self, joints: Sequence[str], legs: Sequence[str], axes: Sequence[str],
                 power_names: Sequence[str], lift: float = 0.0, prefix: str = '',
                 spatial: bool = True) -> None:
        self.clock = Clock()
        self.joint_states = JointState(name=list(joints))
        self.lift = float(lift)
        self.odom = Odometry()
        self.odom.header.frame_id = prefix + ODOM
        self.odom.child_frame_id = prefix + BASE_LINK
        self.odom.pose.covariance = self.odom.twist.covariance = odometry_covariance(spatial)
        self.foot_contacts = labelled_array(contact_labels(legs, axes),
                                            [0.0] * 5 * len(legs)) if legs else None
        self.motor_power = labelled_array(joints, [0.0] * len(joints))
        self.energy = labelled_array(energy_labels(power_names), [0.0] * (len(power_names) + 2))
        self._arrays = [m for m in (self.foot_contacts, self.motor_power, self.energy) if m]
        self._labels = [list(m.layout.dim) for m in self._arrays]

    def fill(self, obs: Observation) -> 'StateMessages':
        """Write ``obs`` into every message and return self."""
        t = stamp(obs.ns)
        self.clock.clock = t
        js = self.joint_states
        js.header.stamp = t
        js.position = obs.theta.tolist()
        js.velocity = obs.omega.tolist()
        js.effort = obs.torque.tolist()
        od = self.odom
        od.header.stamp = t
        p, q, tw = od.pose.pose.position, od.pose.pose.orientation, od.twist.twist
        p.x, p.y, p.z, q.w, q.x, q.y, q.z = obs.pose.tolist()
        p.z += self.lift
        (tw.linear.x, tw.linear.y, tw.linear.z,
         tw.angular.x, tw.angular.y, tw.angular.z) = obs.twist.tolist()
        if self.foot_contacts is not None:
            self.foot_contacts.data = contact_values(obs).tolist()
        self.motor_power.data = obs.drive_power.tolist()
        self.energy.data = energy_values(obs).tolist()
        # The arrays have no header: a last, empty dimension names the state they belong to
        # (the convention of motor_currents), so a bag reader can match them exactly.
        time_dim = MultiArrayDimension(label=stamp_label(obs.ns), size=0, stride=0)
        for msg, labels in zip(self._arrays, self._labels):
            msg.layout.dim = labels + [time_dim]
        return self


def description_msg(urdf: str) -> String:
    """``std_msgs/String`` with the URDF."""
    return String(data=urdf)


_GREY = ColorRGBA(r=0.6, g=0.6, b=0.65, a=1.0)
_LINK = ColorRGBA(r=0.2, g=0.4, b=0.8, a=1.0)
_STANCE = ColorRGBA(r=0.1, g=0.7, b=0.2, a=1.0)
_SWING = ColorRGBA(r=0.95, g=0.55, b=0.1, a=1.0)


class MarkerBuilder:
    """
    ``visualization_msgs/MarkerArray`` of the robot in ``odom``: body, links, feet.

    RViz or Foxglove show the robot from this alone, with no TF tree. Feet are green in stance
    and orange in swing.

    :param model: the model drawn.
    :param lift: height added to the body pose, m: the planar models' hip height (see
        :func:`hip_height`), 0 for the 3D model, whose pose has its own height.
    :param prefix: the TF frame prefix (the markers are in ``<prefix>odom``).
    """

    def __init__(self, model: Model, lift: float, prefix: str = '') -> None:
        self.model = model
        self.lift = float(lift)
        self.frame = prefix + ODOM
        hips = hips_3d(model)
        xs = [h[0] for h in hips.values()]
        ys = [h[1] for h in hips.values()]
        self.size = (max(max(xs) - min(xs), 0.1), max(max(ys) - min(ys), 0.1), 0.08)
        self.centre = np.array([sum(xs) / len(xs), sum(ys) / len(ys),
                                sum(h[2] for h in hips.values()) / len(hips)])

    def build(self, ns: int, obs: Observation) -> MarkerArray:
        """Build the markers of one state."""
        pose = obs.pose
        r = rotation(pose[3:7])
        centre = np.asarray(pose[:3]) + np.array([0.0, 0.0, self.lift]) + r @ self.centre
        body = self._marker(ns, 'body', Marker.CUBE, self.frame)
        body.pose.position.x, body.pose.position.y, body.pose.position.z = (
            float(v) for v in centre)
        q = body.pose.orientation
        q.w, q.x, q.y, q.z = (float(v) for v in pose[3:7])
        body.scale.x, body.scale.y, body.scale.z = self.size
        body.color = _GREY
        links = self._marker(ns, 'links', Marker.LINE_LIST, self.frame)
        links.scale.x = 0.03
        links.color = _LINK
        feet = self._marker(ns, 'feet', Marker.SPHERE_LIST, self.frame)
        feet.scale.x = feet.scale.y = feet.scale.z = 0.07
        feet.color = _STANCE
        stance = dict(zip(self.model.legs, obs.stance)) if len(obs.stance) else {}
        for leg, points in robot_points(self.model, pose, obs.theta, self.lift).items():
            world = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
            for a, b in zip(world[:-1], world[1:]):
                links.points += [a, b]
            feet.points.append(world[-1])
            feet.colors.append(_STANCE if stance.get(leg, False) else _SWING)
        return MarkerArray(markers=[body, links, feet])

    @staticmethod
    def _marker(ns: int, name: str, kind: int, frame: str) -> Marker:
        m = Marker()
        m.header.stamp = stamp(ns)
        m.header.frame_id = frame
        m.ns = name
        m.id = 0
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        return m


def _transform(parent: str, child: str, xyz: Sequence[float]) -> TransformStamped:
    t = TransformStamped()
    t.header.frame_id = parent
    t.child_frame_id = child
    tr = t.transform.translation
    tr.x, tr.y, tr.z = (float(v) for v in xyz)
    t.transform.rotation.w = 1.0
    return t


class TransformMessages:
    """
    The robot's TF: ``/tf`` (odom → base_link and every moving link) and ``/tf_static``.

    The frames are :func:`quad_bg_sim.geometry.frame_tree`'s, the URDF's links
    (quad_bg_sim/urdf.py), so RViz's RobotModel and TF displays need no other node, and a
    robot_state_publisher fed with ``joint_states`` and ``robot_description`` computes the
    same link transforms (this class then publishes odom → base_link only: ``links`` False).
    Moving joints (revolute, upright) go on ``/tf`` at every fill; fixed ones (the feet) on
    ``/tf_static``, as robot_state_publisher does.

    :param model: the model.
    :param lift: height added to the pose (as on ``odom``): base_link's origin is odom's pose.
    :param prefix: prepended to every frame name.
    :param links: whether the link frames are published too (else odom → base_link only).
    """

    def __init__(self, model: Model, lift: float = 0.0, prefix: str = '',
                 links: bool = True) -> None:
        self.lift = float(lift)
        tree = frame_tree(model)
        self.moving = [j for j in tree if j.kind != 'fixed'] if links else []
        self.fixed = [j for j in tree if j.kind == 'fixed'] if links else []
        self.base = _transform(prefix + ODOM, prefix + BASE_LINK, (0.0, 0.0, 0.0))
        self._joints = [_transform(prefix + j.parent, prefix + j.child, j.origin)
                        for j in self.moving]
        self.tf = TFMessage(transforms=[self.base] + self._joints)
        self._static = [_transform(prefix + j.parent, prefix + j.child, j.origin)
                        for j in self.fixed]

    def fill(self, obs: Observation) -> TFMessage:
        """Write the transforms of ``obs`` into the ``/tf`` message and return it."""
        t = stamp(obs.ns)
        b = self.base
        b.header.stamp = t
        tr, q = b.transform.translation, b.transform.rotation
        tr.x, tr.y, tr.z, q.w, q.x, q.y, q.z = obs.pose.tolist()
        tr.z += self.lift
        theta = obs.theta
        for joint, msg in zip(self.moving, self._joints):
            msg.header.stamp = t
            w, _, y, _ = joint_quaternion(joint_angle(joint, theta))
            q = msg.transform.rotation
            q.w, q.y = w, y
        return self.tf

    def static(self, ns: int = 0) -> TFMessage | None:
        """Return the ``/tf_static`` message stamped ``ns`` (None: no fixed frame)."""
        if not self._static:
            return None
        for msg in self._static:
            msg.header.stamp = stamp(ns)
        return TFMessage(transforms=self._static)
