"""
The simulator's pacing (quad_bg_sim.pacing.Pacer) on a fake clock, without DDS.

Deadlines on an absolute schedule, the grace for a late answer, the lockstep wait, the
re-anchoring after a pause, a reset or a lag beyond the bound, the failure window, the
real-time factor. Every wait advances the fake clock: the tests assert sequences and counts.
"""

import pytest

from quad_bg_sim.pacing import (FAILURE_WINDOW_NS, LOCKSTEP_SLICE, LOCKSTEP_WALL_TIMEOUT,
                                MAX_FAILURES_IN_A_ROW, MAX_LAG, Pacer, POLL, WAITING_REPUBLISH,
                                Wake)

RATE = 500.0                  # Hz, the default publish rate
PERIOD_NS = 2_000_000         # its period
PERIOD = PERIOD_NS * 1e-9     # s
T0 = 1000.0                   # monotonic s at the start


class FakeClock:
    """Monotonic time that moves only when somebody sleeps or waits."""

    def __init__(self) -> None:
        self.t = T0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.t += seconds


class FakeGate:
    """The command gate as the pacer sees it; answers arrive at the wall times planned."""

    def __init__(self, clock: FakeClock, wall_timeout: float = 0.2) -> None:
        self.clock = clock
        self.wall_timeout = wall_timeout
        self.has_command = False
        self.tripped = False
        self.answered: int | None = None
        self.arrivals: dict[int, float] = {}   # state ns -> wall time its answer arrives
        self.waits: list[tuple[int, float]] = []

    def answered_ns(self) -> int | None:
        return self.answered

    def wait_answer(self, ns: int, timeout: float) -> bool:
        self.waits.append((ns, timeout))
        at = self.arrivals.get(ns)
        if at is not None and at <= self.clock.t + timeout:
            self.clock.t = max(self.clock.t, at)
            self.answered, self.has_command = ns, True
            return True
        self.clock.t += timeout
        return False


def pacer(rtf=1.0, grace=0.5, rate=RATE, wall_timeout=0.2):
    clock = FakeClock()
    gate = FakeGate(clock, LOCKSTEP_WALL_TIMEOUT if rtf == 0.0 else wall_timeout)
    period_ns = int(round(1e9 / rate))
    p = Pacer(period_ns, rate, rtf, grace, gate, clock=clock, sleep=clock.sleep)
    p.anchor(0)
    return p, clock, gate


def run(p, clock, costs, ns=0):
    """Tick once per cost (wall s the tick takes); return the Wake of each and the last ns."""
    wakes = []
    for cost in costs:
        wakes.append(p.wake(ns))
        clock.t += cost
        ns += p.period_ns
        p.stepped(ns)
    return wakes, ns


# -- the schedule ---------------------------------------------------------------------------------
def test_deadlines_are_on_an_absolute_schedule_whatever_the_ticks_cost():
    p, clock, _ = pacer()
    costs = [(1 + k % 15) * 1e-4 for k in range(1000)]   # 0.1 to 1.5 ms, all below a period
    woken = []
    ns = 0
    for cost in costs:
        wake = p.wake(ns)
        woken.append(clock.t)
        assert not wake.reanchored and wake.lag == pytest.approx(0.0, abs=1e-9)
        clock.t += cost
        ns += PERIOD_NS
    # Tick k wakes at anchor + (k + 1) periods: the ticks' costs never add up (no drift).
    assert woken == pytest.approx([T0 + (k + 1) * PERIOD for k in range(1000)], abs=1e-9)
    assert len(clock.sleeps) == 1000
    assert p.deadline(ns) == pytest.approx(T0 + 1001 * PERIOD, abs=1e-9)


def test_a_tick_late_by_less_than_max_lag_is_caught_up_on_the_same_schedule():
    p, clock, _ = pacer()
    costs = [0.0] * 10 + [0.031] + [0.0] * 30   # tick 10 wakes at 22 ms and ends at 53 ms
    wakes, _ = run(p, clock, costs)
    lags = [w.lag for w in wakes]
    behind = [k for k, lag in enumerate(lags) if lag > 1e-9]
    # Ticks 11 to 25 (deadlines 24 to 52 ms) run at once, each less behind; none re-anchors.
    assert behind == list(range(11, 26))
    assert all(a > b for a, b in zip(lags[11:26], lags[12:26]))
    assert lags[11] == pytest.approx(0.029) and lags[25] == pytest.approx(0.001)
    assert not any(w.reanchored for w in wakes)
    # Back on the original schedule: the last tick woke at its deadline, 41 periods in.
    assert clock.t == pytest.approx(T0 + 41 * PERIOD)


