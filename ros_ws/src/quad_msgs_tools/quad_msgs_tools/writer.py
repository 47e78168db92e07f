"""
Write rosbag2-compatible MCAP: one file, or a bag directory with its metadata.yaml.

:class:`McapFileWriter` writes one file; :class:`BagWriter` a bag directory
(``<name>_0.mcap``, ``<name>_1.mcap``, ... and ``metadata.yaml``).

The files are what rosbag2 Jazzy's mcap storage plugin writes: profile ``ros2``; one schema
per message type (name ``pkg/msg/Type``, encoding ``ros2msg``, the concatenated ``.msg``
text); one channel per topic (encoding ``cdr``, metadata ``offered_qos_profiles`` and
``topic_type_hash``); messages with log time = receive time and publish time = source time;
chunks followed by their message indexes; a ``rosbag2`` metadata record holding the bag
metadata; a summary (schemas, channels, statistics, chunk and metadata indexes) with summary
offsets, footer and trailing magic.

Crash safety, which rosbag2 does not give: a chunk is closed, written and fsynced when it
fills *or* when it has been open for ``chunk_interval_s``, whichever comes first, and schema
and channel records go straight to the data section, outside chunks. A process killed at any
moment therefore leaves a file whose complete records hold everything received up to at
most ``chunk_interval_s`` before the kill; :mod:`quad_msgs_tools.repair` turns it into an
indexed file. A failed write (disk full, I/O error) truncates the file back to the last
complete record, so what is on disk stays readable.

The mcap package's own ``Writer`` was not used: it puts schemas and channels inside chunks,
counts messages into the statistics before their chunk is on disk, and cannot roll back a
failed chunk, which are exactly the properties crash safety needs.
"""

import dataclasses
import os
import pathlib
import re
import threading
import time
from typing import BinaryIO, Callable
import zlib

from quad_msgs_tools import __version__ as _version
from quad_msgs_tools import mcap_format as fmt
from quad_msgs_tools.errors import BagError, BagExistsError, BagWriteError, \
    UnknownMessageTypeError
from quad_msgs_tools.metadata import (
    BagMetadata, FileInformation, serialized_metadata, TopicInformation, TopicMetadata,
    write_metadata_file)
from quad_msgs_tools.msgdefs import message_definition, MessageDefinition, \
    type_description_hash
from quad_msgs_tools.qos import dump_profiles

LIBRARY = f'quad_msgs_tools {_version} (rosbag2_storage_mcap compatible)'
PROFILE = 'ros2'
# The mcap C++ library's default chunk size, which rosbag2 keeps.
DEFAULT_CHUNK_SIZE = 768 * 1024


def _check_chunk_options(compression: str, chunk_size: int,
                         chunk_interval_s: float | None) -> None:
    """Check the chunking options shared by the file and bag writers (one-line BagError)."""
    if compression not in fmt.COMPRESSIONS:
        raise BagError(f"unknown compression '{compression}' "
                       f"(choose from {', '.join(fmt.COMPRESSIONS)})")
    if chunk_size <= 0:
        raise BagError(f'chunk size must be positive, got {chunk_size}')
    if chunk_interval_s is not None and chunk_interval_s <= 0:
        raise BagError(f'chunk interval must be positive, got {chunk_interval_s}')


@dataclasses.dataclass
class _OpenChunk:
    pieces: list = dataclasses.field(default_factory=list)
    size: int = 0
    start_time: int = 0
    end_time: int = 0
    count: int = 0
    opened_at: float = 0.0
    index: dict = dataclasses.field(default_factory=dict)    # channel id -> [(time, offset)]

    def clear(self) -> None:
        self.pieces.clear()
        self.index.clear()
        self.size = self.count = self.start_time = self.end_time = 0


