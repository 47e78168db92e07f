"""
The simulator's ``/diagnostics``: the rules of each status's level, and the topic over DDS.

The rules are quad_bg_sim.diagnostics' (pure); the topic, diagnostic_msgs/DiagnosticArray from
a running ``sim`` on domain 84.
"""

import math
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import executable, NodeProcess, params, Probe, processes  # noqa: E402,I100
from param_client import ParamClient  # noqa: E402,I100

from quad_bg_sim.diagnostics import (ERROR, OK, sim_statuses, Snapshot,  # noqa: E402,I100
                                     WARN)
from quad_gait.diagnostics import gait_statuses, GaitSnapshot  # noqa: E402,I100

NAMES = ('sim: real time', 'sim: commands', 'sim: watchdog', 'sim: energy')


def _snapshot(**changes) -> Snapshot:
    values = {'wall': 10.0, 'sim_s': 5.0, 'state': 'running', 'real_time_factor': 1.0,
              'ticks': 2500, 'overruns': 0, 'late_commands': 0, 'accepted': 2500,
              'rejected': {'over_limit': 0}, 'current_limit': 40000.0, 'has_command': True,
              'tripped': False, 'trips': 0, 'watchdog_timeout': 0.2, 'residual': 1e-12,
              'energies': {'drive_a': 10.0, 'dissipated_b': 4.0}, 'stored_change': 6.0}
    values.update(changes)
    return Snapshot(**values)


def _levels(now, before=None):
    return {s.name: s.level for s in sim_statuses('sim', now, before)}


def test_a_healthy_run_is_ok_everywhere():
    before = _snapshot(wall=9.0, sim_s=4.0)
    assert _levels(_snapshot(), before) == dict.fromkeys(NAMES, OK)


@pytest.mark.parametrize('changes, name, level', [
    ({'overruns': 1}, 'sim: real time', WARN),
    ({'sim_s': 4.5}, 'sim: real time', WARN),                   # 0.5 of the pace
    ({'real_time_factor': 0.0, 'sim_s': 4.1}, 'sim: real time', OK),    # lockstep: no pace
    ({'state': 'paused', 'sim_s': 4.0}, 'sim: real time', OK),
    ({'rejected': {'over_limit': 3}}, 'sim: commands', WARN),
    ({'tripped': True, 'trips': 1}, 'sim: watchdog', WARN),
    ({'has_command': False}, 'sim: watchdog', WARN),
    ({'residual': 1e-4}, 'sim: energy', WARN),
    ({'residual': 0.5}, 'sim: energy', ERROR),
    ({'residual': math.nan}, 'sim: energy', ERROR),
    ({'stored_change': 5.0}, 'sim: energy', WARN),              # 1 J of 10 unaccounted
])
def test_each_problem_sets_its_status_level(changes, name, level):
    before = _snapshot(wall=9.0, sim_s=4.0)
    levels = _levels(_snapshot(**changes), before)
    assert levels[name] == level
    assert all(v == OK for k, v in levels.items() if k != name), levels


def test_rejections_before_the_last_period_no_longer_warn():
    before = _snapshot(wall=9.0, sim_s=4.0, rejected={'over_limit': 3})
    now = _snapshot(rejected={'over_limit': 3})
    status = {s.name: s for s in sim_statuses('sim', now, before)}['sim: commands']
    assert status.level == OK and ('clamped over_limit', '3') in status.values


def test_gait_node_statuses():
    before = GaitSnapshot(answered=500, saturated=2, current_limit=40000.0,
                          problems={'clamped': 1})
    quiet = gait_statuses('gait', GaitSnapshot(1000, 2, 40000.0, {'clamped': 1}), before)
    assert [(level, name) for level, name, _, _ in quiet] == [(OK, 'gait: servo'),
                                                              (OK, 'gait: inputs')]
    busy = gait_statuses('gait', GaitSnapshot(1000, 40, 40000.0, {'clamped': 1, 'joints': 3}),
                         before)
    assert busy[0][0] == WARN and '38 of 500 answers at the current limit' in busy[0][2]
    assert busy[1][0] == WARN and '3 joints' in busy[1][2]


def _statuses(probe):
    msg = probe.received['/diagnostics'][-1][1]
    return {s.name: s for s in msg.status}


@pytest.mark.dds
def test_diagnostics_arrive_with_honest_levels(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    domain = 84
    sim = NodeProcess(executable('quad_bg_sim', 'sim') + params(
        model='leg', wait_for_commands=False), domain, tmp_path / 'sim.log')
    probe = Probe(domain, {'/diagnostics': DiagnosticArray})
    try:
        with processes(sim):
            sim.wait_for_log('clock running', 120)
            probe.wait_for('/diagnostics', 2, 30)
            statuses = _statuses(probe)
            assert sorted(statuses) == sorted(NAMES)
            # No gait node: the watchdog holds the currents at zero.
            watchdog = statuses['sim: watchdog']
            assert watchdog.level == bytes([WARN]), watchdog
            assert watchdog.hardware_id == '/sim'
            assert statuses['sim: commands'].level == bytes([OK])
            assert statuses['sim: energy'].level == bytes([OK]), statuses['sim: energy']
            keys = {kv.key for kv in statuses['sim: real time'].values}
            assert {'achieved real-time factor', 'overruns (re-anchored)'} <= keys
            # A command over the limit is clamped: the next period's status says so.
            from std_msgs.msg import Float64MultiArray, MultiArrayDimension
            ParamClient(probe, '/sim').set_value('current_limit', 1.0)
            command = Float64MultiArray(
                data=[5.0, 0.0])
            command.layout.dim = [MultiArrayDimension(label=j, size=1, stride=1)
                                  for j in ('leg_link1', 'leg_link2')]
            publisher = probe.publisher('motor_currents', Float64MultiArray)
            seen = []

            def clamped():
                publisher.publish(command)
                probe.wait_for('/diagnostics', len(probe.received['/diagnostics']) + 1, 30)
                status = _statuses(probe)['sim: commands']
                seen.append(status)
                return status.level == bytes([WARN]) and 'over_limit' in status.message
            assert any(clamped() for _ in range(10)), seen[-1]
    finally:
        probe.close()
