"""
In-memory bag builders shared by the bag tests (tests/ and this package's unit tests).

Payloads are built without rclpy: ``std_msgs/String`` by hand in canonical CDR (the writer tests
compare bytes against it), every other message with the rosbags type store, an implementation
independent of the project's tools. A test file imports this module after putting this folder on
``sys.path``::

    sys.path.insert(0, str(<repo>/'ros_ws'/'src'/'quad_msgs_tools'/'test'))
    from bagfactory import cdr_string  # noqa: E402,I100

:class:`SimRecording` writes a bag with the topics, labels and stamp labels the simulator and
the gait node publish, sample by sample, so the bag readers can be tested on a run whose every
number is known, in milliseconds and with no DDS.
"""

from functools import lru_cache
import pathlib
import struct
from typing import Any, Iterable, Mapping, Sequence

STRING = 'std_msgs/msg/String'
STRING_DEF = b'string data\n'
ZERO_HASH = 'RIHS01_' + '0' * 64


def cdr_string(text: str) -> bytes:
    """Serialize std_msgs/String the canonical way (little-endian CDR, 4-byte header)."""
    data = text.encode() + b'\0'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(data)) + data


class ManualClock:
    """A manual monotonic clock, so chunks close exactly where a test wants them to."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def foreign_mcap(path, profile: str = 'ros2', schema=(STRING, 'ros2msg'), encoding: str = 'cdr',
                 **writer_options) -> pathlib.Path:
    """
    Write an MCAP file with the mcap package: one String 'x' on /a at log time 5.

    :param schema: (name, encoding) of the schema, or None for a channel without one.
    :param encoding: the channel's message encoding.
    :param writer_options: options of :class:`mcap.writer.Writer` (chunking, compression).
    """
    from mcap.writer import Writer
    with open(path, 'wb') as f:
        w = Writer(f, **writer_options)
        w.start(profile=profile, library='test')
        sid = w.register_schema(schema[0], schema[1], STRING_DEF) if schema else 0
        cid = w.register_channel('/a', encoding, sid)
        w.add_message(cid, 5, cdr_string('x'), 5)
        w.finish()
    return pathlib.Path(path)


def string_bag(path, times: Iterable[int] = (1, 2, 3), topic: str = '/a',
               type_name: str = STRING, text: str | None = None,
               definition: str | None = None) -> pathlib.Path:
    """
    Write a bag with the project's writer: one String per log time (its text the time).

    :param text: the text of every message (default: the log time).
    :param definition: the schema text to store (default: the installed definition); with
        it, the type need not be installed (and gets a zero type hash).
    """
    from quad_msgs_tools.metadata import TopicMetadata
    from quad_msgs_tools.writer import BagWriter
    options: dict[str, Any] = {}
    if definition is not None:
        from quad_msgs_tools.msgdefs import MessageDefinition
        options = {'definitions': lambda _: MessageDefinition(type_name, 'ros2msg', definition),
                   'type_hashes': lambda _: ZERO_HASH}
    with BagWriter(path, fsync=False, **options) as w:
        w.add_topic(TopicMetadata(topic, type_name))
        for t in times:
            w.write(topic, cdr_string(str(t) if text is None else text), t)
    return pathlib.Path(path)


# -- messages as the nodes publish them (rosbags serializes them) -------------------------------
@lru_cache(maxsize=None)
def typestore():
    """Return the rosbags type store of ROS 2 Jazzy."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _type(name: str):
    return typestore().types[name]


def _header(ns: int, frame_id: str = ''):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return _type('std_msgs/msg/Header')(
        stamp=_type('builtin_interfaces/msg/Time')(sec=sec, nanosec=nanosec), frame_id=frame_id)


def _cdr(msg, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, type_name))


