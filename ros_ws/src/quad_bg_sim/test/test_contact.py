"""The stance/swing rule of a leg (MODEL.md 8): switches at the extremes, with angle hysteresis."""

import math

import numpy as np
import pytest

from quad_bg_sim.contact import LegContact

# Binary fractions, so that "exactly after the extreme plus hysteresis" is exact in floats.
H = 2.0 ** -5      # hysteresis, rad (about 0.03)
STEP = 2.0 ** -10  # angle increment per sample, rad


def feed(contact: LegContact, angles) -> list[int]:
    """Update with every angle; return the indices at which the state switched."""
    return [k for k, theta in enumerate(angles) if contact.update(float(theta))]


def ramp(start: float, stop: float) -> np.ndarray:
    """Angles from start to stop (inclusive) in steps of STEP, either direction."""
    n = int(round(abs(stop - start) / STEP))
    return start + np.sign(stop - start) * STEP * np.arange(n + 1)


def test_touchdown_exactly_after_anterior_extreme_plus_hysteresis():
    contact = LegContact(H)
    contact.reset(0.0, stance=False)
    peak = 0.25
    angles = np.concatenate([ramp(0.0, peak), ramp(peak, 0.0)[1:]])
    switches = feed(contact, angles)
    assert len(switches) == 1
    k = switches[0]
    assert contact.stance
    # Swing continues down to peak - H itself; the first angle beyond it touches down.
    assert angles[k] == peak - H - STEP
    assert angles[k - 1] == peak - H


def test_lift_off_exactly_after_posterior_extreme_plus_hysteresis():
    contact = LegContact(H)
    contact.reset(0.25, stance=True)
    trough = -0.125
    angles = np.concatenate([ramp(0.25, trough), ramp(trough, 0.25)[1:]])
    switches = feed(contact, angles)
    assert len(switches) == 1
    k = switches[0]
    assert not contact.stance
    assert angles[k] == trough + H + STEP
    assert angles[k - 1] == trough + H


def test_switch_times_on_a_sinusoid_match_the_closed_form():
    """
    Check the switch times on θ = A cos(2π t / T).

    Touchdown where A cos φ = A − h after the peak, lift-off after the trough where
    −A cos φ = A − h.
    """
    amplitude, period, dt = 0.15, 1.0, 1e-5
    t = np.arange(0.0, 2.0 * period, dt)
    theta = amplitude * np.cos(2 * np.pi * t / period)
    contact = LegContact(H)
    contact.reset(theta[0], stance=False)   # at the anterior extreme, swinging
    times = [t[k] for k in feed(contact, theta)]
    lag = math.acos(1.0 - H / amplitude) / (2 * np.pi) * period
    expected = [lag, period / 2 + lag, period + lag, 1.5 * period + lag]
    assert times == pytest.approx(expected, abs=2 * dt)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_noise_below_hysteresis_gives_exactly_two_switches_per_cycle(seed):
    rng = np.random.default_rng(seed)
    cycles, per_cycle = 10, 1000
    phase = np.linspace(0.0, 2 * np.pi * cycles, cycles * per_cycle, endpoint=False)
    # Peak-to-peak noise 0.9 H: no two samples near a turning point differ by H.
    noise = rng.uniform(-0.45 * H, 0.45 * H, phase.size)
    theta = 0.2 + 0.15 * np.sin(phase) + noise
    contact = LegContact(H)
    contact.reset(theta[0], stance=False)   # sin rises first: protraction, swing
    switches = feed(contact, theta)
    per = np.bincount(np.asarray(switches) // per_cycle, minlength=cycles)
    assert per.tolist() == [2] * cycles
    # Touchdown and lift-off alternate.
    assert len(switches) == 2 * cycles


def test_noise_above_hysteresis_chatters():
    """
    Show the contrast case: noise larger than the hysteresis chatters.

    So the previous test would catch a rule without hysteresis.
    """
    rng = np.random.default_rng(0)
    phase = np.linspace(0.0, 2 * np.pi * 10, 10000, endpoint=False)
    theta = 0.2 + 0.15 * np.sin(phase) + rng.uniform(-2 * H, 2 * H, phase.size)
    contact = LegContact(H)
    contact.reset(theta[0], stance=False)
    assert len(feed(contact, theta)) > 40


def test_planted_leg_deflected_by_less_than_hysteresis_stays_planted():
    contact = LegContact(H)
    contact.reset(0.3, stance=True)
    retract = ramp(0.3, 0.2)
    # The load pushes the link forward by 0.9 H for a moment, then retraction goes on.
    bump = np.concatenate([ramp(0.2, 0.2 + 0.9 * H), ramp(0.2 + 0.9 * H, 0.1)])
    assert feed(contact, np.concatenate([retract, bump])) == []
    assert contact.stance
    assert contact.extreme == pytest.approx(0.1, abs=STEP)


def test_planted_leg_deflected_by_more_than_hysteresis_lifts_off():
    contact = LegContact(H)
    contact.reset(0.3, stance=True)
    angles = np.concatenate([ramp(0.3, 0.2), ramp(0.2, 0.2 + 1.5 * H)])
    assert len(feed(contact, angles)) == 1
    assert not contact.stance


def test_swinging_leg_pulled_back_by_less_than_hysteresis_keeps_swinging():
    contact = LegContact(H)
    contact.reset(0.0, stance=False)
    angles = np.concatenate([ramp(0.0, 0.2), ramp(0.2, 0.2 - 0.9 * H), ramp(0.2 - 0.9 * H, 0.3)])
    assert feed(contact, angles) == []
    assert not contact.stance
    assert contact.extreme == pytest.approx(0.3, abs=STEP)


@pytest.mark.parametrize('stance', [True, False])
def test_idle_leg_keeps_its_state(stance):
    contact = LegContact(H)
    contact.reset(0.1047, stance=stance)
    assert feed(contact, [0.1047] * 5000) == []
    assert contact.stance is stance
    assert contact.extreme == 0.1047


@pytest.mark.parametrize('stance', [True, False])
def test_idle_leg_keeps_its_state_after_moving(stance):
    """A leg that stops part-way (a held leg of the amble) keeps what it was doing."""
    contact = LegContact(H)
    contact.reset(0.2, stance=stance)
    target = 0.1 if stance else 0.3
    feed(contact, ramp(0.2, target))
    assert feed(contact, [target] * 5000) == []
    assert contact.stance is stance


@pytest.mark.parametrize('hysteresis', [0.0, -0.02, float('nan'), -float('inf')])
def test_bad_hysteresis_raises(hysteresis):
    with pytest.raises(ValueError, match='hysteresis'):
        LegContact(hysteresis)


def test_infinite_hysteresis_raises():
    """An infinite hysteresis would keep every foot on the ground forever."""
    with pytest.raises(ValueError, match='hysteresis'):
        LegContact(float('inf'))
