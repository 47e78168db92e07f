"""The MCAP writer: exact bytes, chunks on a timer, compression, splitting, write failures."""

import errno
import io
import pathlib
import struct
import sys
import zlib

from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import (
    Channel, Chunk, ChunkIndex, DataEnd, Header, Message, MessageIndex, Metadata,
    MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.stream_reader import StreamReader
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from quad_msgs_tools.errors import BagError, BagExistsError, BagWriteError, \
    UnknownMessageTypeError
from quad_msgs_tools.metadata import read_metadata_file, TopicMetadata
from quad_msgs_tools.msgdefs import MessageDefinition
from quad_msgs_tools.qos import QosProfile
from quad_msgs_tools.reader import BagReader
from quad_msgs_tools.writer import BagWriter, LIBRARY, McapFileWriter

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bagfactory import cdr_string, STRING_DEF  # noqa: E402,I100


MAGIC = b'\x89MCAP0\r\n'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def serialize(records) -> bytes:
    """Encode records with the mcap package's own serializer (the reference)."""
    builder = RecordBuilder()
    for r in records:
        r.write(builder)
    return builder.end()


def records_until_end(data: bytes) -> list:
    """Read records with mcap's stream reader up to where an unfinished file ends."""
    out = []
    try:
        for r in StreamReader(io.BytesIO(data)).records:
            out.append(r)
    except EndOfFile:
        pass
    return out


def message_bytes(channel_id, sequence, log_time, publish_time, data) -> bytes:
    return serialize([Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                              publish_time=publish_time, data=data)])


def test_tiny_bag_is_byte_identical_to_the_reference_layout():
    out = io.BytesIO()
    w = McapFileWriter(out, chunk_interval_s=None, fsync=False)
    meta = {'offered_qos_profiles': '', 'topic_type_hash': 'RIHS01_00'}
    assert w.add_schema('std_msgs/msg/String', 'ros2msg', STRING_DEF) == 1
    assert w.add_schema('std_msgs/msg/String', 'ros2msg', STRING_DEF) == 1
    assert w.add_channel('/chatter', 1, 'cdr', meta) == 1
    m1, m2, m3 = cdr_string('a'), cdr_string('bb'), cdr_string('ccc')
    w.add_message(1, 30, 25, m1)
    w.add_message(1, 10, 5, m2)        # earlier log time: the index is sorted by time
    w.flush_chunk()
    w.add_message(1, 40, 35, m3)
    w.add_metadata('rosbag2', {'serialized_metadata': 'version: 9\n'})
    w.finish()

    # The same file built from the specification with mcap's record classes.
    header = serialize([Header(profile='ros2', library=LIBRARY)])
    schema = Schema(id=1, name='std_msgs/msg/String', encoding='ros2msg', data=STRING_DEF)
    channel = Channel(id=1, schema_id=1, topic='/chatter', message_encoding='cdr',
                      metadata=meta)
    pos = len(MAGIC) + len(header)
    data = bytearray(serialize([schema, channel]))
    rec1, rec2 = message_bytes(1, 0, 30, 25, m1), message_bytes(1, 0, 10, 5, m2)
    chunk1_records = rec1 + rec2
    chunk1 = serialize([Chunk(compression='', data=chunk1_records, message_start_time=10,
                              message_end_time=30, uncompressed_crc=zlib.crc32(chunk1_records),
                              uncompressed_size=len(chunk1_records))])
    chunk1_at = pos + len(data)
    index1 = serialize([MessageIndex(channel_id=1, records=[(10, len(rec1)), (30, 0)])])
    data += chunk1 + index1
    rec3 = message_bytes(1, 0, 40, 35, m3)
    chunk2 = serialize([Chunk(compression='', data=rec3, message_start_time=40,
                              message_end_time=40, uncompressed_crc=zlib.crc32(rec3),
                              uncompressed_size=len(rec3))])
    chunk2_at = pos + len(data)
    index2 = serialize([MessageIndex(channel_id=1, records=[(40, 0)])])
    data += chunk2 + index2
    metadata = serialize([Metadata(name='rosbag2',
                                   metadata={'serialized_metadata': 'version: 9\n'})])
    metadata_at = pos + len(data)
    data += metadata + serialize([DataEnd(data_section_crc=0)])
    summary_start = pos + len(data)
    groups = [
        [schema], [channel],
        [Statistics(attachment_count=0, channel_count=1, channel_message_counts={1: 3},
                    chunk_count=2, message_count=3, message_end_time=40,
                    message_start_time=10, metadata_count=1, schema_count=1)],
        [ChunkIndex(chunk_length=len(chunk1), chunk_start_offset=chunk1_at, compression='',
                    compressed_size=len(chunk1_records), message_end_time=30,
                    message_index_length=len(index1),
                    message_index_offsets={1: chunk1_at + len(chunk1)},
                    message_start_time=10, uncompressed_size=len(chunk1_records)),
         ChunkIndex(chunk_length=len(chunk2), chunk_start_offset=chunk2_at, compression='',
                    compressed_size=len(rec3), message_end_time=40,
                    message_index_length=len(index2),
                    message_index_offsets={1: chunk2_at + len(chunk2)},
                    message_start_time=40, uncompressed_size=len(rec3))],
        [MetadataIndex(offset=metadata_at, length=len(metadata), name='rosbag2')],
    ]
    summary = bytearray()
    offsets = []
    for group in groups:
        start = summary_start + len(summary)
        summary += serialize(group)
        opcode = {Schema: 0x03, Channel: 0x04, Statistics: 0x0B, ChunkIndex: 0x08,
                  MetadataIndex: 0x0D}[type(group[0])]
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=start,
                                     group_length=summary_start + len(summary) - start))
    offsets_start = summary_start + len(summary)
    summary += serialize(offsets)
    footer_head = struct.pack('<BQQQ', 0x02, 20, summary_start, offsets_start)
    crc = zlib.crc32(footer_head, zlib.crc32(summary))
    expected = (MAGIC + header + bytes(data) + bytes(summary) + footer_head
                + struct.pack('<I', crc) + MAGIC)
    assert out.getvalue() == expected

    # mcap's validating reader agrees, CRCs included.
    records = list(StreamReader(io.BytesIO(out.getvalue()), validate_crcs=True,
                                emit_chunks=True).records)
    assert [type(r).__name__ for r in records][:8] == [
        'Header', 'Schema', 'Channel', 'Chunk', 'MessageIndex', 'Chunk', 'MessageIndex',
        'Metadata']


