"""
The recorder's check of a publisher's sequence: stamps read from the CDR bytes, gaps counted.

The simulator stamps every state (``joint_states`` and ``odom`` in their header, ``clock`` in
its time, labelled arrays in a last dimension labelled ``stamp=<sec>.<nanosec>``, parsed by
:mod:`quad_gait.protocol`) and publishes consecutive states one period apart; it re-publishes
its first state while it waits, and a reset starts the stamps again at 0. :func:`stamp_reader`
reads a message's stamp without deserializing it; :class:`SequenceCheck` follows one topic's
stamps in bounded memory and tells how many states are missing between the first and the last,
and where.
"""

import struct
from typing import Callable

from quad_gait.protocol import cdr_byte_order, cdr_stamp_ns, parse_stamp_label

# Types whose first field is a std_msgs/Header or a builtin_interfaces/Time: stamp at offset 0.
_STAMPED_FIRST = ('rosgraph_msgs/msg/Clock',)
_LABELLED = ('std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Float32MultiArray')
# The first positive steps are all kept, so that a gap before the period is known is not missed.
_KEPT_AT_START = 16
# At most this many irregular steps are kept per topic (a run that never settles on a period).
_MAX_KEPT = 10_000


def _stamp_label(data: bytes) -> int | None:
    # MultiArrayLayout: sequence<MultiArrayDimension{string label, uint32 size, stride}>.
    e = cdr_byte_order(data)
    try:
        (n,) = struct.unpack_from(e + 'I', data, 4)
        pos = 8
        label = b''
        for _ in range(n):
            (length,) = struct.unpack_from(e + 'I', data, pos)
            label = data[pos + 4:pos + 4 + length].rstrip(b'\0')
            pos += 4 + length
            pos = 4 + ((pos - 4 + 3) & ~3) + 8
    except struct.error:
        return None
    try:
        return parse_stamp_label(label.decode('ascii'))
    except (UnicodeDecodeError, ValueError):
        return None


def stamp_reader(type_name: str, definition: str = '') -> Callable[[bytes], int | None] | None:
    """
    Choose how to read a stamp (ns) from a message's CDR bytes.

    :param type_name: ``pkg/msg/Type``.
    :param definition: the ``.msg`` text; a type whose first field is a ``std_msgs/Header``
        has its stamp first.
    :return: a function of the bytes (None for a message without a stamp), or None for a
        type that carries none.
    """
    if type_name in _STAMPED_FIRST:
        return cdr_stamp_ns
    if type_name in _LABELLED:
        return _stamp_label
    for line in definition.splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            return cdr_stamp_ns if line.split()[0] in ('std_msgs/Header', 'Header') else None
    return None


class SequenceCheck:
    """
    One topic's stamps, in arrival order: counts, first and last, the steps off the period.

    Memory is bounded: only the irregular steps are kept. The period is the smallest positive
    step seen; a step of k periods is k - 1 missing states; a repeated stamp is the same state
    again; a step back is a restart (a reset).
    """

    def __init__(self) -> None:
        self.messages = 0
        self.states = 0
        self.unstamped = 0
        self.first: int | None = None
        self.last: int | None = None
        self.restarts = 0
        self._min_step: int | None = None
        self._positive = 0
        self._kept: list[tuple[int, int]] = []
        self.overflow = False

    def add(self, stamp: int | None) -> None:
        """Take the next message's stamp (None: the message had none)."""
        self.messages += 1
        if stamp is None:
            self.unstamped += 1
            return
        last = self.last
        self.last = stamp
        if last is None:
            self.first = stamp
            self.states = 1
            return
        step = stamp - last
        if step == 0:
            return
        self.states += 1
        if step < 0:
            self.restarts += 1
            return
        self._positive += 1
        if self._min_step is None or step < self._min_step:
            self._min_step = step
        if self._positive <= _KEPT_AT_START or 2 * step > 3 * self._min_step:
            if len(self._kept) < _MAX_KEPT:
                self._kept.append((last, stamp))
            else:
                self.overflow = True

    @property
    def period_ns(self) -> int | None:
        """The period (smallest positive step), None before two distinct stamps."""
        return self._min_step

    def gaps(self) -> list[dict[str, int]]:
        """
        Return the gaps in the sequence.

        :return: per gap ``after_ns`` and ``before_ns`` (the states either side) and
            ``missing`` (how many states lie between).
        """
        period = self._min_step
        out = []
        for before, after in self._kept:
            step = after - before
            if period and 2 * step > 3 * period:
                out.append({'after_ns': before, 'before_ns': after,
                            'missing': int(round(step / period)) - 1})
        return out

    def summary(self) -> dict:
        """Return the figures as JSON-ready data."""
        gaps = self.gaps()
        out = {'messages': self.messages}
        if self.first is not None:
            out.update({'states': self.states, 'first_stamp_ns': self.first,
                        'last_stamp_ns': self.last, 'period_ns': self._min_step,
                        'missing': sum(g['missing'] for g in gaps), 'gaps': gaps,
                        'restarts': self.restarts})
            if self.unstamped:
                out['unstamped'] = self.unstamped
            if self.overflow:
                out['gaps_truncated'] = True
        return out
