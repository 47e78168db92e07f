"""
SIGKILL the recorder in the middle of a 500 Hz run, then repair it.

Nothing older than one second before the kill is lost, and the repaired bag reads in time
order (with rosbags too).
"""

import json
import pathlib
import signal
import subprocess
import sys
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
