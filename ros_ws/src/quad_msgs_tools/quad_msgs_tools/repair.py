"""
Repair of a bag whose recorder died: salvage every complete record, rebuild every index.

A killed recorder leaves MCAP files that end mid-record, without summary or footer, and no
``metadata.yaml``. :func:`salvage_file` walks such a file record by record from the header
on, opening chunks (checking their CRC), and stops at the first record that is cut off or
does not decode; everything before it is kept. :func:`repair_bag` then writes each file anew
with the bag writer's layout (chunks in log-time order with their message indexes,
statistics, summary, summary offsets, a ``rosbag2`` metadata record) and a matching
``metadata.yaml``. Unlike ``ros2 bag reindex``, which only rewrites ``metadata.yaml`` from
files that must already be indexed, this rebuilds the message indexes themselves.

Where the result goes: by default the bag is repaired *in place*: the repaired files take the
original names, and the originals (and any old ``metadata.yaml``) are moved into
``<bag>/unrepaired/``, which rosbag2 tools ignore. Nothing is deleted; a second repair
refuses to run while that backup exists. With ``output`` the originals stay untouched and a
new bag directory is written instead.

Each file's messages are held in memory while it is rewritten (a file is bounded by the
recorder's split size, if one was set).
"""

from dataclasses import dataclass, field
import os
import pathlib

import yaml

from quad_msgs_tools import mcap_format as fmt
from quad_msgs_tools.errors import BagError, BagExistsError, BagWriteError, TruncatedHeaderError
from quad_msgs_tools.metadata import (
    BagMetadata, FileInformation, from_dict, METADATA_FILE, read_metadata_file,
    serialized_metadata, TopicInformation, TopicMetadata, write_metadata_file)
from quad_msgs_tools.qos import load_profiles
from quad_msgs_tools.reader import check_channel_types, open_ros2_mcap
from quad_msgs_tools.writer import file_index, McapFileWriter

BACKUP_DIR = 'unrepaired'


@dataclass
class Salvage:
    """What one damaged (or intact) file still holds."""

    path: pathlib.Path
    size: int
    schemas: dict[int, fmt.SchemaRecord] = field(default_factory=dict)
    channels: dict[int, fmt.ChannelRecord] = field(default_factory=dict)
    messages: list[fmt.MessageRecord] = field(default_factory=list)
    chunks: int = 0
    compression: str = 'none'
    rosbag2: BagMetadata | None = None
    complete: bool = False
    stop_reason: str | None = None
    good_bytes: int = 0
    orphans: int = 0

    @property
    def dropped_bytes(self) -> int:
        """Bytes after the last usable record (0 for a file that reached its data end)."""
        return 0 if self.complete else self.size - self.good_bytes


def _take_records(records, schemas, channels, messages) -> None:
    for op, _, body in records:
        if op == fmt.Op.SCHEMA:
            s = fmt.parse_schema(body)
            schemas[s.schema_id] = s
        elif op == fmt.Op.CHANNEL:
            c = fmt.parse_channel(body)
            channels[c.channel_id] = c
        elif op == fmt.Op.MESSAGE:
            messages.append(fmt.parse_message(body))


def salvage_file(path: str | os.PathLike) -> Salvage:
    """
    Read every complete record of an MCAP file, stopping at the first incomplete one.

    :param path: the file.
    :return: the salvaged content.
    :raises NotAnMcapError: empty, bad magic, or cut off inside the header.
    :raises ProfileError: not a ``ros2`` profile file.
    """
    path = pathlib.Path(path)
    stream, size, _, start = open_ros2_mcap(path)
    with stream:
        stream.seek(0)
        buf = stream.read()
        out = Salvage(path, size, good_bytes=start)
        scanner = fmt.RecordScanner(buf, start)
        for op, offset, body in scanner:
            try:
                if op == fmt.Op.CHUNK:
                    # A chunk counts only whole: decoded, CRC checked, records complete.
                    chunk = fmt.parse_chunk(body)
                    records = fmt.chunk_records(chunk)
                    inner = fmt.RecordScanner(records)
                    schemas, channels, messages = {}, {}, []
                    _take_records(inner, schemas, channels, messages)
                    if inner.stop_reason is not None:
                        raise BagError(f'chunk records cut off ({inner.stop_reason})')
                    out.schemas.update(schemas)
                    out.channels.update(channels)
                    out.messages.extend(messages)
                    if out.chunks == 0:
                        out.compression = chunk.compression or 'none'
                    out.chunks += 1
                elif op == fmt.Op.METADATA:
                    name, entries = fmt.parse_metadata(body)
                    if name == 'rosbag2' and 'serialized_metadata' in entries:
                        try:
                            out.rosbag2 = from_dict(
                                yaml.safe_load(entries['serialized_metadata']))
                        except (BagError, yaml.YAMLError):
                            pass   # a bad copy of the metadata costs nothing: rebuilt
                elif op == fmt.Op.DATA_END:
                    out.complete = True
                elif op == fmt.Op.FOOTER:
                    break
                else:
                    _take_records([(op, offset, body)], out.schemas, out.channels,
                                  out.messages)
            except BagError as exc:
                out.stop_reason = f'record at byte {offset} unusable: {exc}'
                break
            out.good_bytes = offset + 9 + len(body)
            if out.complete:
                break
        if out.stop_reason is None and not out.complete:
            out.stop_reason = scanner.stop_reason or 'file ends without data end record'
    # Keep only messages whose channel (and that channel's schema) survived.
    known = {cid for cid, c in out.channels.items()
             if c.schema_id == 0 or c.schema_id in out.schemas}
    kept = [m for m in out.messages if m.channel_id in known]
    out.orphans = len(out.messages) - len(kept)
    out.messages = kept
    return out


