"""
The simulator's motor command gate: validation, clamping, staleness, flood, watchdog.

Pure: plain classes, tested without DDS; stamp labels are read by :mod:`quad_gait.protocol`.
"""

from dataclasses import dataclass
import math
import threading
from typing import Sequence

import numpy as np

from quad_gait.protocol import ns_of_time, parse_stamp_label

# Kinds of bad motor command the gate reports (each warned about once per throttle period).
COMMAND_PROBLEMS = ('wrong_length', 'wrong_labels', 'bad_stamp', 'non_finite', 'over_limit',
                    'stale', 'out_of_order', 'flood')


class Throttle:
    """
    Once per kind per ``period`` seconds: the rule for warnings about repeated bad input.

    Warnings held back are counted: :meth:`check` says how many of the kind were held back
    since the last one logged, :attr:`suppressed` keeps the totals per kind.

    :param period: seconds between two warnings of one kind.
    """

    def __init__(self, period: float = 5.0) -> None:
        self.period = float(period)
        self._last: dict[str, float] = {}
        self._since: dict[str, int] = {}
        self.suppressed: dict[str, int] = {}

    def check(self, kind: str, now: float) -> int | None:
        """
        Decide whether a warning of ``kind`` may be logged at ``now`` (and, if so, note it).

        :return: None (held back, counted), or how many of the kind were held back since the
            last one logged.
        """
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self.suppressed[kind] = self.suppressed.get(kind, 0) + 1
            self._since[kind] = self._since.get(kind, 0) + 1
            return None
        self._last[kind] = now
        return self._since.pop(kind, 0)

    def ready(self, kind: str, now: float) -> bool:
        """Whether a warning of ``kind`` may be logged at ``now`` (and, if so, note it)."""
        return self.check(kind, now) is not None

    def summary(self) -> str | None:
        """One line of the totals held back per kind (None: none held back)."""
        held = {k: n for k, n in self.suppressed.items() if n}
        if not held:
            return None
        return 'warnings not logged (throttled): ' + ', '.join(
            f'{n} {k}' for k, n in sorted(held.items()))


# -- the motor command gate -------------------------------------------------------------------
@dataclass(frozen=True)
class Verdict:
    """
    What the gate did with one command.

    :param accepted: the command is held from now on (possibly clamped).
    :param problem: one of :data:`COMMAND_PROBLEMS`, or None.
    :param message: one line naming the problem.
    """

    accepted: bool
    problem: str | None = None
    message: str = ''


