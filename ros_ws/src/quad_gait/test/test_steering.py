"""
Tests of the steering layer and the velocity profiles.

Modulated schedules add no jump, the thesis is untouched when idle, a stop rests without a
jump, commands are clamped to the envelope, and bad profiles are one line. A synthetic
odometry (a body that moves as commanded, with a yaw bias) stands in for the plant, so the
feedback paths change the targets at every boundary.
"""

import math

import numpy as np
import pytest
import yaml

from quad_gait.controller import GaitController, servo_builder
from quad_gait.gaits import load_gaits
from quad_gait.steering import (cycle_mean, load_steering_gains, no_slip_speed, Steering,
                                SteeringGains)
from quad_gait.velocity_profile import load_profile, ProfilePlayer, Segment

QUAD = ('front_left_link1', 'front_left_link2', 'front_right_link1', 'front_right_link2',
        'rear_left_link1', 'rear_left_link2', 'rear_right_link1', 'rear_right_link2')
BIPED = ('front_link1', 'front_link2', 'rear_link1', 'rear_link2')
LENGTHS = dict.fromkeys(QUAD + BIPED, 0.3)
DT = 2e-4


@pytest.fixture(scope='module')
def gaits():
    return load_gaits()


def _steering(gaits, name='trot', joints=QUAD, half_track=0.25, **kw):
    gait = gaits[name]
    return Steering(gait, joints, no_slip_speed(gait, joints, LENGTHS), half_track,
                    load_steering_gains(), **kw)


class FakeBody:
    """Odometry of a body that moves at a speed made of the mean stride, and yaws with a bias."""

    def __init__(self, steering, yaw_bias=-0.1):
        self.steering, self.bias = steering, yaw_bias
        self.x = self.y = self.psi = 0.0

    def advance(self, dt):
        left, right = self.steering.strides()
        v = 0.3 * (left + right) * self.steering.frequency
        self.psi += (self.bias + 0.2 * (right - left)) * dt
        self.x += v * math.cos(self.psi) * dt
        self.y += v * math.sin(self.psi) * dt
        # Odometry reports the yaw in (−π, π].
        return self.x, self.y, math.atan2(math.sin(self.psi), math.cos(self.psi))


def _drive(steering, commands, duration, hold=False, dt=DT):
    """
    Sample the reference every dt; commands: {time: (vx, wz)}.

    :return: t, theta, rate, accel, and the step each sample falls in.
    """
    body = FakeBody(steering)
    if hold:
        steering.hold_heading()
    pending = sorted(commands.items())
    out = []
    pose = (0.0, 0.0, 0.0)
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        while pending and pending[0][0] <= t + 1e-12:
            steering.set_command(*pending.pop(0)[1])
        reference = steering.reference(t, pose)
        out.append((t, *reference, math.floor(steering._phase(t)[0] / steering.gait.period)))
        pose = body.advance(dt)
    return tuple(np.array([r[i] for r in out]) for i in range(5))


def _assert_c1(t, theta, rate, accel, step):
    """
    Assert no jump in the angle, and inside each step rates that are the angles' derivatives.

    The acceleration must be the rate's derivative there too. The thesis schedules themselves
    kink at the step boundaries (their rates jump there), so the rate is checked inside the
    steps: the modulation adds no jump of its own.
    """
    dt = t[1] - t[0]
    assert np.abs(np.diff(theta, axis=0)).max() <= np.abs(rate).max() * dt * 1.01 + 1e-12
    inside = (step[2:] == step[:-2])
    # Central differences agree to O(dt²·third derivative); a jump would show as an error of
    # the jump's size over one sample.
    np.testing.assert_allclose(((theta[2:] - theta[:-2]) / (2 * dt))[inside],
                               rate[1:-1][inside], atol=2e-3)
    np.testing.assert_allclose(((rate[2:] - rate[:-2]) / (2 * dt))[inside],
                               accel[1:-1][inside], atol=0.5)


def test_idle_steering_leaves_the_thesis_schedule_bit_for_bit(gaits):
    controller = GaitController(gaits['trot'], servo_builder('quad'), joints=QUAD)
    open_loop = [controller.reference(t) for t in (0.0, 0.5, 1.0, 3.25, 9.999)]
    controller.steer(0.68, 0.25)
    for t, expected in zip((0.0, 0.5, 1.0, 3.25, 9.999), open_loop):
        for a, b in zip(controller.reference(t, (0.0, 0.0, 0.0)), expected):
            assert a.tobytes() == b.tobytes()


def test_heading_hold_without_error_keeps_the_schedule(gaits):
    # The nominal stride and frequency, no heading error: the targets never change.
    steering = _steering(gaits)
    steering.hold_heading()
    for t in np.arange(0.0, 4.0, 0.01):
        theta, rate, accel = steering.reference(t, (0.0, 0.0, 0.0))
        expected = gaits['trot'].reference(t, QUAD)
        assert theta.tobytes() == expected[0].tobytes() and rate.tobytes() == expected[1].tobytes()


