"""
The real-time command path over real DDS: a flood of commands, commands out of order, warnings.

A probe in the test publishes motor_currents at a simulator process (or joint_states at a gait
node): a flood of valid commands is dropped beyond a few per state and reported while the
states stay consecutive; a command answering an older state than the held one is rejected;
throttled warnings say how many were held back, and the totals are reported at shutdown.
"""

import json
import pathlib
import re
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (  # noqa: E402,I100
    executable, NodeProcess, params, Probe, processes, wait_until)

from sensor_msgs.msg import JointState  # noqa: E402,I100
from std_msgs.msg import Float64MultiArray  # noqa: E402

from quad_bg_sim.command_gate import COMMAND_PROBLEMS  # noqa: E402
from quad_bg_sim.messages import joint_state_msg  # noqa: E402
from quad_bg_sim.models import build_model  # noqa: E402
from quad_gait.protocol import labelled_array, stamp_ns  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.slow]

# The throttle period of the nodes' warnings (sim_node.WARN_PERIOD, gait_node.WARN_PERIOD), s.
WARN_PERIOD = 5.0


def sim(tmp_path, domain, **values):
    return NodeProcess(executable('quad_bg_sim', 'sim') + params(**values), domain,
                       tmp_path / f'sim_{time.monotonic_ns()}.log')


def matched(probe, topic, cls):
    publisher = probe.publisher(topic, cls)
    wait_until(lambda: publisher.get_subscription_count() > 0, 10, 'subscription')
    # Matched on this side is not yet matched on the other: give discovery a moment.
    time.sleep(0.5)
    return publisher


def warnings(log, needle):
    return [line for line in log.splitlines() if '[WARN]' in line and needle in line]


def test_a_flood_of_commands_is_dropped_and_reported_and_the_states_stay_consecutive(tmp_path):
    domain = 75
    joints = build_model('leg').joints
    metrics = tmp_path / 'metrics.json'
    probe = Probe(domain, {'joint_states': JointState})
    command = labelled_array(joints, [0.5, -0.5])
    sent = 0
    try:
        with processes(sim(tmp_path, domain, model='leg', wait_for_commands=False,
                           metrics_file=str(metrics))) as (s,):
            s.wait_for_log('clock running', 60)
            publisher = matched(probe, 'motor_currents', Float64MultiArray)
            probe.clear()
            # Valid commands as fast as this process can publish them, for longer than the
            # throttle period, so that the flood warning is logged twice.
            end = time.monotonic() + WARN_PERIOD + 1.0
            while time.monotonic() < end:
                for _ in range(100):
                    publisher.publish(command)
                sent += 100
                # Let the probe's pump take the states (the GIL), or they pile up here.
                time.sleep(0)
            time.sleep(0.5)
            states = [m for _, m in list(probe.received['joint_states'])]
            alive = s.process.poll() is None
            code = s.stop()
            log = s.log.read_text()
    finally:
        probe.close()
    assert alive and code == 0, log[-3000:]
    assert 'Traceback' not in log
    # Every state one period after the one before: the flood made the simulator skip none.
    t = np.array([stamp_ns(m.header.stamp) for m in states])
    assert len(t) > 100 and (np.diff(t) == 2_000_000).all(), np.unique(np.diff(t))
    assert all(np.isfinite(m.position).all() for m in states)
    report = json.loads(metrics.read_text())['sim_node']
    flood = report['commands_rejected']['flood']
    # The gate reads at most 2 per state and 100 per second (plus a burst of 50): far fewer
    # than were sent, whatever the machine's speed (ticks and wall time bound the budget).
    budget = 2 * (report['ticks'] + 1) + 100 * report['run_wall_s'] + 50
    assert report['commands_accepted'] <= budget
    assert flood > 0 and report['commands_accepted'] + flood <= sent
    assert sum(report['commands_rejected'].values()) == flood
    lines = warnings(log, 'motor_currents: more than 2 commands per published state')
    assert 2 <= len(lines) <= 3, lines
    assert 'more since the last' not in lines[0] and 'dropped unread' in lines[0]
    since = [int(re.search(r'\((\d+) more since the last', line).group(1)) for line in lines[1:]]
    assert all(n > 0 for n in since), lines
    suppressed = report['warnings_suppressed']['flood']
    assert suppressed == flood - len(lines) and sum(since) <= suppressed
    assert f'warnings not logged (throttled): {suppressed} flood' in log


def test_a_command_answering_an_older_state_than_the_held_one_is_rejected(tmp_path):
    domain = 76
    joints = build_model('leg').joints
    metrics = tmp_path / 'metrics.json'
    probe = Probe(domain, {'joint_states': JointState})
    try:
        # A slow clock and a long max age: the commands below are out of order, never stale.
        with processes(sim(tmp_path, domain, model='leg', wait_for_commands=False,
                           publish_rate=50.0, command_max_age=5.0, watchdog_timeout=5.0,
                           metrics_file=str(metrics))) as (s,):
            s.wait_for_log('clock running', 60)
            publisher = matched(probe, 'motor_currents', Float64MultiArray)
            probe.wait_for('joint_states', 3, 10)
            for _ in range(3):
                latest = stamp_ns(probe.received['joint_states'][-1][1].header.stamp)
                # The newer answer, the same one again (accepted), then an older one.
                publisher.publish(labelled_array(joints, [1.0, 1.0], answers_ns=latest))
                publisher.publish(labelled_array(joints, [2.0, 2.0], answers_ns=latest))
                publisher.publish(labelled_array(joints, [3.0, 3.0],
                                                 answers_ns=latest - 20_000_000))
                time.sleep(0.3)
            time.sleep(0.5)
            code = s.stop()
            log = s.log.read_text()
    finally:
        probe.close()
    assert code == 0 and 'Traceback' not in log
    report = json.loads(metrics.read_text())['sim_node']
    assert report['commands_accepted'] == 6
    assert report['commands_rejected'] == dict.fromkeys(COMMAND_PROBLEMS, 0) | {
        'out_of_order': 3}
    lines = warnings(log, 'out of order, rejected')
    assert len(lines) == 1 and 'older than the one the held command answers' in lines[0]
    assert report['warnings_suppressed'] == {'out_of_order': 2}
    assert 'warnings not logged (throttled): 2 out_of_order' in log


def test_the_gait_node_says_how_many_warnings_it_held_back(tmp_path):
    domain = 77
    joints = build_model('quad').joints
    probe = Probe(domain, {'motor_currents': Float64MultiArray})
    bad = joint_state_msg(2, joints, [0.2] * 7, [0.0] * 8)
    try:
        g = NodeProcess(executable('quad_gait', 'trot') + params(model='quad'), domain,
                        tmp_path / 'trot.log')
        with processes(g):
            g.wait_for_log('slot 1', 30)
            publisher = matched(probe, 'joint_states', JointState)
            for _ in range(4):
                publisher.publish(bad)
            g.wait_for_log('8 names but 7 positions', 10)
            # Past the throttle period the next one is logged, with the count held back.
            time.sleep(WARN_PERIOD + 0.2)
            publisher.publish(bad)
            g.wait_for_log('more since the last', 10)
            code = g.stop()
            log = g.log.read_text()
    finally:
        probe.close()
    assert code == 0 and 'Traceback' not in log
    lines = warnings(log, '8 names but 7 positions')
    assert len(lines) == 2, lines
    assert 'more since the last' not in lines[0] and '(3 more since the last)' in lines[1]
    assert 'warnings not logged (throttled): 3 length' in log
    assert not probe.received['motor_currents']
