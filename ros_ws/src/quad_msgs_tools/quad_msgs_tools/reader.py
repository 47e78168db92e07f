"""
Reading rosbag2 MCAP bags: a bag directory (``metadata.yaml`` + ``*.mcap``) or one ``.mcap``.

Every file is checked before use, so that a damaged or foreign input fails with one
specific, one-line :class:`~quad_msgs_tools.errors.BagError` naming the file: empty file,
bad magic, header cut off, profile other than ``ros2``, no summary or footer (a recorder that
died: run ``repair``), a channel whose schema is missing or not a ROS 2 message type.
Messages are then read through the indexes with the mcap package and merged across files in
log-time order.
"""

import contextlib
from dataclasses import dataclass, field
import datetime
import heapq
import io
import os
import pathlib
import struct
from typing import IO, Iterable, Iterator
import zlib

import yaml

from quad_msgs_tools import mcap_format as fmt
from quad_msgs_tools.errors import (
    BagError, IncompleteBagError, MetadataError, NotAnMcapError, ProfileError,
    TruncatedHeaderError, UnknownMessageTypeError)
from quad_msgs_tools.metadata import (
    BagMetadata, FileInformation, from_dict, METADATA_FILE, read_metadata_file,
    TopicInformation, TopicMetadata)
from quad_msgs_tools.msgdefs import split_type_name
from quad_msgs_tools.qos import load_profiles

_FOOTER_RECORD = 9 + 20
_SCHEMA_ENCODINGS = ('ros2msg', 'ros2idl')


@dataclass(frozen=True)
class BagMessage:
    """
    One recorded message, still serialized.

    :param topic: topic name.
    :param type_name: ``pkg/msg/Type``.
    :param log_time: receive time, ns.
    :param publish_time: source time, ns.
    :param data: CDR bytes.
    :param sequence: the record's sequence field.
    """

    topic: str
    type_name: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


@dataclass
class McapSummary:
    """What one file's summary says, checked."""

    path: pathlib.Path
    size: int
    library: str
    schemas: dict[int, fmt.SchemaRecord]
    channels: dict[int, fmt.ChannelRecord]
    message_count: int
    start_time: int
    end_time: int
    channel_counts: dict[int, int]
    chunk_compressions: set[str] = field(default_factory=set)
    rosbag2: BagMetadata | None = None
    chunk_indexes: list = field(default_factory=list)   # mcap.records.ChunkIndex

    def topics(self) -> list[TopicInformation]:
        """Return the file's topics with their message counts, in channel id order."""
        out = []
        for cid in sorted(self.channels):
            ch = self.channels[cid]
            try:
                profiles = load_profiles(ch.metadata.get('offered_qos_profiles', ''))
            except ValueError as exc:
                raise BagError(f'{self.path}: topic {ch.topic}: {exc}') from None
            out.append(TopicInformation(
                TopicMetadata(ch.topic, self.schemas[ch.schema_id].name, ch.message_encoding,
                              profiles, ch.metadata.get('topic_type_hash', '')),
                self.channel_counts.get(cid, 0)))
        return out


def check_mcap_start(path: pathlib.Path, stream: IO[bytes], size: int) -> tuple[str, str, int]:
    """
    Check magic and header.

    :param path: for messages.
    :param stream: the open file.
    :param size: its size.
    :return: ``(profile, library, offset after the header)``.
    :raises NotAnMcapError: empty, bad magic, or header cut off or malformed.
    """
    if size == 0:
        raise TruncatedHeaderError(f'{path}: empty file')
    stream.seek(0)
    head = stream.read(min(size, 1 << 16))
    if head[:len(fmt.MAGIC)] != fmt.MAGIC[:len(head)] or not head:
        raise NotAnMcapError(f'{path}: not an MCAP file (bad magic)')
    if size < len(fmt.MAGIC) + 9:
        raise TruncatedHeaderError(f'{path}: truncated inside the MCAP header ({size} bytes)')
    op, length = struct.unpack_from('<BQ', head, len(fmt.MAGIC))
    if op != fmt.Op.HEADER:
        raise NotAnMcapError(f'{path}: no MCAP header record after the magic')
    end = len(fmt.MAGIC) + 9 + length
    if end > size:
        raise TruncatedHeaderError(f'{path}: truncated inside the MCAP header ({size} bytes)')
    if end > len(head):
        stream.seek(0)
        head = stream.read(end)
    try:
        profile, library = fmt.parse_header(memoryview(head)[len(fmt.MAGIC) + 9:end])
    except BagError:
        raise NotAnMcapError(f'{path}: malformed MCAP header') from None
    return profile, library, end


