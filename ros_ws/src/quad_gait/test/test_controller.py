"""The gait controller: the one servo loop of the offline runner and the gait node."""

import subprocess
import sys

import numpy as np
import pytest

from quad_gait.controller import GaitController, servo_builder
from quad_gait.gaits import load_gaits
from quad_gait.servo import load_servo

QUAD = ('front_left_link1', 'front_left_link2', 'front_right_link1', 'front_right_link2',
        'rear_left_link1', 'rear_left_link2', 'rear_right_link1', 'rear_right_link2')


@pytest.fixture(scope='module')
def trot():
    return load_gaits()['trot']


def _states(seed=2):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 0.2, 8), rng.normal(0, 1.0, 8)


def test_at_the_gaits_own_period_it_is_schedule_then_servo_bit_for_bit(trot):
    # The runner's loop before the controller was one class: reference, then servo currents.
    controller = GaitController(trot, servo_builder('quad'), joints=QUAD)
    servo = load_servo('quad', QUAD)
    theta, omega = _states()
    for t in (0.0, 0.002, 0.5, 0.999, 1.0, 1.7, 7.25):
        ref = trot.reference(t, QUAD)
        ref_theta, ref_rate, currents = controller.command(t, theta, omega)
        np.testing.assert_array_equal(ref_theta, ref[0])
        np.testing.assert_array_equal(ref_rate, ref[1])
        np.testing.assert_array_equal(currents, servo.currents(theta, omega, *ref))


def test_joints_at_construction_equal_prepare(trot):
    now = GaitController(trot, servo_builder('quad'), joints=QUAD)
    later = GaitController(trot, servo_builder('quad'))
    assert later.joints == () and later.servo is None
    later.prepare(list(QUAD))
    assert later.joints == now.joints == QUAD
    theta, omega = _states(5)
    for a, b in zip(now.command(1.3, theta, omega), later.command(1.3, theta, omega)):
        np.testing.assert_array_equal(a, b)


def test_step_period_and_start_delay_shift_and_stretch_the_schedule(trot):
    base = GaitController(trot, servo_builder('quad'), joints=QUAD)
    slow = GaitController(trot, servo_builder('quad'), step_period=2.0, start_delay=0.5,
                          joints=QUAD)
    for t in (0.1, 0.9, 1.3):
        a, b = slow.reference(0.5 + 2 * t), base.reference(t)
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a[1], b[1] / 2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a[2], b[2] / 4, rtol=0, atol=1e-12)
    theta, rate, accel = slow.reference(0.25)     # before the delay: the start pose, at rest
    np.testing.assert_array_equal(theta, base.reference(0.0)[0])
    assert not rate.any() and not accel.any()


def test_a_joint_order_the_servo_or_gait_cannot_serve_keeps_the_old_one(trot):
    controller = GaitController(trot, servo_builder('quad'), joints=QUAD)
    with pytest.raises(ValueError, match="no joint 'leg_link1'"):
        controller.prepare(('leg_link1', 'leg_link2'))
    with pytest.raises(ValueError, match="leg 'leg' is not in the gait"):
        GaitController(trot, servo_builder('leg'), joints=('leg_link1', 'leg_link2'))
    assert controller.joints == QUAD


def test_servo_builder_replaces_only_the_gains_given():
    file = load_servo('quad', QUAD)
    same = servo_builder('quad')(QUAD)
    assert same.gains == file.gains
    tuned = servo_builder('quad', None, 50.0, 0.0, 123.0)(QUAD)
    assert tuned.gains.natural_frequency == 50.0 and tuned.gains.current_limit == 123.0
    assert tuned.gains.damping_ratio == file.gains.damping_ratio
    assert tuned.actuators == file.actuators and tuned.springs == file.springs


def test_the_module_is_pure():
    # The offline runner imports it: no ROS client library, no message packages.
    code = ('import sys; import quad_gait.controller; '
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'sensor_msgs', 'builtin_interfaces')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]'
