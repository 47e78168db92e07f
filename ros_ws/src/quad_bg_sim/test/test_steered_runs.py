"""
Steered offline runs: the plant follows velocity profiles through quad_gait's steering.

Speeds are judged per segment once a segment has had two steps to settle, headings at step
boundaries (within a step the body swings with the legs).
"""

import math

import numpy as np
import pytest

from quad_bg_sim.runner import run, run_streamed, RunConfig
from quad_gait.config import config_path
from quad_gait.velocity_profile import load_profile, Segment


def _run(model='quad', gait='trot', duration=10.0, segments=None, hold=True):
    return run_streamed(RunConfig(model=model, gait=gait, duration=duration, cmd_vel=segments,
                                  heading_hold=hold))


def _window(record, start, stop):
    return (record.t >= start - 1e-9) & (record.t < stop - 1e-9)


@pytest.mark.parametrize('gait', ['trot', 'bound'])
def test_speed_steps_are_tracked_per_segment(gait):
    segments = load_profile(config_path('cmd_vel_speed_steps.yaml'))
    record, metrics = _run(gait=gait, duration=20.0, segments=segments)
    ends = [s.t for s in segments[1:]] + [20.0]
    for segment, end in zip(segments, ends):
        achieved = record.body[_window(record, segment.t + 2.0, end), 3].mean()
        assert achieved == pytest.approx(segment.vx, rel=0.10), (segment, achieved)
    tracking = metrics['cmd_vel_tracking']
    assert tracking['vx_mean_ratio'] == pytest.approx(1.0, abs=0.1)
    assert tracking['clamped'] == [] and math.isfinite(tracking['vx_rms_mps'])
    assert abs(record.body[:, 1]).max() < 0.05


@pytest.mark.parametrize('wz', [0.1, -0.1])
def test_an_arc_turns_by_wz_t_on_a_radius_of_vx_over_wz(wz):
    vx, duration = 0.3, 10.0
    record, metrics = _run(duration=duration, segments=(Segment(0.0, vx, wz),))
    heading = record.body[-1, 2]
    assert heading == pytest.approx(wz * duration, rel=0.15)
    radius = record.body[:, 3].mean() / (heading / duration)
    assert abs(radius) == pytest.approx(vx / abs(wz), rel=0.15)
    assert metrics['cmd_vel_tracking']['final_pose']['heading_rad'] == heading


def test_a_stop_comes_to_rest_and_restarts_without_a_current_spike():
    segments = load_profile(config_path('cmd_vel_stop_restart.yaml'))
    record, metrics = _run(duration=15.0, segments=segments)
    rest = _window(record, 7.0, 9.0)
    assert np.abs(record.body[rest, 3]).max() < 0.02
    assert np.ptp(record.reference[rest], axis=0).max() < 1e-9      # standing still
    # The servo meets its current limit for a few ms at the schedules' own kinks in any walk,
    # so the spike is judged by the 99th percentile and the time spent at the limit.
    steady, _ = _run(duration=6.0, segments=(Segment(0.0, 0.4, 0.0),))
    walking = np.abs(steady.currents[_window(steady, 2.0, 6.0)])
    restart = np.abs(record.currents[_window(record, 9.0, 12.0)])
    assert np.percentile(restart, 99) <= 1.05 * np.percentile(walking, 99)
    limit = walking.max()
    assert np.mean(restart >= limit) <= np.mean(walking >= limit)
    assert metrics['cmd_vel_tracking']['final_pose']['x_m'] > record.body[rest, 0][-1] + 0.5


@pytest.mark.parametrize('gait', ['trot', 'bound'])
def test_heading_hold_alone_walks_the_thesis_stride_straight(gait):
    record, metrics = _run(gait=gait, segments=None, hold=True)
    open_loop = run(RunConfig(model='quad', gait=gait, duration=10.0))
    assert abs(record.body[:, 1]).max() < 0.05
    at_steps = np.isclose(record.t % 1.0, 0.0) | np.isclose(record.t % 1.0, 1.0)
    assert np.abs(record.body[at_steps, 2]).max() < 0.05
    assert record.body[-1, 0] == pytest.approx(open_loop.body[-1, 0], rel=0.05)
    assert metrics['cmd_vel_tracking']['vx_rms_mps'] is None     # no speed was commanded


@pytest.mark.xfail(strict=True, reason='stride modulation cannot cancel the pace yaw on quad: '
                   'its left legs always run the first-step pattern, and the yaw rate depends '
                   'on the left stride alone (-0.05 to -0.31 rad/s for strides 0.25 to 1.25, '
                   'whatever the right stride; docs/model.md "Steering")')
def test_heading_hold_walks_the_pace_straight():
    record, _ = _run(gait='pace', segments=None, hold=True)
    assert abs(record.body[:, 1]).max() < 0.05


@pytest.mark.xfail(strict=True, reason='in quad3d_held a stride difference does not yaw the '
                   'body in a consistent sense (docs/model.md "Steering")')
def test_heading_hold_walks_quad3d_held_straight():
    record, _ = _run(model='quad3d_held', segments=None, hold=True)
    assert abs(record.body[:, 1]).max() < 0.05


def test_a_model_that_does_not_walk_takes_no_velocity_command():
    with pytest.raises(ValueError, match=r"^model 'leg' does not walk"):
        run(RunConfig(model='leg', duration=1.0, cmd_vel=(Segment(0.0, 0.2, 0.0),)))


def test_commands_outside_the_envelope_are_clamped_and_reported():
    segments = (Segment(0.0, 50.0, 0.0), Segment(2.0, 0.3, 5.0))
    record, metrics = _run(duration=4.0, segments=segments)
    clamped = metrics['cmd_vel_tracking']['clamped']
    assert len(clamped) == 2 and clamped[0].startswith('segment at 0 s: linear.x 50 m/s')
    assert 'angular.z 5 rad/s' in clamped[1]
    assert np.isfinite(record.body).all()


def test_the_commanded_path_is_the_arc_of_the_command_and_is_plotted(tmp_path):
    from quad_bg_sim.analysis.plots import commanded_path, plot_tracking
    record, metrics = _run(duration=4.0, segments=(Segment(0.0, 0.3, 0.1),))
    commands = metrics['cmd_vel_tracking']['commands']
    assert commands == [[0.0, 0.3, 0.1]]
    vx, wz, x, y = commanded_path(record, commands)
    assert set(vx) == {0.3} and set(wz) == {0.1}
    # The arc of radius 3 m from the origin, heading 0: (R sin wt, R (1 - cos wt)).
    t = record.t[-1]
    assert x[-1] == pytest.approx(3.0 * math.sin(0.1 * t), abs=2e-3)
    assert y[-1] == pytest.approx(3.0 * (1 - math.cos(0.1 * t)), abs=2e-3)
    path = plot_tracking(record, commands, tmp_path / 'tracking.png')
    assert path.stat().st_size > 10_000
