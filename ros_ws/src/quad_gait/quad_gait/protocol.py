"""
The wire protocol of the project's topics: stamps, stamp labels and labelled arrays.

The one reader and the one writer of it: every node and tool builds and reads these through
this module. It builds ROS messages (``std_msgs``, ``builtin_interfaces``) but never imports
``rclpy``.

Labelled arrays (``std_msgs/Float64MultiArray``) follow one convention on every topic of the
project: ``layout.dim[i].label`` names ``data[i]`` and that dimension has ``size`` 1 and
``stride`` 1, so ``dict(zip((d.label for d in msg.layout.dim), msg.data))`` reads a message.
A command (``motor_currents``) may carry one more dimension after its data dimensions, with
the label ``stamp=<sec>.<nanosec>`` (nanoseconds as nine digits) and ``size`` 0: the stamp of
the ``joint_states`` message the command answers. That is how the simulator tells a stale
command from a fresh one and, in lockstep, the answer it waits for.
"""

import math
import struct
from typing import Iterable, Sequence

from builtin_interfaces.msg import Time
import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

STAMP_PREFIX = 'stamp='


def ns_of_time(t: float) -> int:
    """Convert simulation time [s] to integer nanoseconds (the plant's t sums float steps)."""
    return int(round(t * 1e9))


def stamp(ns: int) -> Time:
    """Build a ``builtin_interfaces/Time`` from integer nanoseconds."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(time_msg: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def cdr_byte_order(data: bytes) -> str:
    """Return the struct byte order of serialized CDR: its header's 0x0001 is little-endian."""
    return '<' if len(data) > 1 and data[1] & 1 else '>'


def cdr_stamp_ns(data: bytes) -> int | None:
    """
    Return the stamp (ns) of a serialized message whose first field is a Header or a Time.

    Read without deserializing: sec (int32) and nanosec (uint32) follow the 4-byte CDR
    encapsulation header. None for bytes too short to hold one.
    """
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from(cdr_byte_order(data) + 'iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def yaw_of(q) -> float:
    """Return the heading (rad, about z) of a geometry_msgs/Quaternion (the odometry's)."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def stamp_label(ns: int) -> str:
    """Return the layout label that says which state a command answers."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return f'{STAMP_PREFIX}{sec}.{nanosec:09d}'


def parse_stamp_label(label: str) -> int:
    """
    Read a ``stamp=<sec>.<nanosec>`` label.

    :return: the stamp in nanoseconds.
    :raises ValueError: the label is not of that form.
    """
    sec, dot, nanosec = label[len(STAMP_PREFIX):].partition('.')
    if (not label.startswith(STAMP_PREFIX) or not dot or not sec.isdigit()
            or not nanosec.isdigit() or len(nanosec) != 9):
        raise ValueError(f'layout label {label!r} is not stamp=<sec>.<nanosec, 9 digits>')
    return int(sec) * 1_000_000_000 + int(nanosec)


def labelled_layout_dims(labels: Iterable[str]) -> list[MultiArrayDimension]:
    """One size-1 dimension per element, labelled with the element's name."""
    return [MultiArrayDimension(label=str(name), size=1, stride=1) for name in labels]


def labelled_array(labels: Sequence[str] | list[MultiArrayDimension], values: Sequence[float],
                   answers_ns: int | None = None) -> Float64MultiArray:
    """
    Build a labelled ``Float64MultiArray`` (the module's convention).

    :param labels: element names, or dimensions made once by :func:`labelled_layout_dims`.
    :param values: the data, one value per label.
    :param answers_ns: stamp of the state this message answers or belongs to.
    """
    msg = Float64MultiArray()
    dims = labels if labels and isinstance(labels[0], MultiArrayDimension) else \
        labelled_layout_dims(labels)
    if answers_ns is not None:
        dims = list(dims) + [MultiArrayDimension(label=stamp_label(answers_ns), size=0,
                                                 stride=0)]
    msg.layout.dim = dims
    msg.data = [float(v) for v in values]
    return msg


def read_labelled(msg: Float64MultiArray) -> tuple[tuple[str, ...], np.ndarray, str | None]:
    """
    Split a labelled array into its data labels, its data and its stamp label (if any).

    :return: (labels, data, stamp label or None); labels is empty for an unlabelled array.
    """
    labels = [d.label for d in msg.layout.dim]
    stamp_text = None
    if labels and labels[-1].startswith(STAMP_PREFIX):
        stamp_text = labels.pop()
    return tuple(labels), np.asarray(msg.data, dtype=float), stamp_text