def open_ros2_mcap(path: pathlib.Path) -> tuple[IO[bytes], int, str, int]:
    """
    Open an MCAP file and check its start and its ``ros2`` profile.

    :return: the open stream (the caller closes it), its size, the writing library, and the
        offset of the first record after the header.
    :raises BagError: it cannot be opened, or it is no ROS 2 MCAP file.
    """
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'{path}: cannot open: {exc.strerror}') from None
    try:
        size = os.fstat(stream.fileno()).st_size
        profile, library, start = check_mcap_start(path, stream, size)
        _check_profile(path, profile)
    except BaseException:
        stream.close()
        raise
    return stream, size, library, start


def _check_profile(path: pathlib.Path, profile: str) -> None:
    if profile != 'ros2':
        raise ProfileError(f"{path}: MCAP profile is '{profile}', not a ROS 2 bag "
                           f"(expected 'ros2')")


def check_channel_types(path: pathlib.Path, schemas: dict[int, fmt.SchemaRecord],
                        channels: dict[int, fmt.ChannelRecord]) -> None:
    """
    Check that every channel is a CDR topic with a ROS 2 message schema.

    :raises UnknownMessageTypeError: a schema is missing or not ``pkg/msg/Type`` ros2msg/idl.
    :raises BagError: a channel's encoding is not ``cdr``.
    """
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        if schema is None:
            raise UnknownMessageTypeError(
                f'{path}: topic {ch.topic} has no schema (unknown message type)')
        if schema.encoding not in _SCHEMA_ENCODINGS:
            raise UnknownMessageTypeError(
                f"{path}: topic {ch.topic} has schema '{schema.name}' encoded as "
                f"'{schema.encoding}', not a ROS 2 message definition")
        try:
            split_type_name(schema.name)
        except UnknownMessageTypeError:
            raise UnknownMessageTypeError(
                f"{path}: topic {ch.topic} has unknown message type '{schema.name}'") from None
        if ch.message_encoding != 'cdr':
            raise BagError(f"{path}: topic {ch.topic} is encoded as '{ch.message_encoding}', "
                           'not cdr')


