"""
The simulator node's pacing: when a tick runs, and what it waits for before it runs.

Real time (``real_time_factor`` > 0): deadlines on an absolute schedule, deadline k = anchor +
k period / real_time_factor of monotonic wall time (no drift: a tick's cost does not move the
next deadline). When the answer to the latest state is late, a tick waits for it up to
``command_grace`` of the period: on time, only the slack the tick does not need; behind its
deadline, the whole grace, so that catching up stays closed loop. More than :data:`MAX_LAG`
(or 10 periods, if longer) behind, the deadlines are re-anchored at the present rather than
caught up in a burst. Lockstep (``real_time_factor`` 0): every tick waits for the answer to the
state before it, up to the gate's wall timeout (:data:`LOCKSTEP_WALL_TIMEOUT`); with the
watchdog tripped it runs on deadlines at real time until commands resume. A pause or a reset
re-anchors the deadlines. Integrator failures: :data:`MAX_FAILURES_IN_A_ROW`, each within
:data:`FAILURE_WINDOW_NS` of the reset that followed the previous one, and the node gives up.

Pure: no rclpy, no message packages. The clock (monotonic seconds) and the sleep are injected,
and the answers are waited for through the command gate's ``wait_answer``, so a test drives the
pacer with a fake clock. The node does the publishing, the stepping, the logging and the
counting (quad_bg_sim/nodes/sim_node.py).
"""

from dataclasses import dataclass
import time
from typing import Callable, Protocol

# Wall seconds between two re-publications of the initial state while waiting for commands.
WAITING_REPUBLISH = 0.1
# Falling further behind than this (wall s, or 10 periods if longer) re-anchors the deadlines
# instead of bursting to catch up (a burst would flood the gait node with states).
MAX_LAG = 0.05
# In lockstep the simulator waits this long (wall s) for an answer before the watchdog trips:
# a loaded machine can stall a gait node for longer than the 0.2 s of the real-time watchdog.
LOCKSTEP_WALL_TIMEOUT = 2.0
# After this many integrator failures, each within FAILURE_WINDOW_NS of the reset that
# followed the previous one, the node stops retrying (ends the run, or pauses).
MAX_FAILURES_IN_A_ROW = 3
FAILURE_WINDOW_NS = 1_000_000_000
# Wall seconds of one wait while paused, or while the clock is held at t = 0.
POLL = 0.005
# Wall seconds of one slice of the lockstep wait (the node serves requests between slices).
LOCKSTEP_SLICE = 0.01


class Answers(Protocol):
    """What the pacer reads of the command gate (quad_bg_sim's CommandGate has it all)."""

    # Wall seconds without a command before the watchdog trips.
    wall_timeout: float

    @property
    def has_command(self) -> bool:
        """Whether a command has been accepted since the last reset."""

    @property
    def tripped(self) -> bool:
        """Whether the watchdog holds the currents at zero."""

    def answered_ns(self) -> int | None:
        """Stamp the held command answers (None: unstamped or none held)."""

    def wait_answer(self, ns: int, timeout: float) -> bool:
        """Wait up to ``timeout`` wall seconds for a command answering the state ``ns``."""


@dataclass(frozen=True)
class Wake:
    """
    How the wait before one tick went.

    :param lag: wall seconds past the tick's deadline (None: a lockstep tick has none).
    :param reanchored: the lag was beyond :attr:`Pacer.max_lag`: the deadlines restart now.
    :param answered: whether the answer waited for came (None: none was waited for).
    """

    lag: float | None
    reanchored: bool = False
    answered: bool | None = None