@dataclass(frozen=True)
class FileRepair:
    """The outcome for one file."""

    name: str
    messages: int
    chunks: int
    dropped_bytes: int
    stop_reason: str | None
    skipped: str | None = None


@dataclass(frozen=True)
class RepairReport:
    """The outcome of :func:`repair_bag`."""

    bag_dir: pathlib.Path
    backup_dir: pathlib.Path | None
    files: tuple[FileRepair, ...]
    metadata: BagMetadata

    def summary(self) -> str:
        """Return a short human-readable account, several lines."""
        lines = [f'repaired {self.bag_dir}: {self.metadata.message_count} messages in '
                 f'{len(self.metadata.relative_file_paths)} file(s)']
        for f in self.files:
            if f.skipped:
                lines.append(f'  {f.name}: skipped ({f.skipped})')
                continue
            tail = f'; dropped {f.dropped_bytes} bytes: {f.stop_reason}' if f.dropped_bytes \
                else ''
            lines.append(f'  {f.name}: {f.messages} messages from {f.chunks} chunks{tail}')
        if self.backup_dir is not None:
            lines.append(f'  originals kept in {self.backup_dir}')
        return '\n'.join(lines)


def _bag_files(bag_dir: pathlib.Path) -> tuple[list[pathlib.Path], BagMetadata | None]:
    old = None
    try:
        old = read_metadata_file(bag_dir)
    except BagError:
        pass
    files = sorted((p for p in bag_dir.glob('*.mcap') if p.is_file()),
                   key=lambda p: (file_index(p.name), p.name))
    if old is not None:
        listed = [bag_dir / r for r in old.relative_file_paths if (bag_dir / r).is_file()]
        # Files the metadata does not know (written after it) come after the listed ones.
        files = listed + [p for p in files if p not in listed]
    return files, old


def repair_bag(path: str | os.PathLike, output: str | os.PathLike | None = None,
               compression: str | None = None) -> RepairReport:
    """
    Make a bag whose recorder died readable (see the module docstring for where it goes).

    :param path: the bag directory (or one of its ``.mcap`` files).
    :param output: write the repaired bag to this new directory instead of in place.
    :param compression: chunk compression of the new files (default: as the originals).
    :return: what was recovered.
    :raises BagError: no MCAP files, a file that is not a ROS 2 MCAP, nothing recoverable,
        an existing backup or output directory, or a write failure.
    """
    path = pathlib.Path(path)
    if not os.path.lexists(path):
        raise BagError(f'{path}: no such file or directory')
    bag_dir = path.parent if path.is_file() else path
    if not bag_dir.is_dir():
        raise BagError(f'{path}: not a bag directory')
    if compression is not None and compression not in fmt.COMPRESSIONS:
        raise BagError(f"unknown compression '{compression}' "
                       f"(choose from {', '.join(fmt.COMPRESSIONS)})")
    files, old = _bag_files(bag_dir)
    if not files:
        raise BagError(f'{bag_dir}: no .mcap files to repair')
    out_dir = bag_dir if output is None else pathlib.Path(output)
    backup = bag_dir / BACKUP_DIR if output is None else None
    if backup is not None and os.path.lexists(backup):
        raise BagExistsError(f'{backup} exists (the backup of an earlier repair); move it away '
                             f'or repair with --output')
    if output is not None and os.path.lexists(out_dir):
        raise BagExistsError(f'{out_dir} already exists; choose another output')

    salvages: list[Salvage] = []
    skipped: list[FileRepair] = []
    for i, file in enumerate(files):
        try:
            salvage = salvage_file(file)
            # Repair restores structure; a file of non-ROS topics is not a bag to restore.
            check_channel_types(file, salvage.schemas, salvage.channels)
            salvages.append(salvage)
        except TruncatedHeaderError:
            # A crash right after a split leaves the newest file empty or cut inside its
            # header: nothing to recover there. Anywhere else the bag is not one we wrote.
            if i == len(files) - 1 and len(files) > 1:
                skipped.append(FileRepair(file.name, 0, 0, file.stat().st_size, None,
                                          skipped='empty or cut inside its header'))
                continue
            raise
    if not any(s.channels for s in salvages):
        raise BagError(f'{bag_dir}: nothing to recover (no complete topic records)')

    custom = dict(old.custom_data) if old else {}
    distro = old.ros_distro if old and old.ros_distro else ''
    for s in salvages:
        if s.rosbag2 is not None:
            custom = dict(s.rosbag2.custom_data)
            distro = s.rosbag2.ros_distro or distro

    if output is not None:
        try:
            out_dir.mkdir(parents=True)
        except OSError as exc:
            raise BagWriteError(f'cannot create {out_dir}: {exc.strerror}') from None

    topics: dict[str, TopicMetadata] = {}
    counts: dict[str, int] = {}
    infos: list[FileInformation] = []
    written: list[tuple[pathlib.Path, pathlib.Path]] = []
    reports: list[FileRepair] = []
    for s in salvages:
        final = out_dir / s.path.name
        tmp = final.with_name(final.name + '.repairing') if output is None else final
        _register_topics(s, topics)
        info = _rewrite(s, tmp, compression or s.compression, topics, counts, infos, custom,
                        distro or 'jazzy')
        infos.append(info)
        written.append((tmp, final))
        reports.append(FileRepair(s.path.name, len(s.messages), s.chunks, s.dropped_bytes,
                                  None if s.complete else s.stop_reason))

    meta = _bag_metadata(topics, counts, infos, custom, distro or 'jazzy')
    if output is None:
        try:
            backup.mkdir()
            for file in files:
                os.replace(file, backup / file.name)
            if (bag_dir / METADATA_FILE).exists():
                os.replace(bag_dir / METADATA_FILE, backup / METADATA_FILE)
            for tmp, final in written:
                os.replace(tmp, final)
        except OSError as exc:
            raise BagWriteError(f'cannot move files in {bag_dir}: {exc.strerror}') from None
    try:
        write_metadata_file(out_dir, meta)
    except OSError as exc:
        raise BagWriteError(f'cannot write {out_dir / METADATA_FILE}: {exc.strerror}') from None
    return RepairReport(out_dir, backup, tuple(reports + skipped), meta)