def stamp_label(ns: int) -> str:
    """Return the label naming the state an array answers: stamp=<sec>.<9 digits>."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return f'stamp={sec}.{nanosec:09d}'


def joint_state_cdr(ns: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float] | None = None,
                    effort: Sequence[float] | None = None) -> bytes:
    """Serialize a ``sensor_msgs/JointState`` stamped ``ns``."""
    import numpy as np
    n = len(position)
    msg = _type('sensor_msgs/msg/JointState')(
        header=_header(ns), name=list(names), position=np.asarray(position, dtype=float),
        velocity=np.asarray(velocity if velocity is not None else [0.0] * n, dtype=float),
        effort=np.asarray(effort if effort is not None else [0.0] * n, dtype=float))
    return _cdr(msg, 'sensor_msgs/msg/JointState')


def odometry_cdr(ns: int, pose: Sequence[float], twist: Sequence[float]) -> bytes:
    """
    Serialize a ``nav_msgs/Odometry`` in ``odom`` for ``base_link``, stamped ``ns``.

    :param pose: x, y, z and the quaternion w, x, y, z.
    :param twist: linear x, y, z and angular x, y, z.
    """
    import numpy as np
    t = typestore().types
    x, y, z, qw, qx, qy, qz = (float(v) for v in pose)
    lx, ly, lz, ax, ay, az = (float(v) for v in twist)
    vector = t['geometry_msgs/msg/Vector3']
    msg = t['nav_msgs/msg/Odometry'](
        header=_header(ns, 'odom'), child_frame_id='base_link',
        pose=t['geometry_msgs/msg/PoseWithCovariance'](
            pose=t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=x, y=y, z=z),
                orientation=t['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)),
            covariance=np.zeros(36)),
        twist=t['geometry_msgs/msg/TwistWithCovariance'](
            twist=t['geometry_msgs/msg/Twist'](linear=vector(x=lx, y=ly, z=lz),
                                               angular=vector(x=ax, y=ay, z=az)),
            covariance=np.zeros(36)))
    return _cdr(msg, 'nav_msgs/msg/Odometry')


def labelled_cdr(labels: Sequence[str], data: Sequence[float],
                 stamp: str | int | None = None) -> bytes:
    """
    Serialize a labelled ``std_msgs/Float64MultiArray`` (one size-1 dimension per value).

    :param stamp: the state it answers: nanoseconds (written as the stamp label), a label text
        as it is (to write a malformed one), or None for no stamp dimension.
    """
    import numpy as np
    dim = _type('std_msgs/msg/MultiArrayDimension')
    dims = [dim(label=str(label), size=1, stride=1) for label in labels]
    if stamp is not None:
        dims.append(dim(label=stamp if isinstance(stamp, str) else stamp_label(stamp), size=0,
                        stride=0))
    msg = _type('std_msgs/msg/Float64MultiArray')(
        layout=_type('std_msgs/msg/MultiArrayLayout')(dim=dims, data_offset=0),
        data=np.asarray(data, dtype=float))
    return _cdr(msg, 'std_msgs/msg/Float64MultiArray')


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Return the quaternion (w, x, y, z) of a rotation by ``yaw`` about z."""
    import math
    return math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)


class BagBuilder:
    """
    Collect messages, then write them as one bag with the project's writer.

    Topics are registered in the order they first appear; messages are written in the order
    added, each at its log time (default: one nanosecond after the previous message).
    """

    def __init__(self, path, namespace: str = '', **writer_options) -> None:
        self.path = pathlib.Path(path)
        self.namespace = namespace.rstrip('/')
        self.writer_options = writer_options
        self.types: dict[str, str] = {}
        self.messages: list[tuple[str, bytes, int]] = []
        self._log = 0

    def topic(self, name: str) -> str:
        """Return the full name of a relative topic name under the namespace."""
        return f'{self.namespace}/{name}'

    def add(self, name: str, type_name: str, data: bytes, log_time: int | None = None) -> None:
        """Add one serialized message on the relative topic ``name``."""
        topic = self.topic(name)
        self.types.setdefault(topic, type_name)
        self._log = self._log + 1 if log_time is None else int(log_time)
        self.messages.append((topic, data, self._log))

    def write(self) -> pathlib.Path:
        """Write the bag; return its directory."""
        from quad_msgs_tools.metadata import TopicMetadata
        from quad_msgs_tools.writer import BagWriter
        options = {'fsync': False, **self.writer_options}
        with BagWriter(self.path, **options) as w:
            for topic, type_name in self.types.items():
                w.add_topic(TopicMetadata(topic, type_name))
            for topic, data, log_time in self.messages:
                w.write(topic, data, log_time, log_time)
        return self.path