class Pacer:
    """
    The pacing state of one simulator run (see the module docstring).

    :param period_ns: publish period, ns of simulation time.
    :param publish_rate: publish rate, Hz (sets the first estimate of a tick's cost).
    :param real_time_factor: simulated s per wall s; 0 = lockstep.
    :param command_grace: fraction of a period a tick waits for a late answer.
    :param answers: the command gate.
    :param clock: monotonic wall time, s.
    :param sleep: sleeps for a number of wall seconds.
    """

    def __init__(self, period_ns: int, publish_rate: float, real_time_factor: float,
                 command_grace: float, answers: Answers,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.period_ns = int(period_ns)
        self.lockstep = real_time_factor == 0.0
        # Wall pace of the deadlines: lockstep runs at real time while the watchdog is tripped.
        self.rate = real_time_factor if not self.lockstep else 1.0
        self.command_grace = command_grace
        self.answers = answers
        self.clock = clock
        self.sleep = sleep
        self._first_estimate = 1e-3 / publish_rate
        # Estimated wall cost of a tick, s (what the grace leaves the tick).
        self.tick_estimate = self._first_estimate
        self.failures_in_a_row = 0
        self.paused = False
        self._pause_start = 0.0
        self.anchor_wall = clock()
        self.anchor_ns = 0
        self._republished = self.anchor_wall

    # -- the schedule -------------------------------------------------------------------------
    def anchor(self, ns: int) -> None:
        """Restart the deadlines now, at the state ``ns``: the next one is a period away."""
        self.anchor_wall = self.clock()
        self.anchor_ns = ns

    def deadline(self, ns: int) -> float:
        """Return the wall time of the tick that steps from the state ``ns``, monotonic s."""
        return self.anchor_wall + (ns + self.period_ns - self.anchor_ns) * 1e-9 / self.rate

    @property
    def max_lag(self) -> float:
        """Wall seconds behind a deadline beyond which the deadlines are re-anchored."""
        return max(MAX_LAG, 10 * self.period_ns * 1e-9 / self.rate)

    def grace_wait(self, lag: float) -> float:
        """
        Return how long a tick ``lag`` seconds past its deadline waits for a late answer.

        :param lag: wall seconds past the deadline (negative: early).
        :return: wall seconds (not positive: no wait).
        """
        period = self.period_ns * 1e-9 / self.rate
        # On time, only the part of the period the tick does not need (or the loop falls
        # behind).
        slack = period - self.tick_estimate - 0.1 * period - max(lag, 0.0)
        # Already late, the tick waits its whole grace anyway: catching up on held commands
        # runs the servo open loop for a burst of ticks, which a busy machine turns into a
        # diverging gait; the wall time lost is re-anchored.
        grace = self.command_grace * period
        return min(grace, slack) if slack > 0 else grace

    def wake(self, ns: int, interrupted: Callable[[], bool] = lambda: False) -> Wake:
        """
        Wait until the tick stepping from the state ``ns`` may run.

        Lockstep (watchdog not tripped): until the answer to ``ns`` is held, ``interrupted()``
        or the gate's wall timeout, then re-anchor. Otherwise: until the deadline, then up to
        the grace for a late answer; re-anchor when the lag is beyond :attr:`max_lag`.

        :param interrupted: asked between the slices of the lockstep wait; True ends it.
        """
        answers = self.answers
        if self.lockstep and not answers.tripped:
            answered = self._wait_for_answer(ns, interrupted)
            self.anchor(ns)
            return Wake(None, answered=answered)
        deadline = self.deadline(ns)
        delay = deadline - self.clock()
        if delay > 0:
            self.sleep(delay)
        lag = self.clock() - deadline
        answered = None
        if self.command_grace > 0 and answers.has_command and not answers.tripped \
                and answers.answered_ns() != ns:
            # The answer to the latest state is late: give it part of the period.
            wait = self.grace_wait(lag)
            if wait > 0:
                answered = answers.wait_answer(ns, wait)
        reanchored = lag > self.max_lag
        if reanchored:
            self.anchor(ns)
        return Wake(lag, reanchored, answered)

    def _wait_for_answer(self, ns: int, interrupted: Callable[[], bool]) -> bool:
        # In slices, so that the node's reset and pause requests interrupt the wait.
        end = self.clock() + self.answers.wall_timeout * 1.01
        while not interrupted():
            left = end - self.clock()
            if left <= 0:
                return False
            if self.answers.wait_answer(ns, min(left, LOCKSTEP_SLICE)):
                return True
        return False

    # -- the tick's cost and its failures -----------------------------------------------------
    def stepped(self, ns: int) -> None:
        """Note a tick that stepped to the state ``ns`` without failing."""
        if ns > FAILURE_WINDOW_NS:
            self.failures_in_a_row = 0
        self.tick_estimate = self._first_estimate

    def tick_cost(self, spent: float) -> None:
        """Follow a tick's wall cost, s (slow to follow the occasional long tick)."""
        self.tick_estimate += 0.02 * (min(spent, 2 * self.tick_estimate + 1e-4)
                                      - self.tick_estimate)

    def failed(self) -> bool:
        """Note an integrator failure; return whether to give up (too many in a row)."""
        self.failures_in_a_row += 1
        return self.failures_in_a_row >= MAX_FAILURES_IN_A_ROW

    # -- pause and the clock held at t = 0 ----------------------------------------------------
    def pause(self) -> None:
        """Stop the clock (the node publishes nothing while paused)."""
        self.paused, self._pause_start = True, self.clock()

    def resume(self, ns: int) -> float:
        """
        Restart the clock at the state ``ns`` and re-anchor the deadlines there.

        :return: wall seconds spent paused.
        """
        self.paused = False
        paused_for = self.clock() - self._pause_start
        self.anchor(ns)
        return paused_for

    def idle(self) -> None:
        """Wait one poll while paused."""
        self.sleep(POLL)

    def republish_due(self) -> bool:
        """Whether the held state is due for re-publication (clock held at t = 0)."""
        return self.clock() - self._republished >= WAITING_REPUBLISH

    def note_published(self) -> None:
        """Note that the held state has just been published."""
        self._republished = self.clock()

    def hold(self, ns: int) -> bool:
        """Wait one poll for a command answering the held state ``ns``; return whether it came."""
        return self.answers.wait_answer(ns, POLL)