def read_mcap_summary(path: str | os.PathLike) -> McapSummary:
    """
    Open one MCAP file and check it is a complete ROS 2 recording.

    :param path: the file.
    :return: its summary.
    :raises BagError: any of the conditions named in the module docstring.
    """
    path = pathlib.Path(path)
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    stream, size, library, _ = open_ros2_mcap(path)
    with stream:
        stream.seek(max(0, size - len(fmt.MAGIC) - _FOOTER_RECORD))
        tail = stream.read()
        if (size < 2 * len(fmt.MAGIC) + _FOOTER_RECORD or tail[-len(fmt.MAGIC):] != fmt.MAGIC
                or tail[0] != fmt.Op.FOOTER):
            raise IncompleteBagError(
                f'{path}: no footer: the recording did not finish (run: repair '
                f'{path.parent if path.parent.joinpath(METADATA_FILE).exists() else path})')
        _check_summary_crc(path, stream, size, tail)
        try:
            stream.seek(0)
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise IncompleteBagError(f'{path}: no summary statistics (run: repair {path})')
            rosbag2 = None
            for rec in reader.iter_metadata():
                if rec.name == 'rosbag2' and 'serialized_metadata' in rec.metadata:
                    rosbag2 = _parse_serialized(path, rec.metadata['serialized_metadata'])
        except McapError as exc:
            raise BagError(f'{path}: corrupt MCAP summary: {type(exc).__name__} {exc}') from None
        except (struct.error, ValueError, KeyError) as exc:
            raise BagError(f'{path}: corrupt MCAP summary ({type(exc).__name__})') from None
        schemas = {k: fmt.SchemaRecord(s.id, s.name, s.encoding, bytes(s.data))
                   for k, s in summary.schemas.items()}
        channels = {k: fmt.ChannelRecord(c.id, c.schema_id, c.topic, c.message_encoding,
                                         dict(c.metadata))
                    for k, c in summary.channels.items()}
        check_channel_types(path, schemas, channels)
        stats = summary.statistics
        return McapSummary(
            path=path, size=size, library=library, schemas=schemas, channels=channels,
            message_count=stats.message_count, start_time=stats.message_start_time,
            end_time=stats.message_end_time, channel_counts=dict(stats.channel_message_counts),
            chunk_compressions={ci.compression for ci in summary.chunk_indexes},
            rosbag2=rosbag2, chunk_indexes=list(summary.chunk_indexes))


def _check_summary_crc(path: pathlib.Path, stream: IO[bytes], size: int, tail: bytes) -> None:
    """Check the footer's summary CRC (when the writer stored one) before using the summary."""
    try:
        footer = fmt.parse_footer(memoryview(tail)[9:9 + 20])
    except BagError:
        raise BagError(f'{path}: malformed footer (run: repair {path})') from None
    footer_at = size - len(fmt.MAGIC) - _FOOTER_RECORD
    if not footer.summary_crc:
        return
    if not footer.summary_start <= footer_at:
        raise BagError(f'{path}: footer gives summary start {footer.summary_start}, past the '
                       f'footer at byte {footer_at} (run: repair {path})')
    start = footer.summary_start or footer_at
    stream.seek(start)
    summary = stream.read(footer_at + 9 + 16 - start)
    if zlib.crc32(summary) != footer.summary_crc:
        raise BagError(f'{path}: summary CRC mismatch: the summary is damaged (run: repair '
                       f'{path})')


def _parse_serialized(path: pathlib.Path, text: str) -> BagMetadata:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        raise MetadataError(f'{path}: rosbag2 metadata record is not valid YAML') from None
    return from_dict(data, f'{path}: rosbag2 metadata record')


def metadata_from_summaries(summaries: list[McapSummary]) -> BagMetadata:
    """
    Build bag metadata from file summaries (for a lone ``.mcap`` or a repaired bag).

    Custom data and ROS distro come from the last file's ``rosbag2`` record if it has one.

    :param summaries: the files, in split order.
    :return: the metadata.
    """
    topics: dict[str, TopicInformation] = {}
    for s in summaries:
        for t in s.topics():
            name = t.topic_metadata.name
            count = t.message_count + (topics[name].message_count if name in topics else 0)
            topics[name] = TopicInformation(topics.get(name, t).topic_metadata, count)
    files = [FileInformation(s.path.name, s.start_time,
                             s.end_time - s.start_time if s.message_count else 0,
                             s.message_count) for s in summaries]
    counted = [s for s in summaries if s.message_count]
    start = min((s.start_time for s in counted), default=0)
    end = max((s.end_time for s in counted), default=0)
    last = next((s.rosbag2 for s in reversed(summaries) if s.rosbag2 is not None), None)
    return BagMetadata(
        duration_ns=end - start, starting_time_ns=start,
        message_count=sum(s.message_count for s in summaries),
        topics_with_message_count=tuple(topics.values()),
        relative_file_paths=tuple(f.path for f in files), files=tuple(files),
        custom_data=dict(last.custom_data) if last else {},
        ros_distro=last.ros_distro if last and last.ros_distro else 'jazzy')


