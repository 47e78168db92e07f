"""Record encoding agrees with the mcap package's decoder; the scanner stops at a cut."""

import io

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Schema, Statistics
import pytest

from quad_msgs_tools import mcap_format as fmt
from quad_msgs_tools.errors import BagError


def decode(cls, rec: bytes):
    assert rec[0] == {Schema: 3, Channel: 4, ChunkIndex: 8, Statistics: 11}[cls]
    return cls.read(ReadDataStream(io.BytesIO(rec[9:])))


def test_records_decode_with_the_reference_reader():
    assert decode(Schema, fmt.schema(3, 'pkg/msg/T', 'ros2msg', b'int8 x\n')) == Schema(
        id=3, name='pkg/msg/T', encoding='ros2msg', data=b'int8 x\n')
    assert decode(Channel, fmt.channel(2, 3, '/t', 'cdr', {'k': 'v', 'é': ''})) == Channel(
        id=2, schema_id=3, topic='/t', message_encoding='cdr', metadata={'k': 'v', 'é': ''})
    assert decode(ChunkIndex, fmt.chunk_index(1, 2, 3, 4, {1: 100, 2: 200}, 5, 'zstd', 6, 7)) \
        == ChunkIndex(message_start_time=1, message_end_time=2, chunk_start_offset=3,
                      chunk_length=4, message_index_offsets={1: 100, 2: 200},
                      message_index_length=5, compression='zstd', compressed_size=6,
                      uncompressed_size=7)
    assert decode(Statistics, fmt.statistics(9, 1, 2, 0, 1, 3, 10, 20, {1: 4, 2: 5})) == \
        Statistics(message_count=9, schema_count=1, channel_count=2, attachment_count=0,
                   metadata_count=1, chunk_count=3, message_start_time=10,
                   message_end_time=20, channel_message_counts={1: 4, 2: 5})


def test_own_decoders_invert_the_encoders():
    body = fmt.message(7, 2**32 + 5, 11, 12, b'payload')[9:]
    assert fmt.parse_message(body) == fmt.MessageRecord(7, 5, 11, 12, b'payload')
    chunk = fmt.parse_chunk(fmt.chunk(1, 2, 3, 4, 'lz4', b'abc')[9:])
    assert (chunk.start_time, chunk.end_time, chunk.uncompressed_size, chunk.compression,
            bytes(chunk.records)) == (1, 2, 3, 'lz4', b'abc')
    assert fmt.parse_metadata(fmt.metadata('n', {'a': 'b'})[9:]) == ('n', {'a': 'b'})
    with pytest.raises(fmt.Truncated):
        fmt.parse_schema(fmt.schema(1, 'x', 'y', b'data')[9:-1])


def test_scanner_stops_at_the_first_incomplete_record():
    recs = [fmt.metadata('a', {}), fmt.metadata('b', {'k': 'v'}), fmt.data_end()]
    data = b''.join(recs)
    for cut in range(len(data) + 1):
        scanner = fmt.RecordScanner(data[:cut])
        seen = [off for _, off, _ in scanner]
        complete = [sum(map(len, recs[:i])) for i in range(len(recs))
                    if sum(map(len, recs[:i + 1])) <= cut]
        assert seen == complete
        assert scanner.end == (sum(map(len, recs[:len(complete)])))
        assert (scanner.stop_reason is None) == (scanner.end == cut)


def test_scanner_treats_zero_fill_as_the_end():
    scanner = fmt.RecordScanner(fmt.data_end() + bytes(64))
    assert len(list(scanner)) == 1
    assert 'opcode 0' in scanner.stop_reason


@pytest.mark.parametrize('name', ['none', 'zstd', 'lz4'])
def test_compression_round_trip(name):
    data = b'records ' * 1000
    packed = fmt.compress(name, data)
    assert fmt.decompress(fmt.compression_name(name), packed, len(data)) == data


def test_bad_chunks():
    with pytest.raises(BagError, match="unsupported chunk compression 'brotli'"):
        fmt.decompress('brotli', b'', 0)
    with pytest.raises(BagError, match='does not decompress'):
        fmt.decompress('zstd', b'not zstd at all', 10)
    with pytest.raises(BagError, match='decompresses to 3 bytes, expected 4'):
        fmt.decompress('', b'abc', 4)
    good = fmt.parse_chunk(fmt.chunk(0, 0, 3, 12345, '', b'abc')[9:])
    with pytest.raises(BagError, match='CRC mismatch'):
        fmt.chunk_records(good)
