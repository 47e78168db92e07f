"""
``bringup`` end to end (simulator, gait node, recorder as processes) against the offline runner.

A 10 s trot through the node graph, in real time and in lockstep, travels what the offline
runner (``simulate --json``) travels, and bringup prints the offline runner's JSON fields; every
model/gait pair runs; bad input is one line.
"""

import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (  # noqa: E402,I100
    bag_state_stamps, child_pids, executable, mcap_message_counts, ros_env, STATE_TOPICS)

pytestmark = [pytest.mark.dds, pytest.mark.slow]


def bringup(tmp_path, domain, *args, timeout=240):
    return subprocess.run(executable('quad_bg_sim', 'bringup') + list(args),
                          env=ros_env(domain), capture_output=True, text=True, timeout=timeout,
                          cwd=tmp_path)


@pytest.fixture(scope='module')
def offline_trot():
    result = subprocess.run(executable('quad_bg_sim', 'simulate') + [
        '--model', 'quad', '--gait', 'trot', '--duration', '10', '--json', '--quiet'],
        env=ros_env(75), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


# The real-time run is at the mercy of scheduler stalls of the shared machine (a stall of the
# gait node's answers costs distance): two more tries.
@pytest.mark.flaky(reruns=2, reruns_delay=2)
@pytest.mark.parametrize('rtf', [1.0, 0.0], ids=['real_time', 'lockstep'])
def test_ten_seconds_of_trot_travel_as_far_as_offline(tmp_path, offline_trot, rtf):
    result = bringup(tmp_path, 75, '--model', 'quad', '--gait', 'trot', '--duration', '10',
                     '--rtf', str(rtf), '--out', str(tmp_path / 'out'))
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads(result.stdout)
    assert set(offline_trot) <= set(metrics)
    assert (metrics['model'], metrics['gait']) == ('quad', 'trot')
    assert metrics['duration_s'] == pytest.approx(10.0)
    assert metrics['distance_x_m'] == pytest.approx(offline_trot['distance_x_m'], rel=0.03)
    assert abs(metrics['drift_y_m']) < 0.01
    for joint, rms in metrics['tracking_rms_rad'].items():
        assert rms < 2 * offline_trot['tracking_rms_rad'][joint] + 0.005, joint
    report = metrics['sim_node']
    if rtf == 0.0:
        # Lockstep: every state waits for its own answer.
        assert report['late_commands'] == 0 and report['commands_rejected']['stale'] == 0
    else:
        # Paced by the wall clock: never ahead of it (a loaded machine only makes it slower;
        # the achieved factor is a benchmark figure, bench/realtime.py).
        assert 0.0 < report['achieved_rtf'] <= 1.02
    for name in ('joint_angles', 'body_x', 'path'):
        assert pathlib.Path(metrics['files'][name]).stat().st_size > 10_000
    assert (tmp_path / 'out' / 'metrics.json').is_file()


PAIRS = [('leg', 'swing'), ('biped_single', 'walk'), ('biped', 'walk'), ('quad', 'trot'),
         ('quad', 'pace'), ('quad', 'bound'), ('quad', 'amble'), ('quad3d_held', 'trot'),
         ('quad3d_held', 'bound'), ('quad3d', 'pace')]


@pytest.mark.parametrize('model, gait', PAIRS)
def test_every_model_and_gait_runs_through_the_graph(tmp_path, model, gait):
    result = bringup(tmp_path, 76, '--model', model, '--gait', gait, '--duration', '1',
                     '--rtf', '0', '--out', str(tmp_path / 'out'))
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads(result.stdout)
    assert (metrics['model'], metrics['gait']) == (model, gait if model != 'leg' else None)
    assert metrics['duration_s'] == pytest.approx(1.0)
    assert metrics['power_balance_max_rel'] < 1e-6
    if model == 'quad3d':
        # It tips over within the second, legs striking the ground (docs/model.md section 9):
        # neither its tracking nor its distance says anything about the graph, only that it ran.
        assert all(math.isfinite(v) for v in metrics['tracking_rms_rad'].values())
        return
    assert max(metrics['tracking_rms_rad'].values()) < 0.05
    if model != 'leg':
        assert metrics['distance_x_m'] > 0.0


def test_bringup_records_a_bag_when_the_recorder_is_installed(tmp_path):
    bag = tmp_path / 'bags' / 'run'
    result = bringup(tmp_path, 77, '--model', 'leg', '--duration', '1', '--record', str(bag),
                     '--out', str(tmp_path / 'out'))
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads(result.stdout)
    from quad_bg_sim.cli.bringup import find_executable
    if find_executable('quad_msgs_tools', 'record', executable('quad_bg_sim', 'bringup')[-1]):
        assert metrics['files']['bag'] == str(bag)
        assert (bag / 'metadata.yaml').is_file()
    else:
        assert 'not recording: the record executable' in result.stderr
        assert 'bag' not in metrics['files']


@pytest.mark.parametrize('args, words', [
    (['--model', 'quad', '--gait', 'walk'], "gait 'walk' does not define leg 'front_left'"),
    (['--model', 'leg', '--gait', 'gallop'], "unknown gait 'gallop'"),
    (['--duration', '0'], '--duration must be a positive number'),
    (['--rtf', '-1'], '--rtf must be 0 (lockstep) or positive'),
    (['--set', 'mu_f'], "--set 'mu_f': expected NAME=NUMBER"),
    (['--record', '.'], '--record .: already exists'),
    (['--record', ''], "--record '': give a bag directory"),
    (['--record', 'a_file/bag'], '--record a_file/bag: '),
    (['--out', 'a_file/out'], '--out a_file/out: '),
])
def test_bad_input_is_one_line(tmp_path, args, words):
    (tmp_path / 'a_file').write_text('not a directory')
    result = bringup(tmp_path, 78, *args, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [f'bringup: error: {lines[0][len("bringup: error: "):]}']
    assert words in lines[0] and 'Traceback' not in result.stderr


def test_ctrl_c_stops_the_run_cleanly_and_prints_what_ran(tmp_path):
    out = tmp_path / 'out'
    proc = subprocess.Popen(executable('quad_bg_sim', 'bringup') + [
        '--model', 'leg', '--duration', '60', '--out', str(out)], env=ros_env(77),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    end = time.monotonic() + 60
    while not any('clock running' in line for line in lines):
        assert time.monotonic() < end and proc.poll() is None, ''.join(lines)
        time.sleep(0.1)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    stdout = proc.stdout.read()
    proc.wait(30)
    reader.join(5)
    assert proc.returncode == 130, ''.join(lines)
    metrics = json.loads(stdout)
    # Cut short, after some simulated time (how much in 1.5 wall seconds is the machine's).
    assert 0.0 < metrics['duration_s'] < 60.0
    assert (out / 'joint_angles.png').is_file()
    # No child is left behind: none still has this run's output directory on its command line.
    left = subprocess.run(['pgrep', '-f', str(out)], capture_output=True, text=True)
    assert left.stdout.strip() == '', left.stdout


PERIOD_NS = 2_000_000   # bringup's default rate, 500 Hz


def _consecutive(stamps: list[int]) -> bool:
    # In arrival order: the first state repeated while the simulator waits, then one period
    # (to within the float sum's nanoseconds) from each state to the next, to the end.
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    first = next((i for i, d in enumerate(steps) if d), len(steps))
    return stamps[0] == 0 and all(abs(d - PERIOD_NS) < 1000 for d in steps[first:])


@pytest.mark.parametrize('rtf', [0.0, 1.0], ids=['lockstep', 'real_time'])
def test_the_bag_holds_every_state_the_simulator_published(tmp_path, rtf):
    bag, duration = tmp_path / 'bag', 3.0
    result = bringup(tmp_path, 74, '--model', 'quad', '--gait', 'trot', '--duration',
                     str(duration), '--rtf', str(rtf), '--record', str(bag),
                     '--out', str(tmp_path / 'out'))
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads(result.stdout)
    assert metrics['bag_loss'] == {}
    published = metrics['sim_node']['published']
    assert metrics['sim_node']['acked'] is True
    stamps, counts = bag_state_stamps(bag), mcap_message_counts(bag)
    for topic in STATE_TOPICS:
        assert _consecutive(stamps[topic]), topic
        distinct = sorted(set(stamps[topic]))
        assert len(distinct) == published[topic]['states'] == round(duration / 2e-3) + 1
        assert distinct[-1] == published[topic]['last_stamp_ns']
        assert abs(distinct[-1] - duration * 1e9) < PERIOD_NS / 2, topic
        assert counts[topic] == len(stamps[topic]), topic    # the two readers agree


def _sim_time(probe) -> float:
    received = probe.received['/clock']
    return received[-1][1].clock.sec + received[-1][1].clock.nanosec * 1e-9 if received else 0.0


def test_a_recorder_stalled_beyond_the_history_loses_states_and_bringup_says_which(tmp_path):
    # SIGSTOP the recorder for longer than the simulator's history (in simulated time, which a
    # probe follows on /clock): DDS cannot keep what was not acknowledged, the bag has a hole,
    # and bringup must say exactly where.
    from rosgraph_msgs.msg import Clock

    from nodes_support import Probe
    from quad_bg_sim.nodes.sim_node import STATE_HISTORY_S
    bag, domain = tmp_path / 'bag', 73
    proc = subprocess.Popen(executable('quad_bg_sim', 'bringup') + [
        '--model', 'quad', '--gait', 'trot', '--duration', str(2 * STATE_HISTORY_S + 8),
        '--rtf', '1', '--record', str(bag), '--out', str(tmp_path / 'out')],
        env=ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=tmp_path)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    probe = Probe(domain, {'/clock': Clock})
    try:
        end = time.monotonic() + 120
        while _sim_time(probe) < 1.0:
            assert time.monotonic() < end and proc.poll() is None, ''.join(lines)
            time.sleep(0.1)
        recorder = child_pids(proc.pid)['record']
        os.kill(recorder, signal.SIGSTOP)
        stopped = _sim_time(probe)
        try:
            while _sim_time(probe) < stopped + 2 * STATE_HISTORY_S + 1:
                assert time.monotonic() < end + 120 and proc.poll() is None, ''.join(lines)
                time.sleep(0.1)
        finally:
            os.kill(recorder, signal.SIGCONT)
        stdout = proc.stdout.read()
        proc.wait(120)
    finally:
        probe.close()
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    text = ''.join(lines)
    assert proc.returncode == 1, text[-3000:]
    metrics = json.loads(stdout)
    loss = metrics['bag_loss']
    stamps = bag_state_stamps(bag)
    for topic in STATE_TOPICS:
        entry = loss[topic]
        distinct = sorted(set(stamps[topic]))
        published = metrics['sim_node']['published'][topic]['states']
        assert entry['published'] == published and entry['recorded'] == len(distinct)
        assert entry['missing'] == published - len(distinct) > 0
        # The ranges reported are the holes of the bag, state for state.
        holes = [[(a + PERIOD_NS) / 1e9, (b - PERIOD_NS) / 1e9, round((b - a) / PERIOD_NS) - 1]
                 for a, b in zip(distinct, distinct[1:]) if b - a > 1.5 * PERIOD_NS]
        assert sum(h[2] for h in holes) == entry['missing']
        assert entry['ranges'] == [pytest.approx(h, abs=1e-5) for h in holes], topic
        assert f'lacks {entry["missing"]} of {published} states of {topic}: ' in text
