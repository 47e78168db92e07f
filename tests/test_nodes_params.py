"""
The nodes' parameters as ``ros2 param`` meets them, through real DDS (domains 80-83, 87).

Every parameter has a value in one GetParameters batch (``ros2 param dump`` is complete); a
dump loaded back with ``--params-file`` starts the same configuration; the gait node shows the
values it runs with, not placeholders; a runtime set changes what the node does (seen on its
topics), a read-only or invalid one is refused with a reason and the node keeps running;
``--help`` prints the usage and exits 0 without starting a node.
"""

import json
import pathlib
import subprocess
import sys

import pytest
import yaml

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (executable, NodeProcess, params, Probe, processes,  # noqa: E402,I100
                           ros_env, wait_until)
from param_client import ParamClient  # noqa: E402,I100

pytestmark = [pytest.mark.dds]

SIM_READY = 'ready in'
GAIT_READY = "gait '"


def _sim(tmp_path, domain, *extra, name='sim'):
    return NodeProcess(executable('quad_bg_sim', 'sim') + list(extra), domain,
                       tmp_path / f'{name}.log')


def _latest_json(probe, topic):
    return json.loads(probe.received[topic][-1][1].data)


def test_sim_dump_is_complete_and_restarts_the_same_configuration(tmp_path):
    from std_msgs.msg import String
    domain = 80
    sim = _sim(tmp_path, domain, *params(model='leg', wait_for_commands=False,
                                         parameter_overrides=['R_m=0.5']))
    probe = Probe(domain, {'sim_info': String}, latched=['sim_info'])
    try:
        with processes(sim):
            sim.wait_for_log(SIM_READY, 120)
            client = ParamClient(probe, '/sim')
            values = client.values()
            for name in ('initial_angles', 'params_files', 'parameter_overrides', 'model',
                         'real_time_factor', 'current_limit', 'use_sim_time'):
                assert name in values and values[name] is not None, (name, values)
            assert values['initial_angles'] == [] and values['params_files'] == []
            assert values['parameter_overrides'] == ['R_m=0.5']
            # Every descriptor has a description; the runtime ones alone are writable.
            names = sorted(n for n in values if n not in ('use_sim_time',
                                                          'start_type_description_service'))
            writable = {d.name for d in client.describe(names) if not d.read_only}
            assert writable == {'real_time_factor', 'current_limit', 'watchdog_timeout',
                                'command_grace', 'command_max_age', 'marker_rate'}
            assert all(d.description for d in client.describe(names))
            dump = tmp_path / 'sim_dump.yaml'
            dump.write_text(client.dump_text())
            assert 'initial_angles: []' in dump.read_text()
        probe.close()
        probe = Probe(domain, {'sim_info': String}, latched=['sim_info'])
        again = _sim(tmp_path, domain, '--ros-args', '--params-file', str(dump), name='again')
        with processes(again):
            again.wait_for_log(SIM_READY, 120)
            assert ParamClient(probe, '/sim').dump() == yaml.safe_load(dump.read_text())
            probe.wait_for('sim_info')
            info = _latest_json(probe, 'sim_info')
            assert info['model'] == 'leg' and info['parameters']['R_m'] == 0.5
    finally:
        probe.close()


def test_gait_node_shows_the_values_it_runs_with_and_a_dump_restarts_it(tmp_path):
    from std_msgs.msg import String
    domain = 81
    gait = NodeProcess(executable('quad_gait', 'trot'), domain, tmp_path / 'trot.log')
    probe = Probe(domain, {'gait_info': String}, latched=['gait_info'])
    try:
        with processes(gait):
            gait.wait_for_log(GAIT_READY, 60)
            client = ParamClient(probe, '/gait')
            values = client.values()
            assert values['gait'] == 'trot' and values['model'] == 'quad'
            assert values['natural_frequency'] == 130.0 and values['damping_ratio'] == 0.7
            assert values['current_limit'] == 40000.0 and values['step_period'] == 1.0
            probe.wait_for('gait_info')
            info = _latest_json(probe, 'gait_info')
            assert info['natural_frequency'] == 130.0 and info['step_period_s'] == 1.0
            dump = tmp_path / 'gait_dump.yaml'
            dump.write_text(client.dump_text())
            first = client.dump()
        argv = executable('quad_gait', 'gait') + ['--ros-args', '--params-file', str(dump)]
        again = NodeProcess(argv, domain, tmp_path / 'again.log')
        with processes(again):
            again.wait_for_log(GAIT_READY, 60)
            assert ParamClient(probe, '/gait').dump() == first
    finally:
        probe.close()


