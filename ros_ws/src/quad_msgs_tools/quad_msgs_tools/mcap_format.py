"""
The MCAP container's records, encoded and decoded (MCAP format specification, major version 0).

Every record is ``<opcode u8><length u64><body>``, little endian; strings are ``u32`` length +
UTF-8; maps and arrays are prefixed by their ``u32`` byte length. This module only knows the
byte layout: what goes where (chunking, indexes, summary) is the writer's business, and
reading a damaged file record by record is the repair's.
"""

from dataclasses import dataclass
import enum
import re
import struct
from typing import Iterator
import zlib

from quad_msgs_tools.errors import BagError

MAGIC = b'\x89MCAP0\r\n'
COMPRESSIONS = ('none', 'zstd', 'lz4')


class Op(enum.IntEnum):
    """Record opcodes."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


_RECORD_HEAD = struct.Struct('<BQ')
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')


def _string(text: str) -> bytes:
    data = text.encode('utf-8')
    return _U32.pack(len(data)) + data


def _string_map(entries: dict[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in entries.items())
    return _U32.pack(len(body)) + body


def record(op: int, body: bytes) -> bytes:
    """
    Frame a record body.

    :param op: the opcode.
    :param body: the record content.
    :return: opcode, length and content.
    """
    return _RECORD_HEAD.pack(op, len(body)) + body


def header(profile: str, library: str) -> bytes:
    """Encode a Header record."""
    return record(Op.HEADER, _string(profile) + _string(library))


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    """Encode a Schema record."""
    return record(Op.SCHEMA, struct.pack('<H', schema_id) + _string(name) + _string(encoding)
                  + _U32.pack(len(data)) + data)


def channel(channel_id: int, schema_id: int, topic: str, message_encoding: str,
            metadata: dict[str, str]) -> bytes:
    """Encode a Channel record."""
    return record(Op.CHANNEL, struct.pack('<HH', channel_id, schema_id) + _string(topic)
                  + _string(message_encoding) + _string_map(metadata))


def message(channel_id: int, sequence: int, log_time: int, publish_time: int,
            data: bytes) -> bytes:
    """Encode a Message record (the hot path: one pack, one concatenation)."""
    return _MESSAGE_HEAD.pack(Op.MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF,
                              log_time, publish_time) + data


def chunk(start_time: int, end_time: int, uncompressed_size: int, uncompressed_crc: int,
          compression: str, records: bytes) -> bytes:
    """Encode a Chunk record; ``records`` is already compressed."""
    return record(Op.CHUNK, struct.pack('<QQQI', start_time, end_time, uncompressed_size,
                                        uncompressed_crc)
                  + _string(compression) + _U64.pack(len(records)) + records)


def message_index(channel_id: int, entries: list[tuple[int, int]]) -> bytes:
    """Encode a Message Index record: (log time, offset in the uncompressed chunk) pairs."""
    body = b''.join(struct.pack('<QQ', t, o) for t, o in entries)
    return record(Op.MESSAGE_INDEX, struct.pack('<H', channel_id) + _U32.pack(len(body)) + body)


def chunk_index(start_time: int, end_time: int, chunk_start: int, chunk_length: int,
                index_offsets: dict[int, int], index_length: int, compression: str,
                compressed_size: int, uncompressed_size: int) -> bytes:
    """Encode a Chunk Index record."""
    offsets = b''.join(struct.pack('<HQ', c, o) for c, o in index_offsets.items())
    return record(Op.CHUNK_INDEX, struct.pack('<QQQQ', start_time, end_time, chunk_start,
                                              chunk_length)
                  + _U32.pack(len(offsets)) + offsets + _U64.pack(index_length)
                  + _string(compression) + struct.pack('<QQ', compressed_size,
                                                       uncompressed_size))


def statistics(message_count: int, schema_count: int, channel_count: int,
               attachment_count: int, metadata_count: int, chunk_count: int,
               start_time: int, end_time: int, channel_counts: dict[int, int]) -> bytes:
    """Encode a Statistics record."""
    counts = b''.join(struct.pack('<HQ', c, n) for c, n in channel_counts.items())
    return record(Op.STATISTICS, struct.pack('<QHIIIIQQ', message_count, schema_count,
                                             channel_count, attachment_count, metadata_count,
                                             chunk_count, start_time, end_time)
                  + _U32.pack(len(counts)) + counts)


def metadata(name: str, entries: dict[str, str]) -> bytes:
    """Encode a Metadata record."""
    return record(Op.METADATA, _string(name) + _string_map(entries))


def metadata_index(offset: int, length: int, name: str) -> bytes:
    """Encode a Metadata Index record."""
    return record(Op.METADATA_INDEX, struct.pack('<QQ', offset, length) + _string(name))


def summary_offset(group_op: int, group_start: int, group_length: int) -> bytes:
    """Encode a Summary Offset record."""
    return record(Op.SUMMARY_OFFSET, struct.pack('<BQQ', group_op, group_start, group_length))


def data_end(data_crc: int = 0) -> bytes:
    """Encode a Data End record (0: no data section CRC)."""
    return record(Op.DATA_END, _U32.pack(data_crc))


def footer_without_crc(summary_start: int, summary_offset_start: int) -> bytes:
    """Return a Footer record up to, not including, its CRC (which covers these bytes)."""
    return _RECORD_HEAD.pack(Op.FOOTER, 20) + struct.pack('<QQ', summary_start,
                                                          summary_offset_start)


def compress(compression: str, data: bytes) -> bytes:
    """
    Compress chunk records.

    :param compression: ``none``, ``zstd`` or ``lz4`` (lz4 frame format, as MCAP requires).
    :param data: uncompressed records.
    :return: the compressed bytes.
    """
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdCompressor(level=1).compress(data)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.compress(data)
    return data


def compression_name(compression: str) -> str:
    """Return the name a Chunk record carries (empty for no compression)."""
    return '' if compression == 'none' else compression


def decompress(name: str, data: bytes, uncompressed_size: int) -> bytes:
    """
    Decompress chunk records.

    :param name: the chunk's compression field (``''``, ``zstd`` or ``lz4``).
    :param data: the compressed bytes.
    :param uncompressed_size: the expected size.
    :return: the records.
    :raises BagError: unknown compression, or data that does not decompress to that size.
    """
    try:
        if name == '':
            out = bytes(data)
        elif name == 'zstd':
            import zstandard
            out = zstandard.ZstdDecompressor().decompress(
                data, max_output_size=uncompressed_size)
        elif name == 'lz4':
            import lz4.frame
            out = lz4.frame.decompress(data)
        else:
            raise BagError(f"unsupported chunk compression '{name}'")
    except BagError:
        raise
    except Exception as exc:  # zstd/lz4 raise their own error classes on corrupt input
        raise BagError(f'chunk does not decompress ({name}): {exc}') from None
    if len(out) != uncompressed_size:
        raise BagError(f'chunk decompresses to {len(out)} bytes, expected {uncompressed_size}')
    return out


class Truncated(BagError):
    """A record body ends before one of its fields does."""


class Cursor:
    """Reads fields from one record body; running past its end raises :class:`Truncated`."""

    def __init__(self, body: bytes | memoryview, offset: int = 0) -> None:
        self.body = body
        self.pos = offset

    def _take(self, n: int) -> bytes | memoryview:
        end = self.pos + n
        if n < 0 or end > len(self.body):
            raise Truncated('record field runs past the end of its record')
        out = self.body[self.pos:end]
        self.pos = end
        return out

    def u8(self) -> int:
        """Read a uint8."""
        return self._take(1)[0]

    def u16(self) -> int:
        """Read a uint16."""
        return struct.unpack('<H', self._take(2))[0]

    def u32(self) -> int:
        """Read a uint32."""
        return _U32.unpack(self._take(4))[0]

    def u64(self) -> int:
        """Read a uint64."""
        return _U64.unpack(self._take(8))[0]

    def string(self) -> str:
        """Read a length-prefixed UTF-8 string."""
        try:
            return bytes(self._take(self.u32())).decode('utf-8')
        except UnicodeDecodeError:
            raise Truncated('record string is not UTF-8') from None

    def bytes32(self) -> bytes:
        """Read u32-length-prefixed bytes."""
        return bytes(self._take(self.u32()))

    def bytes64(self) -> bytes | memoryview:
        """Read u64-length-prefixed bytes (not copied)."""
        return self._take(self.u64())

    def string_map(self) -> dict[str, str]:
        """Read a map of strings."""
        end = self.pos + self.u32()
        if end > len(self.body):
            raise Truncated('record map runs past the end of its record')
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out

    def rest(self) -> bytes:
        """Read everything left."""
        return bytes(self._take(len(self.body) - self.pos))

    def end(self) -> None:
        """
        Check that the whole body was read.

        :raises Truncated: bytes are left over (the record's length does not fit its fields).
        """
        if self.pos != len(self.body):
            raise Truncated(f'record has {len(self.body) - self.pos} bytes after its last field')


@dataclass(frozen=True)
class SchemaRecord:
    """A decoded Schema record."""

    schema_id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    """A decoded Channel record."""

    channel_id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class MessageRecord:
    """A decoded Message record."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class ChunkRecord:
    """A decoded Chunk record (records still compressed)."""

    start_time: int
    end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records: bytes | memoryview


def parse_header(body: bytes | memoryview) -> tuple[str, str]:
    """Decode a Header record body into (profile, library)."""
    cur = Cursor(body)
    return cur.string(), cur.string()


def parse_schema(body: bytes | memoryview) -> SchemaRecord:
    """Decode a Schema record body."""
    cur = Cursor(body)
    return SchemaRecord(cur.u16(), cur.string(), cur.string(), cur.bytes32())


def parse_channel(body: bytes | memoryview) -> ChannelRecord:
    """Decode a Channel record body."""
    cur = Cursor(body)
    return ChannelRecord(cur.u16(), cur.u16(), cur.string(), cur.string(), cur.string_map())


def parse_message(body: bytes | memoryview) -> MessageRecord:
    """Decode a Message record body."""
    cur = Cursor(body)
    return MessageRecord(cur.u16(), cur.u32(), cur.u64(), cur.u64(), cur.rest())


def parse_chunk(body: bytes | memoryview) -> ChunkRecord:
    """Decode a Chunk record body."""
    cur = Cursor(body)
    return ChunkRecord(cur.u64(), cur.u64(), cur.u64(), cur.u32(), cur.string(), cur.bytes64())


def parse_metadata(body: bytes | memoryview) -> tuple[str, dict[str, str]]:
    """Decode a Metadata record body into (name, entries)."""
    cur = Cursor(body)
    return cur.string(), cur.string_map()


def chunk_records(chunk_rec: ChunkRecord) -> bytes:
    """
    Decompress a chunk and check its CRC (when the writer stored one).

    :param chunk_rec: the chunk.
    :return: the uncompressed records.
    :raises BagError: it does not decompress, or the CRC does not match.
    """
    data = decompress(chunk_rec.compression, chunk_rec.records, chunk_rec.uncompressed_size)
    if chunk_rec.uncompressed_crc and zlib.crc32(data) != chunk_rec.uncompressed_crc:
        raise BagError('chunk CRC mismatch')
    return data


class RecordScanner:
    """
    Walks records in file order and stops cleanly at the first one that is cut off.

    After iteration, :attr:`end` is the offset just past the last complete record and
    :attr:`stop_reason` says why the walk ended (``None``: the buffer ended on a record
    boundary).
    """

    def __init__(self, buf: bytes | memoryview, offset: int = 0,
                 end: int | None = None) -> None:
        self.buf = buf
        self.end = offset
        self.limit = len(buf) if end is None else end
        self.stop_reason: str | None = None

    def __iter__(self) -> Iterator[tuple[int, int, memoryview]]:
        """Yield ``(opcode, record offset, body)``."""
        view = memoryview(self.buf)
        pos = self.end
        while pos < self.limit:
            if pos + 9 > self.limit:
                self.stop_reason = f'record header cut off at byte {pos}'
                break
            op, length = _RECORD_HEAD.unpack_from(view, pos)
            if op == 0:
                # Zero bytes where a record should start: space the file system allocated but
                # the writer never filled (a crash between extending and writing).
                self.stop_reason = f'invalid opcode 0 at byte {pos}'
                break
            if pos + 9 + length > self.limit:
                self.stop_reason = f'record at byte {pos} cut off ({length} bytes announced)'
                break
            yield op, pos, view[pos + 9:pos + 9 + length]
            pos += 9 + length
            self.end = pos


@dataclass(frozen=True)
class FooterRecord:
    """A decoded Footer record."""

    summary_start: int
    summary_offset_start: int
    summary_crc: int


@dataclass(frozen=True)
class StatisticsRecord:
    """A decoded Statistics record."""

    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    start_time: int
    end_time: int
    channel_counts: dict[int, int]


@dataclass(frozen=True)
class ChunkIndexRecord:
    """A decoded Chunk Index record."""

    start_time: int
    end_time: int
    chunk_start: int
    chunk_length: int
    index_offsets: dict[int, int]
    index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


def parse_footer(body: bytes | memoryview) -> FooterRecord:
    """Decode a Footer record body."""
    cur = Cursor(body)
    out = FooterRecord(cur.u64(), cur.u64(), cur.u32())
    cur.end()
    return out


def parse_statistics(body: bytes | memoryview) -> StatisticsRecord:
    """Decode a Statistics record body."""
    cur = Cursor(body)
    head = struct.unpack('<QHIIIIQQ', cur._take(42))
    end = cur.pos + cur.u32()
    counts = {}
    while cur.pos < end:
        cid = cur.u16()
        counts[cid] = cur.u64()
    cur.end()
    return StatisticsRecord(*head, counts)


def parse_chunk_index(body: bytes | memoryview) -> ChunkIndexRecord:
    """Decode a Chunk Index record body."""
    cur = Cursor(body)
    times = (cur.u64(), cur.u64(), cur.u64(), cur.u64())
    end = cur.pos + cur.u32()
    offsets = {}
    while cur.pos < end:
        cid = cur.u16()
        offsets[cid] = cur.u64()
    out = ChunkIndexRecord(*times, offsets, cur.u64(), cur.string(), cur.u64(), cur.u64())
    cur.end()
    return out


def parse_message_index(body: bytes | memoryview) -> tuple[int, list[tuple[int, int]]]:
    """Decode a Message Index record body into (channel id, [(log time, offset)])."""
    cur = Cursor(body)
    cid = cur.u16()
    data = cur.bytes32()
    cur.end()
    if len(data) % 16:
        raise Truncated('message index entries are not 16 bytes each')
    return cid, list(struct.iter_unpack('<QQ', data))


def parse_data_end(body: bytes | memoryview) -> int:
    """Decode a Data End record body into its data section CRC (0: none stored)."""
    cur = Cursor(body)
    crc = cur.u32()
    cur.end()
    return crc


def read_footer(buf: bytes | memoryview) -> tuple[int, FooterRecord] | None:
    """
    Find the footer at the end of a whole file.

    :param buf: the file's bytes.
    :return: ``(footer record offset, footer)``, or None if the file does not end with a
        footer record and the magic.
    """
    at = len(buf) - len(MAGIC) - 9 - 20
    if at < len(MAGIC) or bytes(buf[-len(MAGIC):]) != MAGIC:
        return None
    op, length = _RECORD_HEAD.unpack_from(buf, at)
    if op != Op.FOOTER or length != 20:
        return None
    return at, parse_footer(memoryview(buf)[at + 9:at + 29])


def summary_crc(buf: bytes | memoryview, footer_at: int, footer: FooterRecord) -> int:
    """Return the CRC the footer should carry: summary section and footer up to its CRC."""
    return zlib.crc32(memoryview(buf)[footer.summary_start or footer_at:footer_at + 9 + 16])


def check_record(op: int, body: bytes | memoryview) -> bytes | None:
    """
    Check that a record's content fits its declared length exactly.

    A chunk is decompressed and CRC checked, and its inner records must tile it exactly and
    each fit its length as well; any record whose fields do not add up to its length (a
    flipped bit in a length, or not a record at all) is rejected.

    :param op: the opcode.
    :param body: the record content.
    :return: a chunk's uncompressed records (None for other records).
    :raises BagError: the record does not check.
    """
    if op == Op.CHUNK:
        cur = Cursor(body)
        rec = ChunkRecord(cur.u64(), cur.u64(), cur.u64(), cur.u32(), cur.string(),
                          cur.bytes64())
        cur.end()
        if rec.start_time > rec.end_time:
            raise BagError('chunk start time after its end time')
        records = chunk_records(rec)
        inner = RecordScanner(records)
        for inner_op, offset, inner_body in inner:
            if inner_op not in (Op.SCHEMA, Op.CHANNEL, Op.MESSAGE):
                raise BagError(f'chunk holds a record of opcode {inner_op} at {offset}')
            check_record(inner_op, inner_body)
        if inner.stop_reason is not None:
            raise BagError(f'chunk records do not add up ({inner.stop_reason})')
        return records
    cur = Cursor(body)
    if op == Op.SCHEMA:
        cur.u16(), cur.string(), cur.string(), cur.bytes32()
    elif op == Op.CHANNEL:
        cur.u16(), cur.u16(), cur.string(), cur.string(), cur.string_map()
    elif op == Op.MESSAGE:
        cur.u16(), cur.u32(), cur.u64(), cur.u64(), cur.rest()
    elif op == Op.METADATA:
        cur.string(), cur.string_map()
    elif op == Op.MESSAGE_INDEX:
        parse_message_index(body)
        return None
    elif op == Op.DATA_END:
        cur.u32()
    elif op in (Op.HEADER, Op.FOOTER) or op not in Op.__members__.values():
        raise BagError(f'opcode {op:#04x} does not belong in the data section')
    else:
        return None   # attachments and summary records: kept as they are, content unused
    cur.end()
    return None


def frame(view: memoryview, pos: int, limit: int) -> tuple[str | None, int, int]:
    """
    Check that a whole record starts at ``pos`` (its content is not looked at).

    :param view: the file's bytes.
    :param pos: where the record should start.
    :param limit: the end of the section it belongs to.
    :return: ``(why it is no record, or None; its opcode; its end)``.
    """
    if pos + 9 > limit:
        return 'record header cut off', 0, limit
    op, length = _RECORD_HEAD.unpack_from(view, pos)
    if op == 0:
        return 'zero bytes where a record should start', op, limit
    end = pos + 9 + length
    if end > limit:
        return f'record cut off ({length} bytes announced, {limit - pos - 9} left)', op, limit
    return None, op, end


# Records a resynchronising scan looks for: those that carry data, and the end of the data.
_RESYNC_OPS = (Op.CHUNK, Op.SCHEMA, Op.CHANNEL, Op.METADATA, Op.DATA_END)
_RESYNC = re.compile(b'[' + b''.join(re.escape(bytes([op])) for op in _RESYNC_OPS) + b']')


def find_record(buf: bytes | memoryview, start: int, limit: int) -> int:
    """
    Return the offset of the next record at or after ``start`` that checks, or ``limit``.

    Candidates are bytes with the opcode of a chunk, schema, channel, metadata or data end
    record whose announced length fits before ``limit``; a candidate is taken only if
    :func:`check_record` accepts it (for a chunk: it decompresses, its CRC matches and its
    records add up).

    :param buf: the file's bytes.
    :param start: where to start looking.
    :param limit: the end of the data section.
    :return: the record's offset.
    """
    view = memoryview(buf)
    for match in _RESYNC.finditer(view, start, limit):
        pos = match.start()
        if pos + 9 > limit:
            break
        op, length = _RECORD_HEAD.unpack_from(view, pos)
        if pos + 9 + length > limit:
            continue
        body = view[pos + 9:pos + 9 + length]
        if op == Op.CHUNK and (length < 40 or 40 + Cursor(body, 28).u32() > length):
            continue
        try:
            check_record(op, body)
        except BagError:
            continue
        return pos
    return limit