def test_message_records_round_trip_through_mcap_reader_in_log_time_order():
    out = io.BytesIO()
    w = McapFileWriter(out, chunk_interval_s=None, chunk_size=200, fsync=False)
    sid = w.add_schema('std_msgs/msg/String', 'ros2msg', STRING_DEF)
    a = w.add_channel('/a', sid, 'cdr', {})
    b = w.add_channel('/b', sid, 'cdr', {})
    sent = []
    for i in range(50):
        # Two receive threads interleave slightly out of order across topics.
        t = 1000 + 10 * i + (3 if i % 2 else 0)
        channel = a if i % 3 else b
        w.add_message(channel, t, t - 1, cdr_string(str(i)))
        sent.append((t, channel, cdr_string(str(i))))
    w.finish()
    reader = make_reader(io.BytesIO(out.getvalue()))
    got = [(m.log_time, c.id, m.data) for _, c, m in reader.iter_messages(log_time_order=True)]
    assert got == sorted(sent, key=lambda x: x[0])
    stats = reader.get_summary().statistics
    assert stats.message_count == 50
    assert stats.chunk_count > 5        # the 200-byte chunk size closed many chunks
    assert stats.channel_message_counts == {a: 33, b: 17}


def test_chunk_closes_on_the_timer_even_without_new_messages():
    now = [0.0]
    out = io.BytesIO()
    w = McapFileWriter(out, chunk_interval_s=0.5, fsync=False, clock=lambda: now[0])
    cid = w.add_channel('/a', w.add_schema('std_msgs/msg/String', 'ros2msg', STRING_DEF),
                        'cdr', {})
    w.add_message(cid, 1, 1, cdr_string('x'))
    size_before = len(out.getvalue())
    now[0] = 0.49
    assert not w.tick()
    assert len(out.getvalue()) == size_before       # still buffered
    now[0] = 0.5
    assert w.tick()
    assert w.message_count == 1
    assert w.pending_counts == {}
    # The chunk is on "disk": a reader that stops at the end of the data finds it.
    records = records_until_end(out.getvalue())
    assert [type(r).__name__ for r in records][-2:] == ['Message', 'MessageIndex']
    # A message arriving after the interval closes its chunk at once.
    w.add_message(cid, 2, 2, cdr_string('y'))
    now[0] = 1.2
    w.add_message(cid, 3, 3, cdr_string('z'))
    assert w.message_count == 3 and w.pending_counts == {}


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_compressed_chunks_read_back_identically(compression):
    out = io.BytesIO()
    w = McapFileWriter(out, compression=compression, chunk_interval_s=None, fsync=False)
    cid = w.add_channel('/a', w.add_schema('std_msgs/msg/String', 'ros2msg', STRING_DEF),
                        'cdr', {})
    payloads = [cdr_string('payload %d ' % i * 20) for i in range(100)]
    for i, p in enumerate(payloads):
        w.add_message(cid, i, i, p)
    w.finish()
    reader = make_reader(io.BytesIO(out.getvalue()), validate_crcs=True)
    assert [m.data for _, _, m in reader.iter_messages()] == payloads
    [index] = reader.get_summary().chunk_indexes
    assert index.compression == compression
    assert index.compressed_size < index.uncompressed_size / 5