def test_a_runtime_set_changes_the_sim_and_refusals_have_reasons(tmp_path):
    from std_msgs.msg import Float64MultiArray, String
    domain = 82
    sim = _sim(tmp_path, domain, *params(model='quad'))
    gait = NodeProcess(executable('quad_gait', 'trot'), domain, tmp_path / 'trot.log')
    probe = Probe(domain, {'sim_info': String, 'motor_power': Float64MultiArray},
                  latched=['sim_info'])
    try:
        with processes(sim, gait):
            sim.wait_for_log('clock running', 180)
            client = ParamClient(probe, '/sim')
            probe.wait_for('sim_info')
            assert _latest_json(probe, 'sim_info')['runtime']['current_limit'] == 40000.0
            # A limit the trot's servo exceeds: the sim clamps (its log says so) and reports it.
            # An integer, as `ros2 param set /sim current_limit 5` sends it: taken as 5.0.
            result = client.set_value('current_limit', 5)
            assert result.successful, result.reason
            wait_until(lambda: _latest_json(probe, 'sim_info')['runtime']['current_limit']
                       == 5.0, 10, 'sim_info with the new limit')
            sim.wait_for_log('beyond the current limit 5 A', 30)
            assert client.values()['current_limit'] == 5.0
            # Paced -> lockstep -> paced at run time: the clock keeps running.
            for rtf in (0.0, 1.0):
                result = client.set_value('real_time_factor', rtf)
                assert result.successful, result.reason
                sim.wait_for_log('now ' + ('lockstep' if rtf == 0 else 'real-time factor 1'),
                                 10)
            probe.clear()
            probe.wait_for('motor_power', 10)
            # Read-only: refused by rclpy, the value stays.
            result = client.set_value('model', 'leg')
            assert not result.successful and 'read-only' in result.reason, result.reason
            result = client.set_value('publish_rate', 250.0)
            assert not result.successful and result.reason
            # Out of range and of the wrong type: refused with a reason.
            result = client.set_value('watchdog_timeout', -1.0)
            assert not result.successful and result.reason, result
            result = client.set_value('current_limit', 'a lot')
            assert not result.successful and result.reason, result
            values = client.values()
            assert values['model'] == 'quad' and values['publish_rate'] == 500.0
            assert values['watchdog_timeout'] == 0.2 and values['current_limit'] == 5.0
            # Still running.
            probe.clear()
            probe.wait_for('motor_power', 10)
            assert sim.process.poll() is None
        assert 'Traceback' not in sim.log.read_text()
    finally:
        probe.close()