def test_a_lag_beyond_max_lag_re_anchors_instead_of_a_burst():
    p, clock, _ = pacer()
    costs = [0.0] * 10 + [0.060] + [0.0] * 20
    wakes, _ = run(p, clock, costs)
    assert [k for k, w in enumerate(wakes) if w.reanchored] == [11]
    assert wakes[11].lag == pytest.approx(0.058) and wakes[11].lag > MAX_LAG
    # Re-anchored at tick 11's wake (82 ms), at the state tick 11 steps from, which it does at
    # once: tick 12 is due two periods later, then every tick a period after the one before,
    # all on time.
    assert p.anchor_wall == pytest.approx(T0 + 0.082) and p.anchor_ns == 11 * PERIOD_NS
    assert all(w.lag == pytest.approx(0.0, abs=1e-9) for w in wakes[12:])
    assert clock.sleeps == pytest.approx([PERIOD] * 11 + [2 * PERIOD] + [PERIOD] * 18)
    assert clock.t == pytest.approx(T0 + 0.082 + 20 * PERIOD)


@pytest.mark.parametrize('rtf, rate, bound', [
    (1.0, 500.0, MAX_LAG),       # 10 periods = 20 ms: the 50 ms bound
    (1.0, 100.0, 0.1),           # 10 periods of 10 ms
    (0.1, 500.0, 0.2),           # 10 periods of 20 ms of wall time
    (4.0, 500.0, MAX_LAG),
])
def test_the_lag_bound_is_ten_wall_periods_or_max_lag(rtf, rate, bound):
    p, clock, _ = pacer(rtf=rtf, rate=rate)
    assert p.max_lag == pytest.approx(bound)
    period = p.period_ns * 1e-9 / rtf
    # A lag just below the bound is caught up; just above, re-anchored.
    for extra, reanchors in ((-0.005, False), (0.005, True)):
        p.anchor(0)
        clock.t += period + bound + extra
        wake = p.wake(0)
        assert wake.lag == pytest.approx(bound + extra) and wake.reanchored is reanchors


@pytest.mark.parametrize('rtf', [0.25, 0.5, 2.0, 8.0])
def test_the_real_time_factor_scales_the_wall_period(rtf):
    p, clock, _ = pacer(rtf=rtf)
    wakes, ns = run(p, clock, [0.0] * 200)
    assert ns == 200 * PERIOD_NS
    assert clock.t == pytest.approx(T0 + 200 * PERIOD / rtf)
    assert clock.sleeps == pytest.approx([PERIOD / rtf] * 200)
    assert not any(w.reanchored for w in wakes)


# -- the grace for a late answer ------------------------------------------------------------------
def late_answer(p, gate):
    """Hold a command answering an older state: the answer to the latest one is late."""
    gate.has_command, gate.answered = True, -p.period_ns


def test_on_time_a_late_answer_gets_the_grace_or_the_slack_whichever_is_shorter():
    for grace, expected in ((0.5, 0.5 * PERIOD), (1.0, 0.9 * PERIOD - 1e-3 / RATE)):
        p, clock, gate = pacer(grace=grace)
        late_answer(p, gate)
        wake = p.wake(0)
        assert wake.lag == pytest.approx(0.0, abs=1e-12) and wake.answered is False
        assert gate.waits == [(0, pytest.approx(expected))]
        assert clock.t == pytest.approx(T0 + PERIOD + expected)


def test_behind_its_deadline_a_tick_waits_its_whole_grace():
    p, clock, gate = pacer(grace=0.5)
    late_answer(p, gate)
    clock.t += PERIOD + 0.004     # 4 ms behind: no slack left in the period
    wake = p.wake(0)
    assert wake.lag == pytest.approx(0.004)
    assert gate.waits == [(0, pytest.approx(0.5 * PERIOD))]
    # However far behind: the whole grace.
    assert p.grace_wait(0.030) == pytest.approx(0.5 * PERIOD)