class BagReader:
    """
    A rosbag2 MCAP bag opened for reading.

    :param path: a bag directory, or a single ``.mcap`` file.
    :raises BagError: the input is missing, malformed or not a ROS 2 MCAP bag; the message is
        one line naming the file.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = pathlib.Path(path)
        if self.path.is_dir():
            if not (self.path / METADATA_FILE).exists() and not any(self.path.glob('*.mcap')):
                raise BagError(f'{self.path}: not a bag (no {METADATA_FILE}, no .mcap files)')
            self.metadata = read_metadata_file(self.path)
            if self.metadata.storage_identifier != 'mcap':
                raise BagError(f"{self.path}: storage '{self.metadata.storage_identifier}' is "
                               'not supported (only mcap)')
            if not self.metadata.relative_file_paths:
                raise MetadataError(f'{self.path / METADATA_FILE}: lists no storage files')
            files = []
            twice = sorted({r for r in self.metadata.relative_file_paths
                            if self.metadata.relative_file_paths.count(r) > 1})
            if twice:
                raise MetadataError(f'{self.path / METADATA_FILE}: lists {twice[0]} twice')
            for rel in self.metadata.relative_file_paths:
                file = self.path / rel
                if not file.is_file():
                    raise BagError(f'{file}: listed in {METADATA_FILE} but missing')
                files.append(file)
            self.summaries = [read_mcap_summary(f) for f in files]
        elif self.path.is_file():
            self.summaries = [read_mcap_summary(self.path)]
            self.metadata = metadata_from_summaries(self.summaries)
        elif os.path.lexists(self.path):
            raise BagError(f'{self.path}: not a file or directory')
        else:
            raise BagError(f'{self.path}: no such file or directory')
        self._types = {}
        for s in self.summaries:
            for ch in s.channels.values():
                self._types[ch.topic] = s.schemas[ch.schema_id].name

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> type, for every topic in the bag."""
        return dict(self._types)

    def definitions(self) -> dict[str, tuple[str, str]]:
        """
        Return the stored schemas.

        :return: type name -> ``(encoding, definition text)``.
        :raises UnknownMessageTypeError: a ``ros2msg`` definition does not parse.
        """
        out = {}
        for s in self.summaries:
            for schema in s.schemas.values():
                if schema.name not in out:
                    out[schema.name] = (schema.encoding, definition_text(s.path, schema))
        return out

    @property
    def size(self) -> int:
        """Total bytes of the storage files."""
        return sum(s.size for s in self.summaries)

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """
        Iterate over messages in log-time order (ties in file order).

        :param topics: only these topics (default all).
        :param start_ns: only messages logged at or after this time.
        :param end_ns: only messages logged before this time.
        :return: an iterator of :class:`BagMessage`.
        :raises BagError: a chunk is corrupt.
        """
        wanted = None if topics is None else list(topics)
        streams = [self._file_messages(s, wanted, start_ns, end_ns) for s in self.summaries]
        yield from heapq.merge(*streams, key=lambda m: m.log_time)

    def _file_messages(self, summary: McapSummary, topics: list[str] | None,
                       start_ns: int | None, end_ns: int | None) -> Iterator[BagMessage]:
        indexed = summary.chunk_indexes and all(
            ci.message_index_length > 0 for ci in summary.chunk_indexes)
        reading = _indexed_messages if indexed else _linear_messages
        try:
            yield from reading(summary, topics, start_ns, end_ns)
        except BagError as exc:
            if str(exc).startswith(str(summary.path)):
                raise
            raise BagError(f'{summary.path}: {exc}') from None
        except (struct.error, ValueError, EOFError, OSError) as exc:
            raise BagError(
                f'{summary.path}: corrupt chunk: {type(exc).__name__} {exc}') from None
        except Exception as exc:  # the mcap package's own errors (McapError and kin)
            raise BagError(
                f'{summary.path}: corrupt chunk: {type(exc).__name__} {exc}') from None

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc_info: object) -> None:
        pass