def test_a_runtime_set_changes_the_gait_node(tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String
    domain = 83
    sim = _sim(tmp_path, domain, *params(model='quad'))
    gait = NodeProcess(executable('quad_gait', 'trot'), domain, tmp_path / 'trot.log')
    from diagnostic_msgs.msg import DiagnosticArray
    probe = Probe(domain, {'gait_info': String, 'motor_currents': Float64MultiArray,
                           'joint_states': JointState, '/diagnostics': DiagnosticArray},
                  latched=['gait_info'])
    try:
        with processes(sim, gait):
            sim.wait_for_log('clock running', 180)
            client = ParamClient(probe, '/gait')
            probe.wait_for('motor_currents', 50)
            # The gait node's own limit: its commands stay within it (the sim's is 40000 A).
            result = client.set_value('current_limit', 3.0)
            assert result.successful, result.reason
            wait_until(lambda: _latest_json(probe, 'gait_info')['current_limit'] == 3.0, 10,
                       'gait_info with the new limit')
            probe.clear()
            probe.wait_for('motor_currents', 200)
            peaks = [max(abs(v) for v in msg.data) for _, msg in
                     probe.received['motor_currents'][-150:]]
            assert max(peaks) <= 3.0 + 1e-9 and max(peaks) > 2.9, max(peaks)
            # ... and its diagnostics say the servo saturates.
            n = len(probe.received['/diagnostics'])
            probe.wait_for('/diagnostics', n + 4, 30)
            servo = [st for _, m in probe.received['/diagnostics'][n:] for st in m.status
                     if st.name == 'gait: servo']
            assert servo and servo[-1].level == b'\x01', servo
            assert 'at the current limit 3 A' in servo[-1].message, servo[-1]
            for name, value in (('natural_frequency', 100.0), ('damping_ratio', 0.9),
                                ('heading_hold', False), ('cmd_vel_timeout', 1.0)):
                result = client.set_value(name, value)
                assert result.successful, (name, result.reason)
            info = _latest_json(probe, 'gait_info')
            wait_until(lambda: _latest_json(probe, 'gait_info')['cmd_vel_timeout_s'] == 1.0,
                       10, 'gait_info with the new values')
            info = _latest_json(probe, 'gait_info')
            assert info['natural_frequency'] == 100.0 and info['heading_hold'] == 'off'
            # Refusals: read-only, a placeholder, a bad word, a gait the model lacks.
            result = client.set_value('step_period', 2.0)
            assert not result.successful and 'read-only' in result.reason, result.reason
            result = client.set_value('gait', 'walk')
            assert not result.successful and 'gait:' in result.reason, result.reason
            result = client.set_value('natural_frequency', 0.0)
            assert not result.successful and 'natural_frequency' in result.reason
            result = client.set_value('heading_hold', 'sideways')
            assert not result.successful and 'heading_hold' in result.reason
            assert 'parameter set refused: heading_hold' in gait.text()
            values = client.values()
            assert values['gait'] == 'trot' and values['natural_frequency'] == 100.0
            # `ros2 param set /gait heading_hold off` sends a boolean (YAML): stored as the word.
            assert values['heading_hold'] == 'off'
            probe.clear()
            probe.wait_for('motor_currents', 10)
        assert 'Traceback' not in gait.log.read_text()
    finally:
        probe.close()


def _legs(msg):
    """Return {leg: (link1, link2) reference angles} of a joint_references message."""
    angles = dict(zip(msg.name, msg.position))
    return {leg: (angles[f'{leg}_link1'], angles[f'{leg}_link2'])
            for leg in ('front_left', 'front_right', 'rear_left', 'rear_right')}


def test_a_runtime_gait_change_walks_on_with_the_new_gait(tmp_path):
    """``ros2 param set /gait gait pace`` on a trotting robot: through rest, then the pace."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    domain = 87
    sim = _sim(tmp_path, domain, *params(model='quad', real_time_factor=0.0))
    gait = NodeProcess(executable('quad_gait', 'trot'), domain, tmp_path / 'trot.log')
    probe = Probe(domain, {'gait_info': String, 'joint_references': JointState},
                  latched=['gait_info'])
    try:
        with processes(sim, gait):
            sim.wait_for_log('clock running', 180)
            client = ParamClient(probe, '/gait')
            probe.wait_for('joint_references', 100, 60)
            result = client.set_value('gait', 'pace')
            assert result.successful, result.reason
            result = client.set_value('gait', 'bound')
            assert not result.successful and 'under way' in result.reason, result.reason
            wait_until(lambda: _latest_json(probe, 'gait_info')['gait'] == 'pace', 20,
                       'gait_info naming the pace')
            start = len(probe.received['joint_references'])
            # Three steps of 1 s for the change, two more of the pace.
            probe.wait_for('joint_references', start + 2500, 240)
            # (The state t = 0 is answered more than once while the sim waits for commands.)
            refs = [m for _, m in probe.received['joint_references']][start - 1:]
            start = 1
            stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in refs]
            assert all(b > a for a, b in zip(stamps, stamps[1:]))
            theta = [[*m.position] for m in refs]
            rate = [[*m.velocity] for m in refs]
            # No jump: each sample moves no more than its rates allow over one period.
            top = max(abs(v) for row in rate for v in row)
            for a, b, ta, tb in zip(theta, theta[1:], stamps, stamps[1:]):
                assert max(abs(x - y) for x, y in zip(a, b)) <= top * (tb - ta) * 1.05 + 1e-9
            # At rest in between (every rate zero), and before it the trot's diagonal pairs,
            # after it the pace's lateral pairs.
            assert any(max(map(abs, row)) < 1e-9 for row in rate[start:])
            before, after = _legs(refs[start - 1]), _legs(refs[-1])
            assert before['front_left'] == before['rear_right'] != before['rear_left']
            assert after['front_left'] == after['rear_left'] != after['rear_right']
            assert ParamClient(probe, '/gait').values()['gait'] == 'pace'
            assert "gait: changing to 'pace'" in gait.text()
        assert 'Traceback' not in gait.log.read_text()
    finally:
        probe.close()


@pytest.mark.parametrize('package, exe', [('quad_bg_sim', 'sim'), ('quad_gait', 'gait'),
                                          ('quad_gait', 'trot'), ('quad_gait', 'pace'),
                                          ('quad_gait', 'bound'), ('quad_gait', 'amble'),
                                          ('quad_gait', 'walk')])
def test_help_prints_the_usage_and_exits_without_a_node(tmp_path, package, exe):
    result = subprocess.run(executable(package, exe) + ['--help'], env=ros_env(84),
                            capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    assert out.startswith(f'usage: {exe} ') and '--ros-args' in out and '--params-file' in out
    assert 'current_limit' in out and 'Topics' in out
    assert 'deriving the equations' not in out + result.stderr
    assert "gait '" not in result.stderr and result.stderr == ''
    if exe not in ('sim', 'gait'):
        assert f"gait * (string, default '{exe}')" in out     # * = changes at run time
