"""Repair: every cut of a file keeps exactly the complete chunks before it, re-indexed."""

import os
import pathlib
import shutil
import struct
import sys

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

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bagfactory import cdr_string, ManualClock  # noqa: E402,I100


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def write_unfinished(bag, n=24, per_chunk=4, compression='none', topics=('/a', '/b')):
    """
    Write a bag whose recorder 'dies': n messages, a chunk every per_chunk, never closed.

    :return: (file path, [(log_time, topic, payload)] of messages in closed chunks).
    """
    clock = ManualClock()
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
    clock = ManualClock()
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


def test_a_corrupt_chunk_of_an_unfinished_file_costs_only_that_chunk(tmp_path):
    bag = tmp_path / 'crc'
    path, durable = write_unfinished(bag, n=12, per_chunk=4)
    data = bytearray(path.read_bytes())
    # Flip a byte inside the last message of the second chunk: its CRC no longer matches.
    needle = cdr_string('m7')
    at = bytes(data).index(needle)
    data[at + len(needle) - 2] ^= 0xFF
    path.write_bytes(bytes(data))
    damaged = salvage_file(path)
    assert [m.data for m in damaged.messages] == [d for _, _, d in durable[:4] + durable[8:]]
    assert damaged.chunks == 2 and len(damaged.dropped) == 1
    assert 'CRC mismatch' in damaged.dropped[0][2]
    assert damaged.dropped[0][0] < at < damaged.dropped[0][1]


def write_finished(bag, n=60, per_chunk=5, compression='none', topics=('/a', '/b')):
    """
    Write a closed bag with a chunk every per_chunk messages.

    :return: (file path, [[(log_time, topic, payload)] of each chunk]).
    """
    clock = ManualClock()
    chunks, pending = [], []
    with BagWriter(bag, fsync=False, chunk_interval_s=1.0, clock=clock,
                   compression=compression) as w:
        for t in topics:
            w.add_topic(TopicMetadata(t, 'std_msgs/msg/String'))
        for i in range(n):
            topic = topics[i % len(topics)]
            rec = (1_000 + 7 * i, topic, cdr_string(f'message {i} ' + 'x' * (i % 13)))
            w.write(topic, rec[2], rec[0], rec[0] - 1)
            pending.append(rec)
            if (i + 1) % per_chunk == 0:
                clock.now += 1.0
                w.tick()
                chunks.append(pending)
                pending = []
    assert not pending
    return w.file_paths[-1], chunks


def chunk_spans(path):
    """Return (start, end) of every chunk record, from the mcap package's chunk indexes."""
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    return [(ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length)
            for ci in sorted(indexes, key=lambda ci: ci.chunk_start_offset)]


def read_independently(bag):
    """Return [(log_time, topic, payload)] read by rosbags, after checking mcap agrees."""
    from mcap.reader import make_reader
    with Reader(bag) as r:
        got = [(t, c.topic, raw) for c, t, raw in r.messages()]
        for c, _, raw in r.messages():
            TYPESTORE.deserialize_cdr(raw, c.msgtype)
    meta = read_metadata_file(bag)
    other = []
    for rel in meta.relative_file_paths:
        with open(bag / rel, 'rb') as f:
            reader = make_reader(f)
            assert reader.get_summary().chunk_indexes          # indexed
            other += [(m.log_time, c.topic, m.data)
                      for _, c, m in reader.iter_messages(log_time_order=True)]
    assert sorted(other) == sorted(got)
    assert meta.message_count == len(got)
    return got


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
@pytest.mark.parametrize('where', ['payload', 'length'])
def test_repair_keeps_every_chunk_but_the_corrupt_one(tmp_path, compression, where):
    src = tmp_path / 'src'
    path, chunks = write_finished(src, compression=compression)
    spans = chunk_spans(path)
    assert len(spans) == len(chunks) == 12
    original = path.read_bytes()
    for k in (0, 5, len(spans) - 1):
        start, end = spans[k]
        data = bytearray(original)
        # A bit of the compressed records, or of the record's own length field.
        at = end - 3 if where == 'payload' else start + 3
        data[at] ^= 0x10
        path.write_bytes(bytes(data))
        out = tmp_path / f'fixed_{k}'
        report = repair_bag(src, output=out)
        expected = [m for i, c in enumerate(chunks) if i != k for m in c]
        assert read_independently(out) == expected
        [line] = report.warnings()
        assert f'kept {len(spans) - 1} chunks ({len(expected)} messages)' in line
        assert '1 chunks and 5 messages lost' in line
        # The dropped range: from the chunk to the next record that checks (the next chunk,
        # or for the last one the rosbag2 metadata record after it).
        [(a, b, why)] = salvage_file(path).dropped
        assert a == start and end <= b <= (spans[k + 1][0] if k + 1 < len(spans) else b)
        assert f'dropped {b - a} bytes in 1 range(s): {a}-{b} ({why})' in line
        assert ('CRC' in why or 'decompress' in why) if where == 'payload' else True
    path.write_bytes(original)


