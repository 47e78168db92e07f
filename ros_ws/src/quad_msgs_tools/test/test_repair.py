"""Repair: every cut of a file keeps exactly the complete chunks before it, re-indexed."""

import os
import shutil
import struct

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from quad_msgs_tools.errors import BagError, BagExistsError, NotAnMcapError, ProfileError, \
    TruncatedHeaderError
from quad_msgs_tools.metadata import read_metadata_file, TopicMetadata
from quad_msgs_tools.qos import QosProfile
from quad_msgs_tools.reader import BagReader
from quad_msgs_tools.repair import repair_bag, salvage_file
from quad_msgs_tools.writer import BagWriter, LIBRARY


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def cdr_string(text: str) -> bytes:
    data = text.encode() + b'\0'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(data)) + data


class Clock:
    """A manual monotonic clock, so chunks close exactly where a test wants them to."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def write_unfinished(bag, n=24, per_chunk=4, compression='none', topics=('/a', '/b')):
    """
    Write a bag whose recorder 'dies': n messages, a chunk every per_chunk, never closed.

    :return: (file path, [(log_time, topic, payload)] of messages in closed chunks).
    """
    clock = Clock()
    w = BagWriter(bag, fsync=False, chunk_interval_s=1.0, clock=clock, compression=compression)
    for t in topics:
        w.add_topic(TopicMetadata(t, 'std_msgs/msg/String', offered_qos_profiles=(
            QosProfile(durability='transient_local' if t == '/b' else 'volatile'),)))
    durable = []
    pending = []
    for i in range(n):
        topic = topics[i % len(topics)]
        rec = (1_000 + 7 * i, topic, cdr_string(f'm{i}'))
        w.write(topic, rec[2], rec[0], rec[0] - 1)
        pending.append(rec)
        if (i + 1) % per_chunk == 0:
            clock.now += 1.0
            w.tick()
            durable += pending
            pending = []
    # Simulate SIGKILL: drop the writer without close; the open chunk is lost.
    path = w.file_paths[-1]
    w._stream.close()
    return path, durable


def test_salvage_of_an_unfinished_file(tmp_path):
    path, durable = write_unfinished(tmp_path / 'bag', n=10, per_chunk=4)
    s = salvage_file(path)
    assert not s.complete and s.chunks == 2
    assert [(m.log_time, m.data) for m in s.messages] == [(t, d) for t, _, d in durable]
    assert sorted(c.topic for c in s.channels.values()) == ['/a', '/b']
    assert s.dropped_bytes == 0        # the open chunk never reached the file


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_every_cut_keeps_exactly_the_chunks_before_it(tmp_path, compression):
    src = tmp_path / 'src'
    path, _ = write_unfinished(src, n=12, per_chunk=3, compression=compression)
    data = path.read_bytes()
    # Where each chunk (with its message index) ends, and what it holds.
    full = salvage_file(path)
    boundaries = []
    header_end = 8 + 9 + 4 + len('ros2') + 4 + len(LIBRARY)
    probe = tmp_path / 'probe.mcap'
    for cut in range(len(data) + 1):
        probe.write_bytes(data[:cut])
        try:
            s = salvage_file(probe)
        except TruncatedHeaderError:
            assert cut < header_end       # only a cut inside magic + header
            continue
        boundaries.append(len(s.messages))
        assert [m.data for m in s.messages] == [m.data for m in full.messages][:len(s.messages)]
        assert s.good_bytes <= cut
    # Counts only grow, in steps of one chunk, and the whole file gives everything.
    assert boundaries == sorted(boundaries)
    assert set(boundaries) == {0, 3, 6, 9, 12}
    assert boundaries[-1] == len(full.messages) == 12


def test_repair_in_place_keeps_originals_and_reads_with_rosbags(tmp_path):
    bag = tmp_path / 'run'
    path, durable = write_unfinished(bag, n=21, per_chunk=5)
    with open(path, 'ab') as f:
        f.write(b'\x06' + struct.pack('<Q', 1000) + b'partial chunk')   # a torn write
    original = path.read_bytes()
    report = repair_bag(bag)
    assert (bag / 'unrepaired' / path.name).read_bytes() == original
    assert report.files[0].messages == 20 and report.files[0].dropped_bytes == 22
    meta = read_metadata_file(bag)
    assert meta.message_count == 20
    assert {t.topic_metadata.name: t.message_count for t in meta.topics_with_message_count} \
        == {'/a': 10, '/b': 10}
    b = meta.topic('/b').topic_metadata
    assert b.offered_qos_profiles[0].durability == 'transient_local'
    assert b.type_description_hash.startswith('RIHS01_')
    with Reader(bag) as r:
        got = [(t, c.topic, raw) for c, t, raw in r.messages()]
        for c, _, raw in r.messages():
            TYPESTORE.deserialize_cdr(raw, c.msgtype)
    assert got == durable
    assert 'repaired' in report.summary() and 'unrepaired' in report.summary()
    # The repaired file is a complete, indexed bag for our reader too.
    assert [m.log_time for m in BagReader(bag).messages()] == [t for t, _, _ in durable]


def test_second_in_place_repair_refuses_while_the_backup_exists(tmp_path):
    bag = tmp_path / 'run'
    write_unfinished(bag)
    repair_bag(bag)
    with pytest.raises(BagExistsError, match='unrepaired exists'):
        repair_bag(bag)


def test_repair_to_output_leaves_the_original_untouched(tmp_path):
    bag = tmp_path / 'run'
    path, durable = write_unfinished(bag, n=8, per_chunk=4)
    before = sorted(os.listdir(bag))
    report = repair_bag(bag, output=tmp_path / 'fixed', compression='lz4')
    assert sorted(os.listdir(bag)) == before
    assert report.backup_dir is None
    reader = BagReader(tmp_path / 'fixed')
    assert [m.data for m in reader.messages()] == [d for _, _, d in durable]
    assert reader.summaries[0].chunk_compressions == {'lz4'}
    with pytest.raises(BagExistsError):
        repair_bag(bag, output=tmp_path / 'fixed')


def test_repair_sorts_messages_into_log_time_order(tmp_path):
    bag = tmp_path / 'order'
    clock = Clock()
    w = BagWriter(bag, fsync=False, clock=clock)
    w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
    for t in (50, 10, 40, 20, 30):
        w.write('/a', cdr_string(str(t)), t)
    clock.now = 5
    w.tick()
    w._stream.close()
    repair_bag(bag)
    with Reader(bag) as r:
        assert [t for _, t, _ in r.messages()] == [10, 20, 30, 40, 50]


def test_repair_of_a_split_bag_skips_an_empty_newest_file(tmp_path):
    bag = tmp_path / 'split'
    with BagWriter(bag, fsync=False, max_file_duration_ns=50) as w:
        w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
        for t in range(0, 100, 10):
            w.write('/a', cdr_string(str(t)), t)
    os.unlink(bag / 'metadata.yaml')
    (bag / 'split_2.mcap').write_bytes(b'')     # killed right after opening the next file
    report = repair_bag(bag)
    assert [f.skipped for f in report.files] == [None, None, 'empty or cut inside its header']
    meta = read_metadata_file(bag)
    assert meta.relative_file_paths == ('split_0.mcap', 'split_1.mcap')
    with Reader(bag) as r:
        assert [t for _, t, _ in r.messages()] == list(range(0, 100, 10))


def test_repair_of_a_complete_bag_changes_nothing_it_reads(tmp_path):
    bag = tmp_path / 'ok'
    with BagWriter(bag, fsync=False, custom_data={'run': '7'}) as w:
        w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
        for t in range(5):
            w.write('/a', cdr_string(str(t)), t)
    before = [(m.log_time, m.data) for m in BagReader(bag).messages()]
    report = repair_bag(bag)
    assert report.files[0].stop_reason is None and report.files[0].dropped_bytes == 0
    assert [(m.log_time, m.data) for m in BagReader(bag).messages()] == before
    assert read_metadata_file(bag).custom_data == {'run': '7'}


def test_corrupt_chunk_stops_the_salvage_there(tmp_path):
    bag = tmp_path / 'crc'
    path, durable = write_unfinished(bag, n=12, per_chunk=4)
    data = bytearray(path.read_bytes())
    s = salvage_file(path)
    # Flip a byte inside the last message of the second chunk: its CRC no longer matches.
    needle = cdr_string('m7')
    at = bytes(data).index(needle)
    data[at + len(needle) - 2] ^= 0xFF
    path.write_bytes(bytes(data))
    damaged = salvage_file(path)
    assert len(damaged.messages) == 4 < len(s.messages)
    assert 'CRC' in damaged.stop_reason


@pytest.mark.parametrize('content, error, message', [
    (b'', TruncatedHeaderError, 'empty file'),
    (b'\x89MCAP0\r\n\x01\x20\x00', TruncatedHeaderError, 'truncated inside the MCAP header'),
    (bytes(range(256)) * 4, NotAnMcapError, 'bad magic'),
])
def test_unrepairable_files(tmp_path, content, error, message):
    bag = tmp_path / 'bad'
    bag.mkdir()
    (bag / 'bad_0.mcap').write_bytes(content)
    with pytest.raises(error, match=message):
        repair_bag(bag)
    assert not (bag / 'unrepaired').exists()


def test_wrong_profile_is_not_repaired(tmp_path):
    from mcap.writer import Writer
    bag = tmp_path / 'foreign'
    bag.mkdir()
    with open(bag / 'foreign_0.mcap', 'wb') as f:
        w = Writer(f)
        w.start(profile='ros1', library='test')
        w.finish()
    with pytest.raises(ProfileError, match="profile is 'ros1'"):
        repair_bag(bag)


def test_missing_inputs(tmp_path):
    with pytest.raises(BagError, match='no such file or directory'):
        repair_bag(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='no .mcap files'):
        repair_bag(tmp_path / 'empty')


def test_a_file_path_repairs_its_bag_directory(tmp_path):
    bag = tmp_path / 'run'
    path, durable = write_unfinished(bag, n=8, per_chunk=4)
    shutil.copy(path, tmp_path / 'copy.mcap')
    repair_bag(path)
    assert read_metadata_file(bag).message_count == len(durable)