def test_the_grace_ends_when_the_answer_arrives():
    p, clock, gate = pacer(grace=0.5)
    late_answer(p, gate)
    gate.arrivals[0] = T0 + PERIOD + 0.0003
    wake = p.wake(0)
    assert wake.answered is True and gate.answered_ns() == 0
    assert clock.t == pytest.approx(T0 + PERIOD + 0.0003)
    # The next tick's deadline is still a period after the first (the grace does not drift).
    assert p.deadline(PERIOD_NS) == pytest.approx(T0 + 2 * PERIOD)


@pytest.mark.parametrize('case', ['no_grace', 'no_command_yet', 'tripped', 'answer_in'])
def test_no_grace_wait_without_a_late_answer_to_wait_for(case):
    p, clock, gate = pacer(grace=0.0 if case == 'no_grace' else 0.5)
    late_answer(p, gate)
    if case == 'no_command_yet':
        gate.has_command, gate.answered = False, None
    elif case == 'tripped':
        gate.tripped = True
    elif case == 'answer_in':
        gate.answered = 0
    wake = p.wake(0)
    assert gate.waits == [] and wake.answered is None
    assert clock.t == pytest.approx(T0 + PERIOD)


def test_a_long_tick_moves_the_cost_estimate_little_and_a_stepped_tick_restarts_it():
    p, _, _ = pacer(grace=1.0)
    first = 1e-3 / RATE
    assert p.tick_estimate == first
    p.tick_cost(0.050)     # one 50 ms tick: followed by at most 2 % of (estimate + 0.1 ms)
    assert p.tick_estimate == pytest.approx(first + 0.02 * (first + 1e-4))
    assert p.grace_wait(0.0) == pytest.approx(0.9 * PERIOD - p.tick_estimate)
    p.stepped(PERIOD_NS)
    assert p.tick_estimate == first


# -- lockstep -------------------------------------------------------------------------------------
def test_lockstep_waits_for_the_answer_in_slices_then_re_anchors():
    p, clock, gate = pacer(rtf=0.0)
    gate.arrivals[0] = T0 + 0.295
    assert p.wake(0) == Wake(None, answered=True)
    assert clock.t == pytest.approx(T0 + 0.295)
    assert len(gate.waits) == 30 and all(t <= LOCKSTEP_SLICE for _, t in gate.waits)
    assert {ns for ns, _ in gate.waits} == {0}
    assert (p.anchor_wall, p.anchor_ns) == (clock.t, 0)
    assert clock.sleeps == []


def test_lockstep_gives_up_waiting_after_the_wall_timeout():
    p, clock, gate = pacer(rtf=0.0)
    wake = p.wake(0)
    assert wake.answered is False
    # The gate's wall timeout and 1 % more, so that the watchdog has tripped by then.
    assert clock.t - T0 == pytest.approx(LOCKSTEP_WALL_TIMEOUT * 1.01)
    assert sum(t for _, t in gate.waits) == pytest.approx(LOCKSTEP_WALL_TIMEOUT * 1.01)
    assert max(t for _, t in gate.waits) <= LOCKSTEP_SLICE


def test_a_request_interrupts_the_lockstep_wait():
    p, clock, gate = pacer(rtf=0.0)
    asked = iter([False] * 5 + [True])
    wake = p.wake(0, lambda: next(asked))
    assert wake.answered is False and len(gate.waits) == 5
    assert clock.t == pytest.approx(T0 + 5 * LOCKSTEP_SLICE)


