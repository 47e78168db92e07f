"""
SIGKILL the recorder in the middle of a 500 Hz run, then repair it.

Nothing older than one second before the kill is lost, and the repaired bag reads in time
order (with rosbags too). In a recorded bringup run at 500 Hz, kill -9 of the recorder, the
simulator or the gait node: bringup names the dead node, and the bag (repaired, when the
recorder died) holds the states up to within 0.5 s of the kill, gap-free, read by rosbags
and by mcap.
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bag_talker import (  # noqa: E402,I100
    ros_env, run_tool, talker_command, tool, TOPICS, wait_for_line)

pytestmark = [pytest.mark.dds, pytest.mark.slow]
DOMAIN = 61


def test_sigkill_then_repair_keeps_all_but_the_last_second(tmp_path):
    from quad_msgs_tools.reader import BagReader
    from quad_msgs_tools.ros_adapters import message_class
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores

    env = ros_env(DOMAIN)
    bag = tmp_path / 'crash'
    report = tmp_path / 'talker.json'
    recorder = subprocess.Popen(tool('record', '-o', bag, '--topics', *TOPICS), env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    talker = subprocess.Popen(talker_command(report, 60, wait_subscribers=1), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_for_line(talker, 'talker: publishing', 30)
        time.sleep(2.5)
        kill_ns = time.time_ns()
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        talker.send_signal(signal.SIGTERM)
        talker.communicate(timeout=30)
    sent = json.loads(report.read_text())['topics']

    # The killed recorder left no metadata.yaml and an unfinished file: info says what to do.
    info = run_tool('info', bag, env=env)
    assert info.returncode == 2 and 'Traceback' not in info.stderr
    assert info.stderr.count('\n') == 1 and f'run: repair {bag}' in info.stderr

    repair = run_tool('repair', bag, env=env)
    assert repair.returncode == 0, repair.stderr
    assert 'originals kept in' in repair.stdout

    reader = BagReader(bag)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for topic in TOPICS:
        cls = message_class(reader.topics[topic])
        msgs = list(reader.messages(topics=[topic]))
        seqs = [int(deserialize_message(m.data, cls).header.frame_id) for m in msgs]
        assert seqs == list(range(len(seqs)))        # a gap-free prefix, in order
        required = sum(1 for t in sent[topic]['send_times_ns'] if t < kill_ns - 1_000_000_000)
        assert len(seqs) >= required > 500, (topic, len(seqs), required)
        lost_s = (kill_ns - sent[topic]['send_times_ns'][len(seqs)]) / 1e9 \
            if len(seqs) < sent[topic]['count'] else 0.0
        print(f'{topic}: kept {len(seqs)} messages; lost those sent in the last '
              f'{lost_s:.3f} s before the kill')
    with Reader(bag) as r:
        times = []
        for connection, timestamp, raw in r.messages():
            typestore.deserialize_cdr(raw, connection.msgtype)
            times.append(timestamp)
    assert times == sorted(times) and len(times) == reader.metadata.message_count


@pytest.mark.parametrize('victim, label', [
    ('record', 'the recorder (quad_msgs_tools record)'),
    ('sim', 'the simulator (quad_bg_sim sim)'),
    ('trot', 'the gait node (quad_gait trot)')], ids=['recorder', 'simulator', 'gait_node'])
def test_kill_9_in_a_recorded_run_is_named_and_the_bag_keeps_all_but_half_a_second(
        tmp_path, victim, label):
    from mcap.reader import make_reader
    from rosgraph_msgs.msg import Clock

    import nodes_support as ns

    domain, bag = 62, tmp_path / 'bag'
    proc = subprocess.Popen(ns.executable('quad_bg_sim', 'bringup') + [
        '--model', 'quad', '--gait', 'trot', '--duration', '60', '--rtf', '1', '--rate', '500',
        '--record', str(bag), '--out', str(tmp_path / 'out')], env=ns.ros_env(domain),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    # The kill time in simulated time: the last /clock a probe received before the kill (the
    # probe's own lag only makes the bound below more lenient).
    probe = ns.Probe(domain, {'/clock': Clock})

    def sim_time() -> float:
        received = probe.received['/clock']
        return (received[-1][1].clock.sec + received[-1][1].clock.nanosec * 1e-9
                if received else 0.0)

    try:
        end = time.monotonic() + 120
        while sim_time() < 3.0:
            assert time.monotonic() < end and proc.poll() is None, ''.join(lines)
            time.sleep(0.05)
        pid = ns.child_pids(proc.pid)[victim]
        killed_at = sim_time()
        os.kill(pid, signal.SIGKILL)
        proc.stdout.read()
        proc.wait(120)
    finally:
        probe.close()
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    text = ''.join(lines)
    assert proc.returncode == 2, text[-3000:]
    errors = [line for line in text.splitlines() if line.startswith('bringup: error: ')]
    assert len(errors) == 1 and errors[0].startswith(f'bringup: error: {label} died (SIGKILL) '
                                                     'at wall '), text[-3000:]
    assert 'Traceback' not in text
    if victim == 'record':
        assert errors[0].endswith(f'the bag is left as it was: run: repair {bag}')
        repair = run_tool('repair', bag, env=ns.ros_env(domain))
        assert repair.returncode == 0, repair.stderr
    stamps = ns.bag_state_stamps(bag)
    counts = ns.mcap_message_counts(bag)
    for path in bag.glob('*.mcap'):
        with open(path, 'rb') as f:
            summary = make_reader(f).get_summary()
        assert summary is not None and summary.chunk_indexes, path    # indexed
    for topic in ns.STATE_TOPICS:
        distinct = sorted(set(stamps[topic]))
        steps = [b - a for a, b in zip(distinct, distinct[1:])]
        assert distinct[0] == 0 and max(steps) < 3_000_000, topic    # gap-free from t = 0
        assert distinct[-1] >= (killed_at - 0.5) * 1e9, (topic, distinct[-1], killed_at)
        assert counts[topic] == len(stamps[topic]), topic
        print(f'{victim} killed at t = {killed_at:.3f} s: {topic} ends at '
              f'{distinct[-1] * 1e-9:.3f} s')