def definition_text(path: pathlib.Path, schema: fmt.SchemaRecord) -> str:
    """Return a schema's text, checked: UTF-8, and (ros2msg) parsed as the decoder will."""
    try:
        text = schema.data.decode('utf-8')
    except UnicodeDecodeError:
        raise UnknownMessageTypeError(
            f"{path}: schema '{schema.name}' is not UTF-8 text") from None
    if schema.encoding == 'ros2msg':
        from mcap_ros2._dynamic import generate_dynamic
        try:
            # The vendored parser also prints its complaint; the error below says it once.
            with contextlib.redirect_stderr(io.StringIO()):
                parsed = generate_dynamic(schema.name, text)
        except Exception as exc:  # the vendored parser raises its own error classes
            raise UnknownMessageTypeError(
                f"{path}: schema '{schema.name}' does not parse: {type(exc).__name__}: "
                f"{str(exc).splitlines()[0] if str(exc) else ''}") from None
        if schema.name not in parsed:
            raise UnknownMessageTypeError(
                f"{path}: schema '{schema.name}' does not define {schema.name}")
    return text


def _linear_messages(summary: McapSummary, topics: list[str] | None, start_ns: int | None,
                     end_ns: int | None) -> Iterator[BagMessage]:
    """Read through the mcap package (files without message indexes)."""
    from mcap.reader import make_reader
    with open(summary.path, 'rb') as stream:
        reader = make_reader(stream)
        for schema, channel, msg in reader.iter_messages(
                topics=topics, starting_at=start_ns, ending_before=end_ns,
                log_time_order=True):
            yield BagMessage(channel.topic, schema.name, msg.log_time, msg.publish_time,
                             bytes(msg.data), msg.sequence)


_MESSAGE_HEAD = struct.Struct('<HIQQ')


def _indexed_messages(summary: McapSummary, topics: list[str] | None, start_ns: int | None,
                      end_ns: int | None) -> Iterator[BagMessage]:
    """
    Merge chunks by their message indexes, decoding one message at a time.

    A chunk is opened (read and decompressed) only when its first message is due, and each
    message is decoded only when it is next, so the cost per message stays small and even:
    a replay at 1 kHz never stalls to unpack a whole chunk.
    """
    wanted = {cid for cid, ch in summary.channels.items()
              if topics is None or ch.topic in topics}
    names = {cid: (summary.channels[cid].topic,
                   summary.schemas[summary.channels[cid].schema_id].name) for cid in wanted}
    lo = -1 if start_ns is None else start_ns
    hi = 1 << 64 if end_ns is None else end_ns
    heap: list = []
    for ci in summary.chunk_indexes:
        if ci.message_end_time >= lo and ci.message_start_time < hi and \
                wanted & set(ci.message_index_offsets):
            # (time, kind 0 = chunk opens before its own messages, file offset, ...)
            heap.append((ci.message_start_time, 0, ci.chunk_start_offset, 0, ci))
    heapq.heapify(heap)
    chunks: dict[int, memoryview] = {}
    pending: dict[int, int] = {}    # messages of an open chunk still in the heap
    with open(summary.path, 'rb') as stream:
        while heap:
            t, kind, chunk_at, offset, item = heapq.heappop(heap)
            if kind == 0:
                chunks[chunk_at] = _open_chunk(stream, item, summary.path)
                pending[chunk_at] = 0
                for cid in sorted(wanted & set(item.message_index_offsets)):
                    for when, where in _read_message_index(stream,
                                                           item.message_index_offsets[cid]):
                        if lo <= when < hi:
                            heapq.heappush(heap, (when, 1, chunk_at, where, cid))
                            pending[chunk_at] += 1
                continue
            records = chunks[chunk_at]
            pending[chunk_at] -= 1
            if not pending[chunk_at]:
                del chunks[chunk_at], pending[chunk_at]   # keep only open chunks in memory
            if records[offset] != fmt.Op.MESSAGE:
                raise BagError(f'{summary.path}: message index points at no message record')
            length = int.from_bytes(records[offset + 1:offset + 9], 'little')
            cid, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(
                records, offset + 9)
            if cid != item:
                raise BagError(f'{summary.path}: message index and message disagree')
            topic, type_name = names[cid]
            yield BagMessage(topic, type_name, log_time, publish_time,
                             bytes(records[offset + 9 + 22:offset + 9 + length]), sequence)