class McapFileWriter:
    """
    Writes one chunked, indexed MCAP file; not thread safe (:class:`BagWriter` locks).

    :param stream: a seekable binary stream positioned at 0 (a file opened unbuffered, or a
        ``BytesIO`` for in-memory bags).
    :param compression: chunk compression, ``none``, ``zstd`` or ``lz4``.
    :param chunk_size: close a chunk once its uncompressed records exceed this many bytes.
    :param chunk_interval_s: close a chunk once it has been open this long (None: never).
    :param fsync: fsync after every chunk (only for streams with a file descriptor).
    :param clock: monotonic time source in seconds, for the chunk interval.
    :param profile: the Header profile.
    :param library: the Header library string.
    :param chunk_crc: store the CRC32 of each chunk's records (repair checks it).
    """

    def __init__(self, stream: BinaryIO, *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, chunk_interval_s: float | None = 0.5,
                 fsync: bool = True, clock: Callable[[], float] = time.monotonic,
                 profile: str = PROFILE, library: str = LIBRARY,
                 chunk_crc: bool = True) -> None:
        _check_chunk_options(compression, chunk_size, chunk_interval_s)
        self._stream = stream
        self._compression = compression
        self._chunk_size = chunk_size
        self._chunk_interval = chunk_interval_s
        self._clock = clock
        self._chunk_crc = chunk_crc
        try:
            self._fd = stream.fileno() if fsync else None
        except (AttributeError, OSError, ValueError):
            self._fd = None
        self._pos = 0
        self._schemas: dict[str, int] = {}
        self._schema_records: list[bytes] = []
        self._channels: dict[str, int] = {}
        self._channel_records: list[bytes] = []
        self._chunk = _OpenChunk()
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self.message_count = 0
        self.channel_counts: dict[int, int] = {}
        self.start_time = 0
        self.end_time = 0
        self.broken: BaseException | None = None
        self.finished = False
        self._write(fmt.MAGIC + fmt.header(profile, library))

    # -- low level --------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        if self.broken is not None:
            raise BagWriteError(f'earlier write failed: {self.broken}')
        view = memoryview(data)
        try:
            while view:
                n = self._stream.write(view)
                if n is None:   # a non-blocking raw stream wrote nothing; not ours to handle
                    raise OSError('write would block')
                view = view[n:]
            if hasattr(self._stream, 'flush'):
                self._stream.flush()
        except OSError as exc:
            self.broken = exc
            self._rollback()
            raise
        self._pos += len(data)

    def _rollback(self) -> None:
        """Cut a partly written record off, so the file ends on a record boundary."""
        try:
            self._stream.truncate(self._pos)
            self._stream.seek(self._pos)
        except (OSError, ValueError):
            pass

    def _sync(self) -> None:
        if self._fd is not None:
            try:
                os.fsync(self._fd)
            except OSError as exc:
                self.broken = exc
                raise

    # -- content ----------------------------------------------------------------------------
    @property
    def size(self) -> int:
        """Bytes in the file so far, counting the open chunk's uncompressed records."""
        return self._pos + self._chunk.size

    @property
    def pending_counts(self) -> dict[int, int]:
        """Messages per channel in the open chunk (not on disk yet)."""
        return {cid: len(entries) for cid, entries in self._chunk.index.items()}

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """
        Write a schema once per name.

        :param name: e.g. ``sensor_msgs/msg/JointState``.
        :param encoding: ``ros2msg``.
        :param data: the definition text, UTF-8.
        :return: its id (1, 2, ...).
        """
        if name in self._schemas:
            return self._schemas[name]
        schema_id = len(self._schemas) + 1
        rec = fmt.schema(schema_id, name, encoding, data)
        self._write(rec)
        self._schemas[name] = schema_id
        self._schema_records.append(rec)
        return schema_id

    def add_channel(self, topic: str, schema_id: int, message_encoding: str,
                    metadata: dict[str, str]) -> int:
        """
        Write a channel once per topic.

        :param topic: the topic name.
        :param schema_id: from :meth:`add_schema`.
        :param message_encoding: ``cdr``.
        :param metadata: channel metadata.
        :return: its id (1, 2, ...).
        """
        if topic in self._channels:
            return self._channels[topic]
        channel_id = len(self._channels) + 1
        rec = fmt.channel(channel_id, schema_id, topic, message_encoding, metadata)
        self._write(rec)
        self._channels[topic] = channel_id
        self._channel_records.append(rec)
        return channel_id

    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes,
                    sequence: int = 0) -> None:
        """
        Add a message to the open chunk; closes the chunk when it is full or old.

        :param channel_id: from :meth:`add_channel`.
        :param log_time: receive time, ns.
        :param publish_time: source time, ns.
        :param data: the serialized (CDR) message.
        :param sequence: a per-channel counter (rosbag2 writes 0).
        :raises OSError: closing the chunk failed; the chunk's messages are lost, the file
            is cut back to the previous chunk.
        """
        if self.broken is not None:
            raise BagWriteError(f'earlier write failed: {self.broken}')
        chunk = self._chunk
        if chunk.count == 0:
            chunk.opened_at = self._clock()
            chunk.start_time = chunk.end_time = log_time
        elif log_time < chunk.start_time:
            chunk.start_time = log_time
        elif log_time > chunk.end_time:
            chunk.end_time = log_time
        rec = fmt.message(channel_id, sequence, log_time, publish_time, data)
        chunk.index.setdefault(channel_id, []).append((log_time, chunk.size))
        chunk.pieces.append(rec)
        chunk.size += len(rec)
        chunk.count += 1
        if chunk.size >= self._chunk_size or self._chunk_is_old():
            self.flush_chunk()

    def _chunk_is_old(self) -> bool:
        return (self._chunk_interval is not None and self._chunk.count > 0
                and self._clock() - self._chunk.opened_at >= self._chunk_interval)

    def tick(self) -> bool:
        """
        Close the open chunk if it has been open for the chunk interval; call this often.

        :return: whether a chunk was written.
        """
        if self._chunk_is_old():
            self.flush_chunk()
            return True
        return False

    def flush_chunk(self) -> None:
        """Write the open chunk (if any) and its message indexes, then fsync."""
        chunk = self._chunk
        if chunk.count == 0:
            return
        records = b''.join(chunk.pieces)
        compressed = fmt.compress(self._compression, records)
        name = fmt.compression_name(self._compression)
        crc = zlib.crc32(records) if self._chunk_crc else 0
        chunk_rec = fmt.chunk(chunk.start_time, chunk.end_time, len(records), crc, name,
                              compressed)
        chunk_start = self._pos
        index_start = chunk_start + len(chunk_rec)
        offsets = {}
        index_recs = []
        pos = index_start
        for channel_id in sorted(chunk.index):
            entries = sorted(chunk.index[channel_id])
            rec = fmt.message_index(channel_id, entries)
            offsets[channel_id] = pos
            pos += len(rec)
            index_recs.append(rec)
        index_bytes = b''.join(index_recs)
        try:
            self._write(chunk_rec + index_bytes)
            self._sync()
        except OSError as exc:
            # Nothing of this chunk counts as written (fsync may have failed after the
            # write): cut it off; its messages stay in the open chunk for discard_chunk().
            self.broken = exc
            self._pos = chunk_start
            self._rollback()
            raise
        counts = self.pending_counts
        start, end, count = chunk.start_time, chunk.end_time, chunk.count
        chunk.clear()
        # Counted only now that the chunk is on disk, so a summary written after a failure
        # describes exactly what the file holds.
        self._chunk_indexes.append(fmt.chunk_index(
            start, end, chunk_start, len(chunk_rec), offsets, len(index_bytes), name,
            len(compressed), len(records)))
        if self.message_count == 0:
            self.start_time, self.end_time = start, end
        else:
            self.start_time = min(self.start_time, start)
            self.end_time = max(self.end_time, end)
        self.message_count += count
        for cid, n in counts.items():
            self.channel_counts[cid] = self.channel_counts.get(cid, 0) + n

    def add_metadata(self, name: str, entries: dict[str, str]) -> None:
        """
        Write a metadata record in the data section (after closing the open chunk).

        :param name: e.g. ``rosbag2``.
        :param entries: string key-value pairs.
        """
        self.flush_chunk()
        offset = self._pos
        rec = fmt.metadata(name, entries)
        self._write(rec)
        self._metadata_indexes.append(fmt.metadata_index(offset, len(rec), name))

    def discard_chunk(self) -> dict[int, int]:
        """
        Drop the open chunk (after a failure).

        :return: messages dropped per channel.
        """
        counts = self.pending_counts
        self._chunk.clear()
        return counts

    def finish(self) -> None:
        """Close the open chunk and write data end, summary, summary offsets, footer, magic."""
        self.flush_chunk()
        self._write(fmt.data_end(0))
        summary_start = self._pos
        groups = [
            (fmt.Op.SCHEMA, self._schema_records),
            (fmt.Op.CHANNEL, self._channel_records),
            (fmt.Op.STATISTICS, [fmt.statistics(
                self.message_count, len(self._schemas), len(self._channels), 0,
                len(self._metadata_indexes), len(self._chunk_indexes), self.start_time,
                self.end_time, dict(sorted(self.channel_counts.items())))]),
            (fmt.Op.CHUNK_INDEX, self._chunk_indexes),
            (fmt.Op.METADATA_INDEX, self._metadata_indexes),
        ]
        summary = bytearray()
        group_offsets = []
        for op, recs in groups:
            if not recs:
                continue
            start = summary_start + len(summary)
            for rec in recs:
                summary += rec
            group_offsets.append(fmt.summary_offset(op, start,
                                                    summary_start + len(summary) - start))
        summary_offset_start = summary_start + len(summary)
        for rec in group_offsets:
            summary += rec
        footer = fmt.footer_without_crc(summary_start, summary_offset_start)
        crc = zlib.crc32(footer, zlib.crc32(summary))
        self._write(bytes(summary) + footer + crc.to_bytes(4, 'little') + fmt.MAGIC)
        self._sync()
        self.finished = True