def contact_labels(legs: Sequence[str], axes: Sequence[str] = ('t', 'n')) -> list[str]:
    """Return the labels of ``foot_contacts``: per leg stance, F and slip on each axis."""
    a, b = axes
    return [f'{leg}/{q}' for leg in legs for q in ('stance', f'F_{a}', f'F_{b}', f'slip_{a}',
                                                   f'slip_{b}')]


class SimRecording(BagBuilder):
    """
    A bag as the simulator and the gait node record it (sim_node.py, gait_node.py).

    Per state: ``clock``, ``joint_states``, ``odom``, ``foot_contacts`` (walking models) and
    ``energy`` stamped with the state; per answer: ``joint_references`` (stamped) and
    ``motor_currents`` (labelled by joint, stamp label of the state answered). ``sim_info`` and
    ``gait_info`` are JSON strings.

    :param joints: joint names.
    :param legs: leg names (empty: no ``foot_contacts``).
    :param power_names: the plant's energy groups (the labels of ``energy`` before
        ``stored_change`` and ``power_balance_residual``).
    """

    def __init__(self, path, joints: Sequence[str], legs: Sequence[str] = (),
                 power_names: Sequence[str] = (), namespace: str = '',
                 **writer_options) -> None:
        super().__init__(path, namespace, **writer_options)
        self.joints, self.legs, self.power_names = tuple(joints), tuple(legs), tuple(power_names)

    def info(self, sim: Mapping[str, Any] | None = None,
             gait: Mapping[str, Any] | None = None) -> None:
        """Add the latched ``sim_info`` / ``gait_info`` JSON strings."""
        import json
        if sim is not None:
            self.add('sim_info', STRING, cdr_string(json.dumps(sim)))
        if gait is not None:
            self.add('gait_info', STRING, cdr_string(json.dumps(gait)))

    def state(self, ns: int, theta: Sequence[float], omega: Sequence[float] | None = None,
              pose: Sequence[float] = (0, 0, 0, 1, 0, 0, 0),
              twist: Sequence[float] = (0, 0, 0, 0, 0, 0),
              contacts: Mapping[str, Sequence[float]] | None = None,
              energies: Sequence[float] | None = None, stored_change: float = 0.0,
              residual: float = 0.0, log_time: int | None = None) -> None:
        """
        Add the messages of one published state.

        :param contacts: per leg (stance 1/0, F_t, F_n, slip_t, slip_n); default all stance.
        :param energies: cumulative J per power group; default zeros.
        """
        clock = _type('rosgraph_msgs/msg/Clock')(clock=_header(ns).stamp)
        self.add('clock', 'rosgraph_msgs/msg/Clock', _cdr(clock, 'rosgraph_msgs/msg/Clock'),
                 log_time)
        self.add('joint_states', 'sensor_msgs/msg/JointState',
                 joint_state_cdr(ns, self.joints, theta, omega))
        self.add('odom', 'nav_msgs/msg/Odometry', odometry_cdr(ns, pose, twist))
        if self.legs:
            contacts = contacts or {}
            values = [v for leg in self.legs for v in contacts.get(leg, (1.0, 0, 0, 0, 0))]
            self.add('foot_contacts', 'std_msgs/msg/Float64MultiArray',
                     labelled_cdr(contact_labels(self.legs), values, ns))
        groups = list(energies) if energies is not None else [0.0] * len(self.power_names)
        self.add('energy', 'std_msgs/msg/Float64MultiArray', labelled_cdr(
            [*self.power_names, 'stored_change', 'power_balance_residual'],
            [*groups, stored_change, residual], ns))

    def answer(self, ns: int, reference: Sequence[float], currents: Sequence[float],
               labels: Sequence[str] | None = None, stamp: str | int | None = None,
               log_time: int | None = None) -> None:
        """
        Add the gait node's answer to the state ``ns``: its reference and its currents.

        :param labels: the currents' labels (default the joints).
        :param stamp: the currents' stamp label (default the state answered, ``ns``).
        """
        self.add('joint_references', 'sensor_msgs/msg/JointState',
                 joint_state_cdr(ns, self.joints, reference), log_time)
        self.add('motor_currents', 'std_msgs/msg/Float64MultiArray', labelled_cdr(
            self.joints if labels is None else labels, currents, ns if stamp is None else stamp))