def _register_topics(s: Salvage, topics: dict[str, TopicMetadata]) -> None:
    for cid in sorted(s.channels):
        ch = s.channels[cid]
        if ch.topic in topics:
            continue
        schema = s.schemas.get(ch.schema_id)
        try:
            profiles = load_profiles(ch.metadata.get('offered_qos_profiles', ''))
        except ValueError:
            profiles = ()
        topics[ch.topic] = TopicMetadata(
            ch.topic, schema.name if schema else '', ch.message_encoding, profiles,
            ch.metadata.get('topic_type_hash', ''))


def _bag_metadata(topics: dict[str, TopicMetadata], counts: dict[str, int],
                  infos: list[FileInformation], custom: dict[str, str],
                  distro: str) -> BagMetadata:
    counted = [f for f in infos if f.message_count]
    start = min((f.starting_time_ns for f in counted), default=0)
    end = max((f.starting_time_ns + f.duration_ns for f in counted), default=0)
    return BagMetadata(
        duration_ns=end - start, starting_time_ns=start,
        message_count=sum(f.message_count for f in infos),
        topics_with_message_count=tuple(TopicInformation(t, counts.get(n, 0))
                                        for n, t in topics.items()),
        relative_file_paths=tuple(f.path for f in infos), files=tuple(infos),
        custom_data=custom, ros_distro=distro)


def _rewrite(s: Salvage, target: pathlib.Path, compression: str,
             topics: dict[str, TopicMetadata], counts: dict[str, int],
             infos: list[FileInformation], custom: dict[str, str],
             distro: str) -> FileInformation:
    if compression not in fmt.COMPRESSIONS:
        compression = 'none'
    try:
        stream = open(target, 'xb', buffering=0)
    except OSError as exc:
        raise BagWriteError(f'cannot create {target}: {exc.strerror}') from None
    try:
        with stream:
            writer = McapFileWriter(stream, compression=compression, chunk_interval_s=None)
            schema_ids = {}
            for sid in sorted(s.schemas):
                sc = s.schemas[sid]
                schema_ids[sid] = writer.add_schema(sc.name, sc.encoding, sc.data)
            channel_ids = {}
            for cid in sorted(s.channels):
                ch = s.channels[cid]
                channel_ids[cid] = writer.add_channel(
                    ch.topic, schema_ids.get(ch.schema_id, 0), ch.message_encoding, ch.metadata)
            # Stable sort: equal log times keep their file order.
            ordered = sorted(s.messages, key=lambda m: m.log_time)
            for m in ordered:
                writer.add_message(channel_ids[m.channel_id], m.log_time, m.publish_time,
                                   m.data, m.sequence)
                topic = s.channels[m.channel_id].topic
                counts[topic] = counts.get(topic, 0) + 1
            writer.flush_chunk()
            info = FileInformation(
                target.name.removesuffix('.repairing'),
                ordered[0].log_time if ordered else 0,
                ordered[-1].log_time - ordered[0].log_time if ordered else 0, len(ordered))
            meta = _bag_metadata(topics, counts, infos + [info], custom, distro)
            writer.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata(meta)})
            writer.finish()
    except OSError as exc:
        try:
            target.unlink()
        except OSError:
            pass
        raise BagWriteError(f'cannot write {target}: {exc.strerror or exc}') from None
    return info