_SUFFIX = re.compile(r'_(\d+)\.mcap$')


def file_index(name: str) -> int:
    """
    Return the split index of a bag file name (``run_3.mcap`` -> 3; -1 if none).

    :param name: the file name.
    :return: the index.
    """
    match = _SUFFIX.search(name)
    return int(match.group(1)) if match else -1


@dataclasses.dataclass
class _FileStats:
    path: str
    count: int = 0
    start: int = 0
    end: int = 0

    def add(self, t: int, n: int = 1) -> None:
        if self.count == 0:
            self.start = self.end = t
        else:
            self.start = min(self.start, t)
            self.end = max(self.end, t)
        self.count += n

    def info(self) -> FileInformation:
        return FileInformation(self.path, self.start, self.end - self.start, self.count)


class BagWriter:
    """
    Writes a rosbag2 bag directory; thread safe (one lock around every call).

    :param bag_dir: the directory to create; it must not exist.
    :param compression: chunk compression, ``none``, ``zstd`` or ``lz4``.
    :param chunk_size: bytes of records per chunk at most.
    :param chunk_interval_s: the longest a chunk stays open (bounds the loss on a crash).
    :param max_file_size: start a new file once the current one reaches this many bytes
        (0: never).
    :param max_file_duration_ns: start a new file once the current one spans this much log
        time (0: never).
    :param custom_data: ``custom_data`` of the bag metadata.
    :param ros_distro: ``ros_distro`` of the metadata (default ``$ROS_DISTRO`` or jazzy).
    :param fsync: fsync each chunk.
    :param clock: monotonic time source in seconds, for the chunk interval.
    :param definitions: type name -> schema (tests substitute their own).
    :param type_hashes: type name -> RIHS01 hash, used when a topic comes without one.
    :raises BagExistsError: the directory exists.
    :raises BagWriteError: it cannot be created.
    """

    def __init__(self, bag_dir: str | os.PathLike, *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, chunk_interval_s: float | None = 0.5,
                 max_file_size: int = 0, max_file_duration_ns: int = 0,
                 custom_data: dict[str, str] | None = None, ros_distro: str | None = None,
                 fsync: bool = True, clock: Callable[[], float] = time.monotonic,
                 definitions: Callable[[str], MessageDefinition] = message_definition,
                 type_hashes: Callable[[str], str] = type_description_hash) -> None:
        self.path = pathlib.Path(bag_dir)
        if os.path.lexists(self.path):
            raise BagExistsError(f'{self.path} already exists; choose another name')
        if max_file_size < 0 or max_file_duration_ns < 0:
            raise BagError('split limits must not be negative')
        self._options = {'compression': compression, 'chunk_size': chunk_size,
                         'chunk_interval_s': chunk_interval_s, 'fsync': fsync, 'clock': clock}
        # Check the options before anything is created on disk.
        _check_chunk_options(compression, chunk_size, chunk_interval_s)
        self._max_size = max_file_size
        self._max_duration = max_file_duration_ns
        self._custom = dict(custom_data or {})
        self._distro = ros_distro or os.environ.get('ROS_DISTRO') or 'jazzy'
        self._definitions = definitions
        self._type_hashes = type_hashes
        self._lock = threading.RLock()
        self._topics: dict[str, TopicMetadata] = {}
        self._counts: dict[str, int] = {}
        self.lost: dict[str, int] = {}
        self.failure: str | None = None
        self._files: list[_FileStats] = []
        self._file: McapFileWriter | None = None
        self._stream: BinaryIO | None = None
        self._channel_ids: dict[str, int] = {}
        self._closed = False
        self.complete = False
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagExistsError(f'{self.path} already exists; choose another name') from None
        except OSError as exc:
            raise BagWriteError(f'cannot create {self.path}: {exc.strerror}') from None
        self._open_next_file()

    # -- files ------------------------------------------------------------------------------
    @property
    def file_paths(self) -> list[pathlib.Path]:
        """The bag's storage files so far."""
        return [self.path / f.path for f in self._files]

    def _open_next_file(self) -> None:
        name = f'{self.path.name}_{len(self._files)}.mcap'
        try:
            self._stream = open(self.path / name, 'xb', buffering=0)
        except OSError as exc:
            raise BagWriteError(f'cannot create {self.path / name}: {exc.strerror}') from None
        self._files.append(_FileStats(name))
        self._channel_ids = {}
        try:
            self._file = McapFileWriter(self._stream, **self._options)
        except OSError as exc:
            # Not even the header fits: this file holds nothing, so it is not part of the bag.
            self._stream.close()
            self._stream = None
            self._files.pop()
            try:
                os.unlink(self.path / name)
            except OSError:
                pass
            self.failure = f'cannot write {self.path / name}: {exc.strerror or exc}'
            raise BagWriteError(self.failure) from None
        try:
            for topic in self._topics.values():
                self._register(topic)
        except OSError as exc:
            self._fail(exc)

    def _register(self, topic: TopicMetadata) -> None:
        definition = self._definitions(topic.type_name)
        schema_id = self._file.add_schema(topic.type_name, definition.encoding,
                                          definition.text.encode('utf-8'))
        self._channel_ids[topic.name] = self._file.add_channel(
            topic.name, schema_id, topic.serialization_format,
            {'offered_qos_profiles': dump_profiles(topic.offered_qos_profiles),
             'topic_type_hash': topic.type_description_hash})

    def _metadata(self, files: list[_FileStats]) -> BagMetadata:
        infos = [f.info() for f in files]
        counted = [f for f in infos if f.message_count]
        start = min((f.starting_time_ns for f in counted), default=0)
        end = max((f.starting_time_ns + f.duration_ns for f in counted), default=0)
        return BagMetadata(
            duration_ns=end - start, starting_time_ns=start,
            message_count=sum(f.message_count for f in infos),
            topics_with_message_count=tuple(
                TopicInformation(t, self._counts.get(name, 0))
                for name, t in self._topics.items()),
            relative_file_paths=tuple(f.path for f in infos), files=tuple(infos),
            custom_data=dict(self._custom), ros_distro=self._distro)

    def _close_file(self) -> bool:
        """Finish the current file; returns whether its summary and footer were written."""
        file, stream = self._file, self._stream
        self._file = self._stream = None
        if file is None:
            return False
        complete = False
        try:
            if file.broken is not None:
                # Try the summary once more on the cut-back file: the truncation may have
                # freed enough space, and then the file is readable without repair.
                file.broken = None
                file.discard_chunk()
            file.add_metadata('rosbag2', {
                'serialized_metadata': serialized_metadata(self._metadata(self._files))})
            file.finish()
            complete = True
        except OSError as exc:
            if self.failure is None:
                self.failure = f'cannot write {self.file_paths[-1]}: {exc.strerror or exc}'
        finally:
            try:
                stream.close()
            except OSError:
                pass
        return complete

    def _fail(self, exc: OSError) -> None:
        path = self.file_paths[-1]
        self.failure = f'cannot write {path}: {exc.strerror or exc}'
        if self._file is not None:
            ids = {cid: topic for topic, cid in self._channel_ids.items()}
            for cid, n in self._file.discard_chunk().items():
                topic = ids.get(cid, '?')
                self.lost[topic] = self.lost.get(topic, 0) + n
                self._counts[topic] = self._counts.get(topic, 0) - n
        # Per-file counts must describe what is on disk.
        self._files[-1] = self._disk_stats(self._files[-1])
        raise BagWriteError(self.failure) from None

    def _disk_stats(self, stats: _FileStats) -> _FileStats:
        file = self._file
        if file is None:
            return stats
        out = _FileStats(stats.path)
        if file.message_count:
            out.count, out.start, out.end = file.message_count, file.start_time, file.end_time
        return out

    # -- public API -------------------------------------------------------------------------
    def add_topic(self, topic: TopicMetadata) -> TopicMetadata:
        """
        Declare a topic (idempotent); its schema and channel are written at once.

        :param topic: the topic; an empty ``type_description_hash`` is looked up (and stays
            empty if the type has no installed type description).
        :return: the topic as stored.
        :raises UnknownMessageTypeError: its type has no installed definition.
        :raises BagWriteError: writing failed.
        """
        with self._lock:
            if topic.name in self._topics:
                return self._topics[topic.name]
            self._definitions(topic.type_name)   # fail before the topic is half registered
            if not topic.type_description_hash:
                try:
                    type_hash = self._type_hashes(topic.type_name)
                except UnknownMessageTypeError:
                    type_hash = ''   # rosbag2 stores an empty hash when none is known
                topic = dataclasses.replace(topic, type_description_hash=type_hash)
            self._topics[topic.name] = topic
            self._counts.setdefault(topic.name, 0)
            if self.failure is None and self._file is not None:
                try:
                    self._register(topic)
                except OSError as exc:
                    self._fail(exc)
            return topic

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """
        Record one serialized message.

        :param topic: a topic declared with :meth:`add_topic`.
        :param data: the CDR bytes.
        :param log_time: receive time, ns since the epoch.
        :param publish_time: source time, ns (default: the log time).
        :param sequence: stored in the message record.
        :raises KeyError: the topic was not declared.
        :raises BagWriteError: writing failed (raised once; later messages count as lost).
        """
        with self._lock:
            if topic not in self._topics:
                raise KeyError(f'topic {topic} was not added to the bag')
            if self.failure is not None or self._closed:
                self.lost[topic] = self.lost.get(topic, 0) + 1
                return
            stats = self._files[-1]
            if stats.count and (
                    (self._max_size and self._file.size >= self._max_size)
                    or (self._max_duration and log_time - stats.start >= self._max_duration)):
                self._close_file()
                if self.failure is not None:
                    raise BagWriteError(self.failure)
                self._open_next_file()
                stats = self._files[-1]
            self._counts[topic] += 1
            stats.add(log_time)
            try:
                self._file.add_message(self._channel_ids[topic], log_time,
                                       log_time if publish_time is None else publish_time,
                                       data, sequence)
            except OSError as exc:
                # The message is in the chunk that failed: _fail counts it among the lost.
                self._fail(exc)

    def tick(self) -> None:
        """
        Close the open chunk if it is older than the chunk interval (call a few times a second).

        :raises BagWriteError: writing failed.
        """
        with self._lock:
            if self.failure is None and self._file is not None:
                try:
                    self._file.tick()
                except OSError as exc:
                    self._fail(exc)

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages recorded per topic (after a failure: those on disk)."""
        with self._lock:
            return dict(self._counts)

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        """The declared topics."""
        with self._lock:
            return dict(self._topics)

    def close(self) -> BagMetadata:
        """
        Finish the current file and write ``metadata.yaml`` (idempotent).

        After a write failure this still tries to leave a complete file and metadata
        (:attr:`complete` tells whether it managed); if not, the file ends on a record
        boundary and ``repair`` recovers it.

        :return: the bag metadata.
        """
        with self._lock:
            if self._closed:
                return self._metadata(self._files)
            self._closed = True
            complete = self._close_file()
            meta = self._metadata(self._files)
            try:
                write_metadata_file(self.path, meta)
            except OSError as exc:
                complete = False
                if self.failure is None:
                    self.failure = (f'cannot write {self.path / "metadata.yaml"}: '
                                    f'{exc.strerror or exc}')
            self.complete = complete
            return meta

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