def test_lockstep_runs_on_real_time_deadlines_while_the_watchdog_is_tripped():
    p, clock, gate = pacer(rtf=0.0)
    gate.arrivals[0] = T0 + 0.5
    p.wake(0)                      # the answer to t = 0 after 0.5 s: anchored at t = 0 there
    gate.tripped = True            # the tick from t = 0 ran at once; the watchdog trips
    wakes, _ = run(p, clock, [0.0] * 10, ns=PERIOD_NS)
    assert all(w.lag == pytest.approx(0.0, abs=1e-9) for w in wakes)
    # At real time (rate 1), on deadlines from the anchor: the tick from t = 1 period is due
    # two periods after it.
    assert clock.sleeps == pytest.approx([2 * PERIOD] + [PERIOD] * 9)
    assert clock.t == pytest.approx(T0 + 0.5 + 11 * PERIOD)
    gate.tripped = False           # commands resume: lockstep again, no deadline
    gate.arrivals[11 * PERIOD_NS] = clock.t + 0.1
    assert p.wake(11 * PERIOD_NS).lag is None


# -- pause, reset, the clock held at t = 0 --------------------------------------------------------
def test_a_pause_re_anchors_on_resume_rather_than_catching_up():
    p, clock, _ = pacer()
    _, ns = run(p, clock, [0.0] * 5)
    p.pause()
    assert p.paused
    for _ in range(1000):
        p.idle()
    assert clock.sleeps[-1000:] == [POLL] * 1000
    assert p.resume(ns) == pytest.approx(1000 * POLL) and not p.paused
    wakes, _ = run(p, clock, [0.0] * 5, ns)
    assert all(w.lag == pytest.approx(0.0, abs=1e-9) and not w.reanchored for w in wakes)
    assert clock.t == pytest.approx(T0 + 10 * PERIOD + 1000 * POLL)


def test_after_a_reset_the_first_deadline_is_a_period_away():
    p, clock, _ = pacer()
    _, ns = run(p, clock, [0.0] * 50)
    clock.t += 0.3                 # the reset's own work
    p.anchor(0)                    # the node re-anchors at the initial state
    assert p.deadline(0) == pytest.approx(clock.t + PERIOD)
    wake = p.wake(0)
    assert wake.lag == pytest.approx(0.0, abs=1e-9) and not wake.reanchored


def test_the_held_state_is_re_published_every_waiting_interval():
    p, clock, gate = pacer()
    p.note_published()
    published = [clock.t]
    for _ in range(400):           # 2 s of polls for the first command
        if p.republish_due():
            published.append(clock.t)
            p.note_published()
        assert p.hold(0) is False
    gaps = [b - a for a, b in zip(published, published[1:])]
    assert len(published) == 20     # at 0 s and 19 times in the 1.995 s after
    assert all(WAITING_REPUBLISH - 1e-9 <= g <= WAITING_REPUBLISH + POLL + 1e-9 for g in gaps)
    assert gate.waits == [(0, POLL)] * 400
    gate.arrivals[0] = clock.t + 0.001
    assert p.hold(0) is True


# -- integrator failures --------------------------------------------------------------------------
def test_the_node_gives_up_after_max_failures_each_within_the_window():
    p, _, _ = pacer()
    assert [p.failed() for _ in range(MAX_FAILURES_IN_A_ROW)] == \
        [False] * (MAX_FAILURES_IN_A_ROW - 1) + [True]
    assert p.failures_in_a_row == MAX_FAILURES_IN_A_ROW


def test_a_run_past_the_window_clears_the_failures():
    p, _, _ = pacer()
    verdicts = [p.failed(), p.failed()]
    p.stepped(FAILURE_WINDOW_NS)            # reached the window's end, not past it
    verdicts.append(p.failed())
    assert verdicts == [False, False, True]
    p.stepped(FAILURE_WINDOW_NS + PERIOD_NS)
    assert p.failures_in_a_row == 0
    assert [p.failed() for _ in range(MAX_FAILURES_IN_A_ROW)] == \
        [False] * (MAX_FAILURES_IN_A_ROW - 1) + [True]


def test_after_giving_up_the_next_failure_within_the_window_gives_up_again():
    # The pause service resumes, the reset starts again: neither clears the count, so a
    # failure in the first second gives up at once (4 in a row).
    p, _, _ = pacer()
    for _ in range(MAX_FAILURES_IN_A_ROW):
        p.failed()
    p.pause()
    p.resume(0)
    p.stepped(PERIOD_NS)
    assert p.failed() is True and p.failures_in_a_row == MAX_FAILURES_IN_A_ROW + 1