@pytest.mark.parametrize('name', ['trot', 'pace', 'bound', 'amble'])
def test_commands_and_feedback_keep_the_reference_c1(gaits, name):
    steering = _steering(gaits, name)
    commands = {0.0: (0.3, 0.0), 1.5: (0.8, 0.05), 3.2: (1.2, -0.1), 5.5: (0.2, 0.0)}
    t, theta, rate, accel, step = _drive(steering, commands, 8.0, hold=True)
    assert steering.frequency > 0 and np.isfinite(theta).all()
    _assert_c1(t, theta, rate, accel, step)


def test_the_frequency_warp_ends_its_blend_on_a_step_boundary(gaits):
    steering = _steering(gaits)
    steering.set_command(steering.envelope.vx_max, 0.0)     # frequency above 1
    t, theta, rate, accel, step = _drive(steering, {}, 4.0)
    assert steering.frequency > 1.0
    phi, _, _ = steering._phase(steering._t0 + steering._blend)
    assert phi == pytest.approx(steering._phi0 + gaits['trot'].period, abs=1e-12)
    _assert_c1(t, theta, rate, accel, step)


def test_a_zero_command_rests_in_the_mean_pose_and_restarts_without_a_jump(gaits):
    steering = _steering(gaits)
    commands = {0.0: (0.4, 0.0), 2.3: (0.0, 0.0), 6.0: (0.4, 0.0)}
    t, theta, rate, accel, step = _drive(steering, commands, 9.0)
    rest = (t > 4.0) & (t < 6.0)         # the stride reached zero one step after the stop
    np.testing.assert_allclose(theta[rest], np.broadcast_to(steering.mean, theta[rest].shape),
                               atol=1e-12)
    assert np.abs(rate[rest]).max() < 1e-12
    assert np.abs(np.diff(theta, axis=0)).max() < np.abs(rate).max() * DT * 1.01
    _assert_c1(t, theta, rate, accel, step)
    assert steering.strides()[0] > 0                        # walking again


def _drive_to(steering, duration, changes, hold=False, dt=DT):
    """Like _drive, with {time: gait} changes of gait; also returns the phase per sample."""
    body = FakeBody(steering)
    if hold:
        steering.hold_heading()
    pending, out, pose = sorted(changes.items()), [], (0.0, 0.0, 0.0)
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        while pending and pending[0][0] <= t + 1e-12:
            gait = pending.pop(0)[1]
            steering.change_gait(gait, no_slip_speed(gait, QUAD, LENGTHS))
        reference = steering.reference(t, pose)
        phi = steering._phase(t)[0]
        out.append((t, *reference, math.floor(phi / steering.gait.period), phi,
                    steering.gait.name))
        pose = body.advance(dt)
    return [np.array([r[i] for r in out]) for i in range(7)]


@pytest.mark.parametrize('old, new', [('trot', 'pace'), ('pace', 'bound'), ('bound', 'amble'),
                                      ('amble', 'trot')])
def test_a_change_of_gait_goes_through_rest_without_a_jump(gaits, old, new):
    steering = _steering(gaits, old)
    t, theta, rate, accel, step, phi, name = _drive_to(steering, 7.0, {2.3: gaits[new]})
    _assert_c1(t, theta, rate, accel, step)
    # From the next boundary (3 s): to rest by 4 s, the rest pose moves to the new gait's by
    # 5 s, where the new gait starts at its phase zero and reaches its full stride by 6 s.
    np.testing.assert_allclose(theta[np.abs(t - 4.0) < 1e-9][0],
                               cycle_mean(gaits[old], QUAD), atol=1e-12)
    np.testing.assert_allclose(theta[np.abs(t - 5.0) < 1e-9][0],
                               cycle_mean(gaits[new], QUAD), atol=1e-12)
    assert set(name[t < 5.0 - 1e-9]) == {old} and set(name[t > 5.0 + 1e-9]) == {new}
    late = t > 6.0 + 1e-9
    np.testing.assert_allclose(phi[late], t[late] - 5.0, atol=1e-9)
    expected = np.array([gaits[new].reference(p, QUAD)[0] for p in phi[late]])
    np.testing.assert_allclose(theta[late], expected, atol=1e-12)
    assert not steering.changing_gait


def test_a_change_of_gait_keeps_the_command_and_refuses_a_second_one(gaits):
    steering = _steering(gaits)
    steering.set_command(0.3, 0.0)
    t, theta, rate, accel, step, _, _ = _drive_to(steering, 2.0, {0.5: gaits['pace']},
                                                  hold=True)
    assert steering.changing_gait
    with pytest.raises(ValueError, match="a change to 'pace' is under way"):
        steering.change_gait(gaits['bound'], 0.68)
    _assert_c1(t, theta, rate, accel, step)
    assert steering.command == (0.3, 0.0)