def test_unknown_compression_is_refused(tmp_path):
    with pytest.raises(BagError, match="unknown compression 'gzip'"):
        McapFileWriter(io.BytesIO(), compression='gzip')
    with pytest.raises(BagError, match="unknown compression 'gzip'"):
        BagWriter(tmp_path / 'bag', compression='gzip')
    assert not (tmp_path / 'bag').exists()


def _topic(name='/chatter'):
    return TopicMetadata(name, 'std_msgs/msg/String',
                         offered_qos_profiles=(QosProfile(durability='transient_local'),))


def test_bag_directory_layout_and_metadata(tmp_path):
    bag = tmp_path / 'run1'
    with BagWriter(bag, fsync=False) as w:
        stored = w.add_topic(_topic())
        assert stored.type_description_hash.startswith('RIHS01_')
        for i in range(10):
            w.write('/chatter', cdr_string(str(i)), 1_000 + i, 900 + i)
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run1_0.mcap']
    meta = read_metadata_file(bag)
    assert meta.relative_file_paths == ('run1_0.mcap',)
    assert (meta.message_count, meta.starting_time_ns, meta.duration_ns) == (10, 1000, 9)
    [topic] = meta.topics_with_message_count
    assert topic.message_count == 10
    assert topic.topic_metadata.offered_qos_profiles[0].durability == 'transient_local'
    with Reader(bag) as r:
        got = [(t, TYPESTORE.deserialize_cdr(raw, c.msgtype).data) for c, t, raw in r.messages()]
    assert got == [(1000 + i, str(i)) for i in range(10)]


def test_existing_directory_is_refused(tmp_path):
    (tmp_path / 'taken').mkdir()
    with pytest.raises(BagExistsError, match='taken already exists'):
        BagWriter(tmp_path / 'taken')


def test_unknown_type_is_refused_before_it_reaches_the_file(tmp_path):
    with BagWriter(tmp_path / 'b', fsync=False) as w:
        with pytest.raises(UnknownMessageTypeError, match='nope_msgs/msg/Missing'):
            w.add_topic(TopicMetadata('/x', 'nope_msgs/msg/Missing', type_description_hash='h'))
        assert w.topics == {}
        with pytest.raises(KeyError):
            w.write('/x', b'', 1)


def test_split_by_size_makes_numbered_files_each_complete(tmp_path):
    bag = tmp_path / 'split'
    with BagWriter(bag, fsync=False, chunk_size=1024, max_file_size=4096) as w:
        w.add_topic(_topic())
        for i in range(400):
            w.write('/chatter', cdr_string('%05d' % i), 10_000 + i)
    meta = read_metadata_file(bag)
    assert len(meta.files) >= 3
    assert list(meta.relative_file_paths) == [f'split_{i}.mcap' for i in range(len(meta.files))]
    assert sum(f.message_count for f in meta.files) == meta.message_count == 400
    starts = [f.starting_time_ns for f in meta.files]
    assert starts == sorted(starts) and starts[0] == 10_000
    for f in meta.files:
        reader = make_reader(open(bag / f.path, 'rb'))
        summary = reader.get_summary()
        assert summary.statistics.message_count == f.message_count
        assert [c.topic for c in summary.channels.values()] == ['/chatter']
    with Reader(bag) as r:
        assert [t for _, t, _ in r.messages()] == list(range(10_000, 10_400))


