"""
Steering through the node graph over real DDS.

A velocity profile played by the gait node in lockstep gives the offline run's path; cmd_vel
from a probe steers the gait node, out-of-range commands are clamped and bad ones refused with
a warning, and a command that stops coming brings the robot to rest.
"""

import json
import math
import pathlib
import subprocess
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (  # noqa: E402,I100
    executable, NodeProcess, params, Probe, processes, ros_env, wait_until)

from geometry_msgs.msg import Twist  # noqa: E402,I100
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from quad_bg_sim.runner import run_streamed, RunConfig  # noqa: E402
from quad_gait.config import config_path  # noqa: E402
from quad_gait.velocity_profile import load_profile  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.slow]


def test_a_profile_through_the_lockstep_graph_walks_the_offline_path(tmp_path):
    profile = config_path('cmd_vel_left_arc.yaml')
    out = tmp_path / 'out'
    result = subprocess.run(
        executable('quad_bg_sim', 'bringup') + [
            '--model', 'quad', '--gait', 'trot', '--duration', '6', '--rtf', '0',
            '--cmd-vel', str(profile), '--out', str(out)],
        env=ros_env(68), capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert 'steering: no-slip speed' in result.stderr
    graph = json.loads(result.stdout)
    _, offline = run_streamed(RunConfig(model='quad', gait='trot', duration=6.0,
                                        cmd_vel=load_profile(profile), heading_hold=True))
    for key in ('distance_x_m', 'drift_y_m', 'heading_rad'):
        assert graph[key] == pytest.approx(offline[key], rel=0.03), key
    assert offline['heading_rad'] > 0.3            # it did turn


def _status(msg):
    return {d.label: v for d, v in zip(msg.layout.dim, msg.data)}


def test_cmd_vel_steers_is_clamped_refuses_nan_and_times_out(tmp_path):
    domain = 67
    probe = Probe(domain, {'steering': Float64MultiArray, 'joint_states': JointState})
    sim = NodeProcess(executable('quad_bg_sim', 'sim') + params(
        model='quad', real_time_factor=1.0, wait_for_commands=True), domain,
        tmp_path / 'sim.log')
    gait = NodeProcess(executable('quad_gait', 'trot') + params(cmd_vel_timeout=1.0), domain,
                       tmp_path / 'gait.log')
    try:
        with processes(sim, gait):
            sim.wait_for_log('clock running', 90)
            publisher = probe.publisher('cmd_vel', Twist)
            wait_until(lambda: publisher.get_subscription_count() > 0, 20, 'cmd_vel subscriber')

            def send(vx, wz=0.0, seconds=1.0):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    msg = Twist()
                    msg.linear.x, msg.angular.z = vx, wz
                    publisher.publish(msg)
                    time.sleep(0.1)

            def last_status():
                return _status(probe.received['steering'][-1][1])

            send(0.3)
            wait_until(lambda: probe.received['steering']
                       and last_status()['vx_clamped'] == 0.3, 20, 'steering at 0.3 m/s')
            assert last_status()['heading_hold'] == 1.0       # auto: on with the first command
            send(99.0, 0.0, 0.5)
            wait_until(lambda: last_status()['vx_commanded'] == 99.0, 20, 'the huge command')
            top = last_status()['vx_clamped']
            assert 0.3 < top < 99.0
            send(math.nan, 0.0, 0.5)
            gait.wait_for_log('cmd_vel: linear.x = nan is not finite: ignored', 20)
            assert last_status()['vx_commanded'] == 99.0      # the bad one changed nothing
            # No more commands: after cmd_vel_timeout the robot comes to rest.
            gait.wait_for_log('coming to rest', 30)
            wait_until(lambda: last_status()['vx_clamped'] == 0.0, 20, 'the rest command')
            wait_until(lambda: last_status()['stride_left'] == 0.0
                       and last_status()['stride_right'] == 0.0, 30, 'strides at zero')
            states = [m for _, m in probe.received['joint_states']]
            assert states and all(math.isfinite(v) for m in states[-50:] for v in m.position)
            gait_log = gait.text()
    finally:
        probe.close()
    assert 'clamped' in gait_log and 'linear.x 99 m/s outside 0 .. ' in gait_log
    assert 'Traceback' not in gait_log and 'Traceback' not in sim.log.read_text()


def test_cmd_vel_as_twist_stamped_under_the_parameter(tmp_path):
    from geometry_msgs.msg import TwistStamped
    domain = 66
    probe = Probe(domain, {'steering': Float64MultiArray})
    sim = NodeProcess(executable('quad_bg_sim', 'sim') + params(
        model='quad', real_time_factor=1.0, wait_for_commands=True), domain,
        tmp_path / 'sim.log')
    gait = NodeProcess(executable('quad_gait', 'trot') + params(cmd_vel_stamped=True,
                                                                heading_hold='off'),
                       domain, tmp_path / 'gait.log')
    try:
        with processes(sim, gait):
            sim.wait_for_log('clock running', 90)
            publisher = probe.publisher('cmd_vel', TwistStamped)
            wait_until(lambda: publisher.get_subscription_count() > 0, 20, 'cmd_vel subscriber')
            end = time.monotonic() + 20
            while time.monotonic() < end and not probe.received['steering']:
                msg = TwistStamped()
                msg.twist.linear.x = 0.2
                publisher.publish(msg)
                time.sleep(0.1)
            assert probe.received['steering'], 'no steering status within 20 s'
            status = _status(probe.received['steering'][-1][1])
    finally:
        probe.close()
    assert status['vx_clamped'] == 0.2 and status['heading_hold'] == 0.0
