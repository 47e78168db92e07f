"""info --verify: a bag is verified only if every CRC, index and count matches its data."""

import pathlib
import struct
import sys
import zlib

from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
import pytest

from quad_msgs_tools.cli import info
from quad_msgs_tools.metadata import TopicMetadata
from quad_msgs_tools.repair import repair_bag
from quad_msgs_tools.verify import verify_bag
from quad_msgs_tools.writer import BagWriter

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bagfactory import cdr_string, ManualClock  # noqa: E402,I100


def bag_with_chunks(bag, n=30, per_chunk=5, compression='zstd', **options):
    clock = ManualClock()
    with BagWriter(bag, fsync=False, chunk_interval_s=1.0, clock=clock,
                   compression=compression, **options) as w:
        w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
        w.add_topic(TopicMetadata('/b', 'std_msgs/msg/String'))
        for i in range(n):
            w.write('/a' if i % 3 else '/b', cdr_string(f'm{i}'), 100 + i)
            if (i + 1) % per_chunk == 0:
                clock.now += 1.0
                w.tick()
    return w.file_paths


def chunk_spans(path):
    with open(path, 'rb') as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    return [(ci.chunk_start_offset, ci.chunk_length) for ci in indexes]


def rewrite_summary_crc(data: bytearray) -> None:
    """Make the footer's CRC match a summary that was edited on purpose."""
    at = len(data) - 8 - 29
    start = struct.unpack_from('<Q', data, at + 9)[0]
    data[at + 25:at + 29] = struct.pack('<I', zlib.crc32(bytes(data[start:at + 25])))


def test_bags_written_by_the_tools_and_by_the_mcap_writer_verify(tmp_path):
    files = bag_with_chunks(tmp_path / 'split', max_file_duration_ns=10)
    assert len(files) > 1
    check = verify_bag(tmp_path / 'split')
    assert check.lines() == []
    assert sum(f.messages for f in check.files) == 30
    assert sum(f.chunks for f in check.files) == 6
    path = tmp_path / 'foreign.mcap'
    with open(path, 'wb') as f:
        w = Writer(f, index_types=IndexType.ALL, chunk_size=200,
                   compression=CompressionType.LZ4)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
        cid = w.register_channel('/a', 'cdr', sid)
        for t in (30, 10, 20, 60, 40, 50):
            w.add_message(cid, t, cdr_string(str(t)), t)
        w.finish()
    assert verify_bag(path).lines() == []


def test_every_corrupt_chunk_is_named_by_its_offset(tmp_path):
    [path] = bag_with_chunks(tmp_path / 'bag')
    original = path.read_bytes()
    spans = chunk_spans(path)
    for k, (start, length) in enumerate(spans):
        data = bytearray(original)
        data[start + length - 4] ^= 0x01
        path.write_bytes(bytes(data))
        lines = verify_bag(tmp_path / 'bag').lines()
        assert lines[0].startswith(f'{path}: bytes {start}-') and f'chunk {k}:' in lines[0]
        assert f'{path}: chunk index {k} points at byte {start}' in lines[1]
        assert len(lines) == 2     # the counts are not compared again on a damaged file
    path.write_bytes(original)
    assert verify_bag(tmp_path / 'bag').lines() == []


def test_summary_and_metadata_are_checked_against_the_data(tmp_path):
    [path] = bag_with_chunks(tmp_path / 'bag')
    original = bytearray(path.read_bytes())
    data = bytearray(original)
    data[-40] ^= 0x01                   # inside the summary: the CRC no longer matches
    path.write_bytes(bytes(data))
    assert any('summary CRC mismatch' in line for line in verify_bag(path).lines())
    # A statistics record that counts one message too many, with a CRC that matches it.
    data = bytearray(original)
    at = len(data) - 8 - 29
    summary_start = struct.unpack_from('<Q', data, at + 9)[0]
    stats = data.index(b'\x0b', summary_start)
    count = struct.unpack_from('<Q', data, stats + 9)[0]
    struct.pack_into('<Q', data, stats + 9, count + 1)
    rewrite_summary_crc(data)
    path.write_bytes(bytes(data))
    assert f'{path}: statistics count 31 messages, the data section holds 30' in \
        verify_bag(path).lines()
    path.write_bytes(bytes(original))
    meta = tmp_path / 'bag' / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('message_count: 20', 'message_count: 21', 1))
    assert verify_bag(tmp_path / 'bag').lines() == [
        f'{meta}: topic /a counts 21 messages, the files hold 20']


def test_a_repaired_bag_verifies(tmp_path):
    [path] = bag_with_chunks(tmp_path / 'bag')
    start, length = chunk_spans(path)[2]
    data = bytearray(path.read_bytes())
    data[start + 3] ^= 0x08        # the chunk's length: the walk loses its place
    path.write_bytes(bytes(data))
    assert verify_bag(tmp_path / 'bag').lines()
    repair_bag(tmp_path / 'bag', output=tmp_path / 'fixed')
    check = verify_bag(tmp_path / 'fixed')
    assert check.lines() == [] and sum(f.messages for f in check.files) == 25


@pytest.mark.parametrize('verify', [False, True])
def test_info_says_what_it_checked(tmp_path, capsys, verify):
    [path] = bag_with_chunks(tmp_path / 'bag')
    start, length = chunk_spans(path)[1]
    data = bytearray(path.read_bytes())
    data[start + length - 4] ^= 0x01
    path.write_bytes(bytes(data))
    status = info.main(['info', str(tmp_path / 'bag')] + (['--verify'] if verify else []))
    out, err = capsys.readouterr()
    if not verify:
        # Without --verify the damage goes unseen, and info does not pretend otherwise.
        assert status == 0 and 'chunk CRCs and message data not read: use --verify' in out
        assert 'verified' not in out
        return
    assert status == 1 and 'verified' not in out
    assert err.splitlines()[0].startswith(f'info: error: {path}: bytes {start}-')


def test_data_section_crc_is_checked_where_stored(tmp_path):
    [path] = bag_with_chunks(tmp_path / 'bag')
    data = bytearray(path.read_bytes())
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)[0]
    data_end = summary_start - 13
    assert data[data_end] == 0x0F
    data[data_end + 9:data_end + 13] = struct.pack('<I', zlib.crc32(bytes(data[:data_end])))
    path.write_bytes(bytes(data))
    assert verify_bag(path).lines() == []
    library = data.index(b'quad_msgs_tools')      # the header's library string
    data[library] ^= 0x20
    path.write_bytes(bytes(data))
    assert verify_bag(path).lines() == [
        f'{path}: data section CRC mismatch (data end record at byte {data_end})']