def test_split_by_duration(tmp_path):
    bag = tmp_path / 'dur'
    with BagWriter(bag, fsync=False, max_file_duration_ns=100) as w:
        w.add_topic(_topic())
        for i in range(0, 350, 10):
            w.write('/chatter', cdr_string('x'), i)
    meta = read_metadata_file(bag)
    assert [f.message_count for f in meta.files] == [10, 10, 10, 5]
    assert [f.starting_time_ns for f in meta.files] == [0, 100, 200, 300]
    reader = BagReader(bag)
    assert [m.log_time for m in reader.messages()] == list(range(0, 350, 10))


class FullDisk(io.BytesIO):
    """A stream that accepts ``room`` bytes, then fails like a full disk; truncation frees."""

    def __init__(self, room: int) -> None:
        super().__init__()
        self.room = room

    def write(self, data) -> int:
        if self.tell() + len(data) > self.room:
            raise OSError(errno.ENOSPC, 'No space left on device')
        return super().write(data)


def test_failed_chunk_write_leaves_a_file_that_ends_on_a_record_boundary():
    stream = FullDisk(room=2000)
    w = McapFileWriter(stream, chunk_interval_s=None, chunk_size=300, fsync=False)
    cid = w.add_channel('/a', w.add_schema('std_msgs/msg/String', 'ros2msg', STRING_DEF),
                        'cdr', {})
    written = 0
    with pytest.raises(OSError):
        for i in range(1000):
            w.add_message(cid, i, i, cdr_string('%03d' % i))
            written = w.message_count
    good = stream.getvalue()
    records = records_until_end(good)
    assert sum(isinstance(r, Message) for r in records) == written > 0
    assert isinstance(records[-1], MessageIndex)         # the last complete chunk's index
    with pytest.raises(BagWriteError):
        w.add_message(cid, 5000, 5000, b'')


def test_bag_writer_after_disk_full_reports_and_keeps_what_was_written(tmp_path):
    bag = tmp_path / 'full'
    w = BagWriter(bag, fsync=False, chunk_size=300, chunk_interval_s=None)
    w.add_topic(_topic())
    real_write = w._stream.write
    budget = [3000]

    def limited(data):
        if budget[0] < len(data):
            raise OSError(errno.ENOSPC, 'No space left on device')
        budget[0] -= len(data)
        return real_write(data)

    w._stream.write = limited
    with pytest.raises(BagWriteError, match='No space left on device'):
        for i in range(1000):
            w.write('/chatter', cdr_string('%03d' % i), i)
    w.write('/chatter', cdr_string('late'), 99999)     # after the failure: counted as lost
    budget[0] = 10**6                                   # the summary fits after truncation
    meta = w.close()
    assert w.complete
    kept = meta.message_count
    assert kept == w.message_counts['/chatter'] > 0
    assert w.lost['/chatter'] >= 2
    assert kept + w.lost['/chatter'] == i + 2
    reader = BagReader(bag)
    assert [m.log_time for m in reader.messages()] == list(range(kept))


def test_custom_definitions_are_stored_verbatim(tmp_path):
    bag = tmp_path / 'defs'
    definition = MessageDefinition('demo_msgs/msg/Thing', 'ros2msg', 'int32 x\n')
    with BagWriter(bag, fsync=False, definitions=lambda _: definition,
                   type_hashes=lambda _: 'RIHS01_' + '0' * 64) as w:
        w.add_topic(TopicMetadata('/thing', 'demo_msgs/msg/Thing'))
        w.write('/thing', b'\x00\x01\x00\x00\x07\x00\x00\x00', 5)
    reader = BagReader(bag)
    assert reader.definitions() == {'demo_msgs/msg/Thing': ('ros2msg', 'int32 x\n')}
    summary = reader.summaries[0]
    [channel] = summary.channels.values()
    assert channel.metadata == {'offered_qos_profiles': '',
                                'topic_type_hash': 'RIHS01_' + '0' * 64}


def test_a_type_without_type_description_is_recorded_with_an_empty_hash(tmp_path):
    def no_hash(type_name):
        raise UnknownMessageTypeError(f'{type_name}: no type description')

    with BagWriter(tmp_path / 'b', fsync=False, type_hashes=no_hash) as w:
        assert w.add_topic(_topic()).type_description_hash == ''
        w.write('/chatter', cdr_string('x'), 1)
    assert read_metadata_file(tmp_path / 'b').topic('/chatter').topic_metadata \
        .type_description_hash == ''
