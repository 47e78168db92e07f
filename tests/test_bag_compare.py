"""
A recorded run of the node graph, read back from its bag.

The bag is complete, readable by rosbags, and gives the offline runner's metrics through the
one metrics code path.

The graph runs in lockstep (``--rtf 0``), so the run is the offline run whatever the load on the
machine; real-time runs are covered by test_nodes_graph.py.
"""

import json
import os
from pathlib import Path
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'ros_ws' / 'install'
DURATION = 10.0
PERIOD_NS = 2_000_000

pytestmark = [pytest.mark.dds, pytest.mark.slow]


def _exe(pkg: str, name: str) -> str:
    path = INSTALL / pkg / 'lib' / pkg / name
    if not path.exists():
        pytest.fail(f'{path} is not built: run make build')
    return str(path)


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return env


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    base = tmp_path_factory.mktemp('bag_compare')
    bag = base / 'trot_bag'
    result = subprocess.run(
        [_exe('quad_bg_sim', 'bringup'), '--model', 'quad', '--gait', 'trot', '--duration',
         str(DURATION), '--rtf', '0', '--record', str(bag), '--out', str(base / 'out')],
        capture_output=True, text=True, env=_env(87), timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    live = json.loads(result.stdout)
    offline = json.loads(subprocess.run(
        [_exe('quad_bg_sim', 'simulate'), '--model', 'quad', '--gait', 'trot', '--duration',
         str(DURATION), '--json', '--quiet'], capture_output=True, text=True, check=True,
        env=_env(87), timeout=600).stdout)
    compared = subprocess.run(
        [_exe('quad_msgs_tools', 'compare'), str(bag), '--out', str(base / 'cmp')],
        capture_output=True, text=True, env=_env(87), timeout=600)
    assert compared.returncode == 0, compared.stderr[-3000:]
    metrics = json.loads((base / 'cmp' / 'metrics.json').read_text())
    return bag, live, offline, metrics


def test_every_state_the_simulator_published_is_in_the_bag(recorded):
    from rosbags.highlevel import AnyReader
    bag, live, _, _ = recorded
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == '/joint_states']
        stamps = set()
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            stamps.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    ticks = int(round(DURATION * 1e9 / PERIOD_NS))
    assert stamps == {k * PERIOD_NS for k in range(ticks + 1)}
    assert live['sim_node']['ticks'] == ticks


def test_bag_metrics_are_the_offline_metrics(recorded):
    _, _, offline, metrics = recorded
    run = metrics['runs']['trot_bag']
    assert run['model'] == 'quad' and run['gait'] == 'trot'
    assert run['distance_x_m'] == pytest.approx(offline['distance_x_m'], rel=0.03)
    assert run['energy_J']['positive'] == pytest.approx(offline['energy_J']['positive'],
                                                        rel=0.03)
    assert abs(run['drift_y_m']) < 0.01 and abs(run['heading_rad']) < 0.01
    for leg, fraction in offline['stance_fraction'].items():
        assert run['stance_fraction'][leg] == pytest.approx(fraction, abs=0.01)
    assert run['power_balance_max_rel'] < 1e-6


def test_bag_carries_the_run_parameters(recorded):
    _, _, _, metrics = recorded
    run = metrics['runs']['trot_bag']
    parameters = run['settings']['parameters']
    assert parameters['M_b'] == 600.0 and parameters['mu_f'] == 0.7
    assert not metrics['parameter_differences']


def test_a_3d_run_compares_from_its_bag_as_offline(tmp_path):
    # The 3D model is one more model: its bag (full 3D odometry) gives the offline metrics.
    bag = tmp_path / 'bound3d'
    args = ['--model', 'quad3d_held', '--gait', 'bound', '--duration', '2']
    result = subprocess.run([_exe('quad_bg_sim', 'bringup'), *args, '--rtf', '0', '--record',
                             str(bag), '--out', str(tmp_path / 'out')],
                            capture_output=True, text=True, env=_env(88), timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    offline = json.loads(subprocess.run(
        [_exe('quad_bg_sim', 'simulate'), *args, '--json', '--quiet'], capture_output=True,
        text=True, check=True, env=_env(88), timeout=600).stdout)
    compared = subprocess.run(
        [_exe('quad_msgs_tools', 'compare'), str(bag), '--out', str(tmp_path / 'cmp')],
        capture_output=True, text=True, env=_env(88), timeout=600)
    assert compared.returncode == 0, compared.stderr[-3000:]
    run = json.loads((tmp_path / 'cmp' / 'metrics.json').read_text())['runs']['bound3d']
    assert (run['model'], run['gait']) == ('quad3d_held', 'bound')
    assert offline['distance_x_m'] > 0.5
    assert run['distance_x_m'] == pytest.approx(offline['distance_x_m'], rel=0.03)
    assert run['energy_J']['positive'] == pytest.approx(offline['energy_J']['positive'],
                                                        rel=0.03)
    assert abs(run['drift_y_m']) < 1e-4 and abs(run['heading_rad']) < 1e-4
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == '/odom']
        heights = [reader.deserialize(raw, c.msgtype).pose.pose.position.z
                   for c, _, raw in reader.messages(connections=connections)]
    assert 0.68 < min(heights) and max(heights) < 0.71