def test_the_envelope_clamps_and_says_which_field(gaits):
    steering = _steering(gaits)
    env = steering.envelope
    assert 0 < env.nominal_speed < env.vx_max and env.turning and env.wz_max > 0
    assert steering.set_command(0.3, 0.05) == []
    (vx, wz), phrases = steering.clamp(1e9, -1e9)
    assert (vx, wz) == (env.vx_max, -env.wz_max) and len(phrases) == 2
    assert phrases[0].startswith('linear.x 1e+09') and phrases[1].startswith('angular.z -1e+09')
    (vx, wz), phrases = steering.clamp(-0.5, 0.0)
    assert vx == 0.0 and 'linear.x -0.5' in phrases[0]
    (vx, wz), phrases = steering.clamp(0.0, 0.2)
    assert wz == 0.0 and 'no turning in place' in phrases[0]
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match='linear.x'):
            steering.set_command(bad, 0.0)
        with pytest.raises(ValueError, match='angular.z'):
            steering.set_command(0.1, bad)
    assert steering.command == (0.3, 0.05)                 # a refused command changes nothing


def test_a_biped_walks_forward_only(gaits):
    steering = _steering(gaits, 'walk', BIPED, half_track=0.0)
    assert not steering.envelope.turning and steering.envelope.wz_max == 0.0
    (_, wz), phrases = steering.clamp(0.2, 0.1)
    assert wz == 0.0 and 'cannot turn' in phrases[0]
    t, theta, rate, accel, step = _drive(steering, {0.0: (0.3, 0.0)}, 4.0, hold=True)
    left, right = steering.strides()
    assert left == right
    _assert_c1(t, theta, rate, accel, step)


def test_no_slip_speed_scales_with_the_links_and_the_step_period(gaits):
    gait = gaits['trot']
    base = no_slip_speed(gait, QUAD, LENGTHS)
    assert base > 0
    doubled = no_slip_speed(gait, QUAD, {j: 2 * v for j, v in LENGTHS.items()})
    assert doubled == pytest.approx(2 * base, rel=1e-12)


def test_the_shipped_gains_file_is_the_dataclass(tmp_path):
    gains = load_steering_gains()
    assert isinstance(gains, SteeringGains) and gains.max_stride > 1.0
    path = tmp_path / 'steering.yaml'
    path.write_text('max_strid: 1.2\n')
    with pytest.raises(ValueError, match=r'steering.yaml.*max_strid.*unknown key'):
        load_steering_gains(str(path))
    path.write_text('max_stride: -1\n')
    with pytest.raises(ValueError, match=r'max_stride.*positive'):
        load_steering_gains(str(path))


# -- velocity profiles ----------------------------------------------------------------------
def _profile(tmp_path, data):
    path = tmp_path / 'profile.yaml'
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def test_a_profile_plays_each_segment_once_at_its_time(tmp_path):
    segments = [{'t': 0.0, 'vx': 0.3}, {'t': 2.0, 'vx': 0.5, 'wz': 0.1}]
    path = _profile(tmp_path, {'segments': segments})
    segments = load_profile(path)
    assert segments == (Segment(0.0, 0.3, 0.0), Segment(2.0, 0.5, 0.1))
    player = ProfilePlayer(segments)
    assert player.due(0.0) == segments[0] and player.due(1.0) is None
    assert player.due(5.0) == segments[1] and player.due(6.0) is None
    assert player.command_at(1.99) == (0.3, 0.0) and player.command_at(2.0) == (0.5, 0.1)


@pytest.mark.parametrize('data, words', [
    ({'segments': [{'t': 0.0}, {'t': 0.0}]}, "segments[1].t': 0 s does not come after"),
    ({'segments': [{'t': 1.0}, {'t': 0.5}]}, 'times must increase'),
    ({'segments': [{'t': 0.0, 'vx': 'fast'}]}, 'segments[0].vx'),
    ({'segments': [{'t': 0.0, 'vx': float('nan')}]}, 'segments[0].vx'),
    ({'segments': [{'t': -1.0}]}, 'segments[0].t'),
    ({'segments': [{'vx': 0.2}]}, 'segments[0].t'),
    ({'segments': [{'t': 0.0, 'vz': 0.2}]}, 'segments[0].vz'),
    ({'segments': []}, 'segments'),
    ({'segs': []}, "'segments': missing"),
    ('segments: [{t: 0, vx: 0.2', 'profile.yaml'),
])
def test_a_bad_profile_is_one_line_naming_the_file_and_the_field(tmp_path, data, words):
    path = _profile(tmp_path, data)
    with pytest.raises(ValueError) as info:
        load_profile(path)
    text = str(info.value)
    assert str(path) in text and words in text and '\n' not in text