def _open_chunk(stream: IO[bytes], index, path: pathlib.Path) -> memoryview:
    at = index.chunk_start_offset
    stream.seek(at)
    data = stream.read(index.chunk_length)
    if len(data) != index.chunk_length or len(data) < 9 or data[0] != fmt.Op.CHUNK:
        raise BagError(f'{path}: chunk index points past the file or at no chunk (byte {at})')
    try:
        return memoryview(fmt.chunk_records(fmt.parse_chunk(memoryview(data)[9:])))
    except BagError as exc:
        raise BagError(f'{path}: chunk at byte {at}: {exc} (run: info --verify {path})') \
            from None


def _read_message_index(stream: IO[bytes], offset: int) -> Iterator[tuple[int, int]]:
    stream.seek(offset)
    head = stream.read(15)
    if len(head) != 15 or head[0] != fmt.Op.MESSAGE_INDEX:
        raise BagError(f'{getattr(stream, "name", "?")}: message index offset {offset} points '
                       'at no message index')
    size = int.from_bytes(head[11:15], 'little')
    return struct.iter_unpack('<QQ', stream.read(size))


def _human_size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n} {unit}' if unit == 'B' else f'{n:.1f} {unit}'
        n /= 1024
    return f'{n} B'


def _stamp(ns: int) -> str:
    try:
        when = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    except (ValueError, OverflowError, OSError):
        return f'out of calendar range ({ns / 1e9:.9f})'
    return f'{when:%b %d %Y %H:%M:%S}.{ns // 1_000_000 % 1000:03d} UTC ({ns / 1e9:.9f})'


def format_info(reader: BagReader) -> str:
    """
    Describe a bag the way ``ros2 bag info`` does.

    :param reader: the open bag.
    :return: the text, several lines.
    """
    meta = reader.metadata
    compressions = sorted({c for s in reader.summaries for c in s.chunk_compressions})
    lines = [
        f'Files:             {meta.relative_file_paths[0]}',
        *[f'                   {p}' for p in meta.relative_file_paths[1:]],
        f'Bag size:          {_human_size(reader.size)}',
        f'Storage id:        {meta.storage_identifier}',
        f'ROS Distro:        {meta.ros_distro}',
        f'Chunk compression: {", ".join(c or "none" for c in compressions) or "none"}',
        f'Duration:          {meta.duration_ns / 1e9:.9f}s',
        f'Start:             {_stamp(meta.starting_time_ns)}',
        f'End:               {_stamp(meta.starting_time_ns + meta.duration_ns)}',
        f'Messages:          {meta.message_count}',
    ]
    topics = sorted(meta.topics_with_message_count, key=lambda t: t.topic_metadata.name)
    prefix = 'Topic information: '
    for i, t in enumerate(topics):
        tm = t.topic_metadata
        lines.append(f'{prefix if i == 0 else " " * len(prefix)}Topic: {tm.name} | '
                     f'Type: {tm.type_name} | Count: {t.message_count} | '
                     f'Serialization Format: {tm.serialization_format}')
    if not topics:
        lines.append(prefix)
    return '\n'.join(lines)