def test_ten_random_bit_flips_cost_only_the_chunks_they_hit(tmp_path):
    import random
    src = tmp_path / 'src'
    path, chunks = write_finished(src, n=400, per_chunk=8, compression='zstd')
    spans = chunk_spans(path)
    original = path.read_bytes()
    header_end = 8 + 9 + 4 + len('ros2') + 4 + len(LIBRARY)
    rng = random.Random(20261216)
    for trial in range(3):
        flips = sorted(rng.randrange(header_end, len(original)) for _ in range(10))
        data = bytearray(original)
        for at in flips:
            data[at] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(data))
        out = tmp_path / f'fixed_{trial}'
        repair_bag(src, output=out)
        got = read_independently(out)
        intact = [m for (a, b), c in zip(spans, chunks) if not any(a <= f < b for f in flips)
                  for m in c]
        everything = [m for c in chunks for m in c]
        assert set(intact) <= set(got) <= set(everything)
        assert len(got) == len(set(got))
        assert len(intact) >= 8 * (len(chunks) - 10)


def test_lost_channel_record_is_taken_from_the_summary(tmp_path):
    src = tmp_path / 'src'
    path, chunks = write_finished(src, n=20, per_chunk=5)
    data = bytearray(path.read_bytes())
    at = bytes(data).index(b'/b')        # the data section's channel record of /b comes first
    data[at - 4] ^= 0x01                 # its topic's length: the record no longer adds up
    path.write_bytes(bytes(data))
    s = salvage_file(path)
    assert sorted(c.topic for c in s.channels.values()) == ['/a', '/b']
    assert any('channel 2 taken from the summary' in r for r in s.recovered)
    report = repair_bag(src, output=tmp_path / 'out')
    assert read_independently(tmp_path / 'out') == [m for c in chunks for m in c]
    assert 'taken from the summary' in report.warnings()[0]


def test_lost_channel_record_without_summary_is_reported(tmp_path):
    src = tmp_path / 'src'
    path, durable = write_unfinished(src, n=12, per_chunk=4)
    data = bytearray(path.read_bytes())
    at = bytes(data).index(b'/b')
    data[at - 4] ^= 0x01
    path.write_bytes(bytes(data))
    report = repair_bag(src, output=tmp_path / 'out')
    assert read_independently(tmp_path / 'out') == [m for m in durable if m[1] == '/a']
    [line] = report.warnings()
    assert '6 messages of channel 2 not kept: its channel record was lost' in line


def test_lost_schema_is_taken_from_another_file_of_the_bag(tmp_path):
    bag = tmp_path / 'split'
    with BagWriter(bag, fsync=False, max_file_duration_ns=50) as w:
        w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
        for t in range(0, 100, 10):
            w.write('/a', cdr_string(str(t)), t)
    second = bag / 'split_1.mcap'
    data = bytearray(second.read_bytes())
    at = bytes(data).index(b'std_msgs/msg/String')   # the data section's schema record
    data[at - 4] ^= 0x02                             # its name's length: it no longer adds up
    data[-8 - 1] ^= 0x01                             # and the summary's CRC fails
    second.write_bytes(bytes(data))
    s = salvage_file(second)
    assert not s.schemas and 'summary CRC mismatch: summary not used' in s.recovered
    report = repair_bag(bag, output=tmp_path / 'out')
    assert [t for t, _, _ in read_independently(tmp_path / 'out')] == list(range(0, 100, 10))
    assert 'schema of /a taken from split_0.mcap' in report.warnings()[0]


def two_recordings(tmp_path):
    folder = tmp_path / 'mixed'
    a, _ = write_unfinished(tmp_path / 'one', n=8, per_chunk=4)
    b, _ = write_unfinished(tmp_path / 'two', n=12, per_chunk=4)
    folder.mkdir()
    shutil.copy(a, folder / 'first.mcap')
    shutil.copy(b, folder / 'second.mcap')
    return folder


def test_two_unrelated_files_without_metadata_are_not_merged(tmp_path):
    folder = two_recordings(tmp_path)
    with pytest.raises(BagError, match=r'2 .mcap files \(first.mcap, second.mcap\) and no '
                       r"metadata.yaml naming them as one bag's split files"):
        repair_bag(folder)
    assert sorted(os.listdir(folder)) == ['first.mcap', 'second.mcap']
    # One of them, named, into a new bag; in place it would leave a mixed folder.
    with pytest.raises(BagError, match='repair it into a new bag'):
        repair_bag(folder / 'second.mcap')
    report = repair_bag(folder / 'second.mcap', output=tmp_path / 'out')
    assert report.metadata.relative_file_paths == ('second.mcap',)
    assert len(read_independently(tmp_path / 'out')) == 12
    assert sorted(os.listdir(folder)) == ['first.mcap', 'second.mcap']


def test_a_file_the_metadata_does_not_list_is_not_merged(tmp_path):
    bag = tmp_path / 'run'
    write_finished(bag, n=10, per_chunk=5)
    a, _ = write_unfinished(tmp_path / 'other', n=4, per_chunk=4)
    shutil.copy(a, bag / 'stray.mcap')
    with pytest.raises(BagError, match='stray.mcap not part of the bag metadata.yaml'):
        repair_bag(bag, output=tmp_path / 'out')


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