class CommandGate:
    """
    Motor currents held zero-order between commands, with every rule a command must pass.

    A command is rejected when its length or labels do not match the joints, its stamp label
    is malformed or names a state never published, a value is not finite, or it answers a state
    more than ``max_age`` seconds of simulation time older than the latest one published
    (stale), or a stamped command answers an older state than the held command does (out of
    order: it would replace newer information). A repeated answer to the held command's own
    state is accepted and replaces it (it is not older, and a controller may correct its
    answer); unstamped commands carry no order and are always taken. Values beyond
    ``current_limit`` are clamped and the command is held. The held command expires (the
    watchdog: currents zero) when ``watchdog_timeout`` has passed since it arrived, in wall time
    or in simulation time, whichever comes first.

    Flood: :meth:`admit`, asked before a command is even read, lets through at most
    ``flood_per_state`` commands per state published, plus ``flood_rate`` per wall second (so
    that a steady source is no flood at a low publish rate), with bursts of up to
    ``flood_burst`` (a backlog after a stall); the excess is counted as ``flood`` and dropped
    unread, so that no publisher can make the simulator spend its time reading commands.

    Thread-safe: the executor thread offers commands, the physics thread reads them.

    :param joints: joint names in motor order.
    :param current_limit: largest magnitude of a held current, A.
    :param watchdog_timeout: seconds a command stays valid, s.
    :param max_age: seconds of simulation time after which a stamped command is stale, s.
    :param flood_per_state: commands admitted per state published (one answers it).
    :param flood_rate: commands admitted per wall second besides, 1/s.
    :param flood_burst: most commands admitted in a row after a quiet time.
    """

    def __init__(self, joints: Sequence[str], current_limit: float, watchdog_timeout: float,
                 max_age: float, wall_timeout: float | None = None, flood_per_state: int = 2,
                 flood_rate: float = 100.0, flood_burst: int = 50) -> None:
        self.joints = tuple(joints)
        self.current_limit = float(current_limit)
        self.watchdog_timeout = float(watchdog_timeout)
        # Wall seconds without a command before the watchdog trips (default: the same
        # timeout). In lockstep simulation time stops while the simulator waits, so a longer
        # wall timeout keeps a merely slow (loaded) gait node from tripping it.
        self.wall_timeout = self.watchdog_timeout if wall_timeout is None else float(wall_timeout)
        self.max_age_ns = ns_of_time(max_age)
        self._lock = threading.Condition()
        self._zero = np.zeros(len(self.joints))
        self.counts = dict.fromkeys(COMMAND_PROBLEMS, 0)
        self.accepted = 0
        self.trips = 0
        self.flood_per_state = int(flood_per_state)
        self.flood_rate = float(flood_rate)
        self.flood_burst = float(flood_burst)
        self._budget = self.flood_burst
        self._budget_wall: float | None = None
        self.reset(0.0, 0)

    def reset(self, wall: float, latest_ns: int, grace: float = 0.0) -> None:
        """
        Forget the held command (after a reset of the simulation to ``latest_ns``).

        :param grace: for this many wall seconds, commands that answer states later than the
            latest one (sent before the reset) are dropped without a warning.
        """
        with self._lock:
            self._held = self._zero
            self._arrival_wall = -math.inf
            self._arrival_ns = 0
            self._answered_ns: int | None = None
            self._latest_ns = int(latest_ns)
            self._grace_until = wall + grace
            self._tripped = False
            self._ever = False

    def published(self, ns: int) -> None:
        """Note that the state stamped ``ns`` has been published."""
        with self._lock:
            self._latest_ns = int(ns)
            self._budget = min(self.flood_burst, self._budget + self.flood_per_state)

    def admit(self, wall: float) -> bool:
        """
        Decide, before reading it, whether the next command is read or dropped as a flood.

        :param wall: arrival time, monotonic seconds.
        :return: False: dropped, counted as ``flood``.
        """
        with self._lock:
            if self._budget_wall is not None and wall > self._budget_wall:
                self._budget = min(self.flood_burst,
                                   self._budget + (wall - self._budget_wall) * self.flood_rate)
            if self._budget_wall is None or wall > self._budget_wall:
                self._budget_wall = wall
            if self._budget >= 1.0:
                self._budget -= 1.0
                return True
            self.counts['flood'] += 1
            return False

    @property
    def latest_ns(self) -> int:
        """Stamp of the latest state published."""
        return self._latest_ns

    @property
    def has_command(self) -> bool:
        """Whether a command has been accepted since the last reset."""
        return self._ever

    @property
    def tripped(self) -> bool:
        """Whether the watchdog holds the currents at zero."""
        return self._tripped

    def offer(self, labels: Sequence[str], values: np.ndarray, stamp_text: str | None,
              wall: float) -> Verdict:
        """
        Check a command and hold it if it passes.

        :param labels: its data labels (empty: unlabelled, taken in joint order).
        :param values: its data, A.
        :param stamp_text: its stamp label, or None for an unstamped command.
        :param wall: arrival time, monotonic seconds.
        """
        n = len(self.joints)
        values = np.asarray(values, dtype=float)
        if values.shape != (n,):
            return self._reject('wrong_length', f'motor_currents: {values.size} values for '
                                f'{n} joints ({", ".join(self.joints)}): rejected')
        if labels and tuple(labels) != self.joints:
            return self._reject('wrong_labels', f'motor_currents: layout labels '
                                f'{list(labels)} are not the joints {list(self.joints)} in '
                                'motor order: rejected')
        answered = None
        if stamp_text is not None:
            try:
                answered = parse_stamp_label(stamp_text)
            except ValueError as exc:
                return self._reject('bad_stamp', f'motor_currents: {exc}: rejected')
        bad = ~np.isfinite(values)
        if bad.any():
            names = [j for j, b in zip(self.joints, bad) if b]
            return self._reject('non_finite', f'motor_currents: non-finite value for '
                                f'{", ".join(names)}: rejected')
        with self._lock:
            latest = self._latest_ns
            if answered is not None and answered > latest:
                if wall < self._grace_until:
                    return Verdict(False)
                return self._reject('bad_stamp', f'motor_currents: answers a state at '
                                    f'{answered * 1e-9:.6f} s that was never published (latest '
                                    f'{latest * 1e-9:.6f} s): rejected', locked=True)
            if answered is not None and latest - answered > self.max_age_ns:
                return self._reject('stale', f'motor_currents: answers the state at '
                                    f'{answered * 1e-9:.6f} s, {(latest - answered) * 1e-9:.3f}'
                                    f' s older than the latest ({latest * 1e-9:.6f} s): stale, '
                                    'rejected', locked=True)
            held = self._answered_ns
            if answered is not None and held is not None and answered < held:
                if wall < self._grace_until:
                    # Most likely an answer sent before the reset, overtaken by a newer one.
                    return Verdict(False)
                return self._reject('out_of_order', f'motor_currents: answers the state at '
                                    f'{answered * 1e-9:.6f} s, older than the one the held '
                                    f'command answers ({held * 1e-9:.6f} s): out of order, '
                                    'rejected', locked=True)
            verdict = Verdict(True)
            over = np.abs(values) > self.current_limit
            if over.any():
                worst = int(np.argmax(np.abs(values)))
                verdict = Verdict(True, 'over_limit', f'motor_currents: {self.joints[worst]} = '
                                  f'{values[worst]:g} A beyond the current limit '
                                  f'{self.current_limit:g} A ({int(over.sum())} joint(s)): '
                                  'clamped')
                values = np.clip(values, -self.current_limit, self.current_limit)
                self.counts['over_limit'] += 1
            self._held = values
            self._arrival_wall = wall
            self._arrival_ns = latest
            self._answered_ns = answered
            self._ever = True
            self.accepted += 1
            self._lock.notify_all()
        return verdict

    def _reject(self, kind: str, message: str, locked: bool = False) -> Verdict:
        # Counts are only read for reports; the lock keeps them exact when called unlocked.
        if locked:
            self.counts[kind] += 1
        else:
            with self._lock:
                self.counts[kind] += 1
        return Verdict(False, kind, message)

    def wait_answer(self, ns: int, timeout: float) -> bool:
        """
        Wait until a command answering the state ``ns`` (or any unstamped one) is held.

        :param timeout: wall seconds to wait at most.
        :return: whether it arrived in time.
        """
        with self._lock:
            return self._lock.wait_for(lambda: self._answers(ns), timeout)

    def _answers(self, ns: int) -> bool:
        if not self._ever:
            return False
        return self._answered_ns == ns if self._answered_ns is not None else (
            self._arrival_ns >= ns)

    def held(self, wall: float, sim_ns: int) -> tuple[np.ndarray, str | None]:
        """
        Return the currents to apply now, and a watchdog event to log.

        :param wall: monotonic seconds now.
        :param sim_ns: simulation time now, ns.
        :return: (currents, shape (n,); ``'tripped'``, ``'recovered'`` or None).
        """
        with self._lock:
            expired = (wall - self._arrival_wall > self.wall_timeout
                       or (sim_ns - self._arrival_ns) * 1e-9 > self.watchdog_timeout)
            event = None
            if expired and not self._tripped and self._ever:
                self._tripped, event = True, 'tripped'
                self.trips += 1
            elif not expired and self._tripped:
                self._tripped, event = False, 'recovered'
            return (self._zero if expired else self._held), event

    @property
    def arrival_wall(self) -> float:
        """Monotonic arrival time of the held command (-inf: none)."""
        return self._arrival_wall

    def answered_ns(self) -> int | None:
        """Stamp the held command answers (None: unstamped or none held)."""
        return self._answered_ns

    def shift_wall(self, dt: float) -> None:
        """Move the held command's arrival time by ``dt`` (time spent paused does not count)."""
        with self._lock:
            self._arrival_wall += dt
            self._grace_until += dt
