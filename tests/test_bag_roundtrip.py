"""
Record a 500 Hz talker over DDS, read the bag three ways, replay it and time the replay.

The readers are ours, rosbags (rosbag2 directory reader, Jazzy typestore) and mcap with
mcap_ros2's decoder; the replay goes to a listener process that logs DDS receive times.
"""

import base64
import json
import os
import pathlib
import re
import signal
import subprocess
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
import yaml

# pytest runs in importlib mode: the shared helper module is found next to this file.
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bag_talker import (  # noqa: E402,I100
    BUILDERS, listener_command, ROBOT_DESCRIPTION, ros_env, run_tool, talker_command,
    tool, TOPICS, wait_for_line)

pytestmark = [pytest.mark.dds, pytest.mark.slow]

# The lead scales this up (e.g. BAG_ROUNDTRIP_SECONDS=10) for the long run.
DURATION_S = float(os.environ.get('BAG_ROUNDTRIP_SECONDS', '2'))
RECORD_DOMAIN, REPLAY_DOMAIN = 60, 62
SHARE = pathlib.Path(sys.prefix) / 'share'


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """Record the talker (stopped with SIGTERM); return bag, talker report, recorder output."""
    work = tmp_path_factory.mktemp('roundtrip')
    env = ros_env(RECORD_DOMAIN)
    bag = work / 'run'
    recorder = subprocess.Popen(tool('record', '-o', bag), env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    try:
        talker = subprocess.run(
            talker_command(work / 'talker.json', DURATION_S, latched=True, wait_subscribers=1),
            env=env, capture_output=True, text=True, timeout=60 + DURATION_S)
        assert talker.returncode == 0, talker.stdout + talker.stderr
    finally:
        recorder.send_signal(signal.SIGTERM)
        out, err = recorder.communicate(timeout=60)
    return {'bag': bag, 'talker': json.loads((work / 'talker.json').read_text()),
            'out': out, 'err': err, 'code': recorder.returncode, 'work': work}


def message_type(type_name):
    from quad_msgs_tools.ros_adapters import message_class
    return message_class(type_name)


def test_sigterm_closes_the_bag_and_reports_per_topic_counts(recorded):
    assert recorded['code'] == 0, recorded['err']
    assert sorted(os.listdir(recorded['bag'])) == ['metadata.yaml', 'run_0.mcap']
    for topic in TOPICS:
        count = recorded['talker']['topics'][topic]['count']
        assert count >= 500 * DURATION_S * 0.95
        assert re.search(rf'{topic} \[[^\]]+\]: {count} messages$', recorded['out'], re.M), \
            recorded['out']
    assert 'lost' not in recorded['out']


def test_every_message_sent_is_recorded_in_order_and_equal(recorded):
    from quad_msgs_tools.reader import BagReader
    from rclpy.serialization import deserialize_message
    reader = BagReader(recorded['bag'])
    for topic in TOPICS:
        cls = message_type(reader.topics[topic])
        msgs = list(reader.messages(topics=[topic]))
        assert len(msgs) == recorded['talker']['topics'][topic]['count']
        decoded = [deserialize_message(m.data, cls) for m in msgs]
        assert [int(d.header.frame_id) for d in decoded] == list(range(len(msgs)))
        for seq, d in enumerate(decoded):
            assert d == BUILDERS[topic](seq), (topic, seq)
        logs = [m.log_time for m in msgs]
        assert logs == sorted(logs)
        # Publish time is the talker's source time: never after the receive time.
        assert all(m.publish_time <= m.log_time for m in msgs)
        sent = recorded['talker']['topics'][topic]['send_times_ns']
        latency = np.array(logs) - np.array(sent)
        assert np.all(latency > -1e6) and np.median(latency) < 50e6


def test_rosbags_reads_and_deserializes_every_message(recorded):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    counts = {}
    with Reader(recorded['bag']) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for connection, _, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == '/joint_states':
                expected = BUILDERS['/joint_states'](int(msg.header.frame_id))
                assert list(msg.position) == list(expected.position)
                assert msg.name == expected.name
        assert reader.message_count == sum(counts.values())
    assert types['/odom'] == 'nav_msgs/msg/Odometry'
    assert types['/rosout'] == 'rcl_interfaces/msg/Log'
    for topic in TOPICS:
        assert counts[topic] == recorded['talker']['topics'][topic]['count']
    assert counts['/robot_description'] == 1


def test_mcap_ros2_decodes_every_message(recorded):
    frames = {t: [] for t in TOPICS}
    with open(recorded['bag'] / 'run_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2' and header.library.startswith('quad_msgs_tools')
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            if channel.topic in frames:
                frames[channel.topic].append(int(decoded.header.frame_id))
            if channel.topic == '/robot_description':
                assert decoded.data == ROBOT_DESCRIPTION
    for topic in TOPICS:
        assert frames[topic] == list(range(recorded['talker']['topics'][topic]['count']))


def rosbag2_schema_text(type_name: str) -> str:
    """rosbag2's rule, written from its description: .msg text, then each dependency once."""
    primitives = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                  'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'}
    seen = set()

    def load(name):
        package, *_, short = name.split('/')
        return (SHARE / package / 'msg' / f'{short}.msg').read_text()

    def deps(text, package):
        found = set()
        for line in text.split('\n'):
            words = line.split()
            if not words or words[0].startswith('#'):
                continue
            base = words[0].split('[')[0]
            if '<=' in base or base in primitives:   # bounded strings are strings
                continue
            found.add(base if '/' in base else f'{package}/{base}')
        return sorted(found)

    def expand(name):
        text = load(name)
        out = text
        for dep in deps(text, name.split('/')[0]):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + '=' * 80 + '\nMSG: ' + dep + '\n' + expand(dep)
        return out

    return expand(type_name)


def test_schemas_follow_rosbag2s_rule_and_channels_carry_qos_and_hash(recorded):
    with open(recorded['bag'] / 'run_0.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    assert {s.name for s in summary.schemas.values()} >= {
        'sensor_msgs/msg/JointState', 'nav_msgs/msg/Odometry', 'std_msgs/msg/String'}
    for schema in summary.schemas.values():
        assert schema.data.decode() == rosbag2_schema_text(schema.name), schema.name
    for channel in summary.channels.values():
        type_name = summary.schemas[channel.schema_id].name
        package, _, short = type_name.split('/')
        description = json.loads((SHARE / package / 'msg' / f'{short}.json').read_text())
        assert channel.metadata['topic_type_hash'] == description['type_hashes'][0][
            'hash_string']
        profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert profiles and profiles[0]['reliability'] == 'reliable'


def test_metadata_yaml_has_every_rosbag2_v9_field(recorded):
    data = yaml.safe_load((recorded['bag'] / 'metadata.yaml').read_text())
    info = data['rosbag2_bagfile_information']
    assert set(info) == {'version', 'storage_identifier', 'duration', 'starting_time',
                         'message_count', 'topics_with_message_count', 'compression_format',
                         'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                         'ros_distro'}
    assert (info['version'], info['storage_identifier'], info['ros_distro']) == (
        9, 'mcap', 'jazzy')
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['files'][0]['message_count'] == info['message_count']
    assert info['duration']['nanoseconds'] > DURATION_S * 0.9e9
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    for entry in topics.values():
        assert set(entry['topic_metadata']) == {'name', 'type', 'serialization_format',
                                                'offered_qos_profiles', 'type_description_hash'}
        assert entry['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    latched = topics['/robot_description']['topic_metadata']['offered_qos_profiles']
    assert [p['durability'] for p in latched] == ['transient_local']
    assert sum(t['message_count'] for t in topics.values()) == info['message_count']
    # The copy inside the MCAP file says the same.
    with open(recorded['bag'] / 'run_0.mcap', 'rb') as f:
        [record] = [m for m in make_reader(f).iter_metadata() if m.name == 'rosbag2']
    assert yaml.safe_load(record.metadata['serialized_metadata']) == info


def test_info_cli_lists_the_bag(recorded):
    result = run_tool('info', recorded['bag'])
    assert result.returncode == 0, result.stderr
    count = recorded['talker']['topics']['/odom']['count']
    assert f'Topic: /odom | Type: nav_msgs/msg/Odometry | Count: {count} |' in result.stdout


def test_replay_delivers_every_message_bytes_identical_on_time(recorded):
    from quad_msgs_tools.reader import BagReader
    reader = BagReader(recorded['bag'])
    replayed = [*TOPICS, '/robot_description']
    expected = {t: list(reader.messages(topics=[t])) for t in replayed}
    total = sum(map(len, expected.values()))
    env = ros_env(REPLAY_DOMAIN)
    report = recorded['work'] / 'listener.json'
    listener = subprocess.Popen(listener_command(report, total, 30 + DURATION_S), env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_for_line(listener, 'listener: ready', 30)
        play = subprocess.run(tool('play', recorded['bag'], '--topics', *replayed,
                                   '--wait-for-subscribers', '30', '--delay', '0.2'),
                              env=env, capture_output=True, text=True, timeout=60 + DURATION_S)
        assert play.returncode == 0, play.stderr
        assert f'published {total} messages' in play.stdout
        listener.wait(timeout=30)
    finally:
        if listener.poll() is None:
            listener.send_signal(signal.SIGTERM)
            listener.wait(timeout=10)
    received = json.loads(report.read_text())['received']
    by_topic = {t: [] for t in [*replayed, '/clock']}
    for topic, recv_ns, data in received:
        by_topic[topic].append((recv_ns, base64.b64decode(data)))
    pairs = []
    for topic in replayed:
        assert [d for _, d in by_topic[topic]] == [m.data for m in expected[topic]], topic
        if topic in TOPICS:
            pairs += [(m.log_time, r) for m, (r, _) in zip(expected[topic], by_topic[topic])]
    pairs.sort()
    log = np.array([p[0] for p in pairs], dtype=np.int64)
    recv = np.array([p[1] for p in pairs], dtype=np.int64)
    interval_error = np.abs(np.diff(recv) - np.diff(log)) / 1e6
    offset = (recv - log) - np.median(recv - log)
    p99, worst = np.percentile(interval_error, 99), interval_error.max()
    print(f'replay timing: inter-message error p99 {p99:.3f} ms, max {worst:.3f} ms; '
          f'offset from recorded timeline p99 {np.percentile(np.abs(offset), 99) / 1e6:.3f} ms')
    # Pacing, not speed (the machine is shared: a loaded one only delivers later): play keeps the
    # recorded timeline and never runs ahead of it; the first message may itself be late (up to
    # 0.25 s here), a player that ignored the timeline would deliver the run in a fraction of it.
    span_log, span_recv = log[-1] - log[0], recv[-1] - recv[0]
    assert span_recv >= span_log - 250_000_000, (span_recv, span_log)

    # /clock carries recorded time, about 100 times per second, never going backwards.
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    clock = [deserialize_message(d, Clock).clock for _, d in by_topic['/clock']]
    stamps = [c.sec * 10**9 + c.nanosec for c in clock]
    meta = reader.metadata
    assert stamps == sorted(stamps)
    assert meta.starting_time_ns <= stamps[0] and stamps[-1] <= meta.starting_time_ns + \
        meta.duration_ns
    assert len(stamps) >= 0.9 * 100 * meta.duration_ns / 1e9
