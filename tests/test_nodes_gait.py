"""The gait node's job without DDS: the controller (timing, servo) and the gait/model checks."""

import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support  # noqa: E402,F401,I100  (puts the packages on sys.path)

from quad_gait.controller import GaitController, servo_builder  # noqa: E402,I100
from quad_gait.gaits import load_gaits, resolve_gait  # noqa: E402
from quad_gait.servo import load_servo  # noqa: E402

QUAD = ('front_left_link1', 'front_left_link2', 'front_right_link1', 'front_right_link2',
        'rear_left_link1', 'rear_left_link2', 'rear_right_link1', 'rear_right_link2')


def commander(step_period=1.0, start_delay=0.0, **gains):
    gait, model = resolve_gait('trot', 'quad')
    build = servo_builder(model, None, gains.get('wn', 0.0), gains.get('zeta', 0.0),
                          gains.get('limit', 0.0))
    c = GaitController(gait, build, step_period, start_delay)
    c.prepare(QUAD)
    return c


def test_commander_is_the_offline_controller_at_the_default_period():
    c = commander()
    gait = load_gaits()['trot']
    servo = load_servo('quad', QUAD)
    rng = np.random.default_rng(1)
    theta, omega = rng.normal(0, 0.2, 8), rng.normal(0, 1.0, 8)
    for t in (0.0, 0.3, 1.7, 2.0):
        ref = gait.reference(t, QUAD)
        ref_theta, ref_rate, currents = c.command(t, theta, omega)
        np.testing.assert_array_equal(ref_theta, ref[0])
        np.testing.assert_array_equal(ref_rate, ref[1])
        np.testing.assert_array_equal(currents, servo.currents(theta, omega, *ref))


def test_step_period_stretches_the_schedule_in_time():
    slow, base = commander(step_period=2.0), commander()
    for t in (0.1, 0.9, 1.3):
        a, b = slow.reference(2 * t), base.reference(t)
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a[1], b[1] / 2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a[2], b[2] / 4, rtol=0, atol=1e-12)


def test_start_delay_holds_the_start_pose_then_shifts_the_schedule():
    delayed, base = commander(start_delay=0.5), commander()
    theta, rate, accel = delayed.reference(0.2)
    np.testing.assert_array_equal(theta, base.reference(0.0)[0])
    assert not rate.any() and not accel.any()
    np.testing.assert_array_equal(delayed.reference(1.25)[0], base.reference(0.75)[0])


def test_gains_from_parameters_replace_the_file_ones():
    c = commander(wn=50.0, zeta=1.0, limit=123.0)
    assert c.servo.gains.natural_frequency == 50.0
    assert c.servo.gains.damping_ratio == 1.0
    currents = c.command(0.0, np.full(8, 3.0), np.zeros(8))[2]
    assert np.abs(currents).max() == 123.0


def test_unknown_joints_are_refused():
    c = commander()
    with pytest.raises(ValueError, match="no joint 'leg_link1'"):
        c.prepare(('leg_link1', 'leg_link2'))
    assert c.joints == QUAD  # still prepared for the quad


@pytest.mark.parametrize('gait, model, words', [
    ('gallop', 'quad', "unknown gait 'gallop'"),
    ('trot', 'leg', "gait 'trot' does not apply to model 'leg' (gaits for it: swing"),
    ('walk', 'quad', "gait 'walk' does not apply to model 'quad'"),
])
def test_resolve_rejects_a_gait_the_model_cannot_run(gait, model, words):
    with pytest.raises(ValueError) as info:
        resolve_gait(gait, model)
    assert words in str(info.value)


def test_resolve_defaults_to_the_gaits_first_model():
    assert resolve_gait('swing', '')[1] == 'leg'
    assert resolve_gait('trot', '')[1] == 'quad'
    gait, _ = resolve_gait('trot', 'quad', mirrored=True)
    assert gait.name == 'trot_mirrored'
