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
import re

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
    """
    What one damaged (or intact) file still holds.

    :param dropped: byte ranges ``(start, end, why)`` of the file that were not usable.
    :param lost: channel id -> (what was lost, messages not kept): a channel whose own record
        (or its schema's) was in a dropped range.
    :param summary_messages: the message count of the file's summary, when its CRC checks.
    :param summary_chunks: the chunk offsets its chunk indexes list, when its CRC checks.
    :param recovered: what was taken from the summary instead of the data section.
    """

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
    dropped: list[tuple[int, int, str]] = field(default_factory=list)
    lost: dict[int, tuple[str, int]] = field(default_factory=dict)
    summary_messages: int | None = None
    summary_chunks: tuple[int, ...] | None = None
    recovered: list[str] = field(default_factory=list)
    chunk_offsets: list[int] = field(default_factory=list)

    @property
    def dropped_bytes(self) -> int:
        """Bytes of the data section that were not usable (0 for an intact file)."""
        return sum(end - start for start, end, _ in self.dropped)

    def damage(self) -> str | None:
        """Return one line on what was dropped or recovered (None if nothing was)."""
        if not (self.dropped or self.lost or self.recovered):
            return None
        parts = [f'kept {self.chunks} chunks ({len(self.messages)} messages)']
        if self.dropped:
            shown = ', '.join(f'{a}-{b} ({why})' for a, b, why in self.dropped[:6])
            more = f' and {len(self.dropped) - 6} more' if len(self.dropped) > 6 else ''
            parts.append(f'dropped {self.dropped_bytes} bytes in {len(self.dropped)} '
                         f'range(s): {shown}{more}')
        if self.summary_messages is not None and self.summary_chunks is not None:
            kept = set(self.chunk_offsets)
            parts.append(f'the summary lists {len(self.summary_chunks)} chunks and '
                         f'{self.summary_messages} messages: '
                         f'{sum(1 for c in self.summary_chunks if c not in kept)} chunks and '
                         f'{max(0, self.summary_messages - len(self.messages))} messages lost')
        elif self.dropped:
            parts.append('no usable summary to count what they held')
        for cid in sorted(self.lost):
            what, n = self.lost[cid]
            parts.append(f'{n} messages of channel {cid} not kept: {what}')
        parts.extend(self.recovered)
        return '; '.join(parts)


def _take_records(records, schemas, channels, messages) -> None:
    for op, _, body in records:
        if op == fmt.Op.SCHEMA:
            s = fmt.parse_schema(body)
            schemas.setdefault(s.schema_id, s)
        elif op == fmt.Op.CHANNEL:
            c = fmt.parse_channel(body)
            channels.setdefault(c.channel_id, c)
        elif op == fmt.Op.MESSAGE:
            messages.append(fmt.parse_message(body))


def _summary(view: memoryview, start: int, out: Salvage) -> tuple[int, dict, dict]:
    """
    Read the summary section, if the file has one whose CRC checks.

    :return: the end of the data section (the file size if unknown), and the summary's
        schemas and channels (empty if it has none or is not trusted).
    """
    schemas: dict[int, fmt.SchemaRecord] = {}
    channels: dict[int, fmt.ChannelRecord] = {}
    try:
        found = fmt.read_footer(view)
    except BagError:
        found = None
    if found is None:
        return len(view), schemas, channels
    at, footer = found
    if footer.summary_crc == 0 or not start <= footer.summary_start <= at:
        return len(view), schemas, channels     # nothing vouches for the footer's offsets
    if fmt.summary_crc(view, at, footer) != footer.summary_crc:
        out.recovered.append('summary CRC mismatch: summary not used')
        return len(view), schemas, channels
    if footer.summary_start == 0:
        return at, schemas, channels
    messages = None
    chunk_starts = []
    try:
        for op, _, body in fmt.RecordScanner(view, footer.summary_start, at):
            if op == fmt.Op.SCHEMA:
                rec = fmt.parse_schema(body)
                schemas[rec.schema_id] = rec
            elif op == fmt.Op.CHANNEL:
                rec = fmt.parse_channel(body)
                channels[rec.channel_id] = rec
            elif op == fmt.Op.STATISTICS:
                messages = fmt.parse_statistics(body).message_count
            elif op == fmt.Op.CHUNK_INDEX:
                chunk_starts.append(fmt.parse_chunk_index(body).chunk_start)
    except BagError:
        out.recovered.append('summary records malformed: summary not used')
        return len(view), {}, {}
    if messages is not None:
        out.summary_messages = messages
        out.summary_chunks = tuple(chunk_starts)
    return footer.summary_start, schemas, channels


def salvage_file(path: str | os.PathLike) -> Salvage:
    """
    Read every usable record of an MCAP file, skipping damaged stretches.

    A record is used when its content fits its length exactly (a chunk: it decompresses,
    its CRC matches, its records add up). After one that does not, or that is cut off, the
    walk resynchronises on the next record that checks (:func:`fmt.find_record`), so one
    flipped bit costs one chunk, not the rest of the file. Schemas and channels missing
    from the data section are taken from the summary when its CRC checks.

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
    view = memoryview(buf)
    out = Salvage(path, size, good_bytes=start)
    limit, summary_schemas, summary_channels = _summary(view, start, out)
    pos = start
    while pos < limit:
        why, op, end = fmt.frame(view, pos, limit)
        if why is None and op == fmt.Op.FOOTER:
            break
        records = None
        if why is None:
            body = view[pos + 9:end]
            try:
                records = fmt.check_record(op, body)
            except BagError as exc:
                kind = fmt.Op(op).name.lower().replace('_', ' ') \
                    if op in fmt.Op.__members__.values() else f'opcode {op:#04x}'
                why = f'{kind}: {exc}'
        if why is not None:
            nxt = fmt.find_record(view, pos + 1, limit)
            out.dropped.append((pos, nxt, why))
            pos = nxt
            continue
        if op == fmt.Op.CHUNK:
            chunk = fmt.parse_chunk(body)
            _take_records(fmt.RecordScanner(records), out.schemas, out.channels, out.messages)
            if out.chunks == 0:
                out.compression = chunk.compression or 'none'
            out.chunks += 1
            out.chunk_offsets.append(pos)
        elif op == fmt.Op.METADATA:
            name, entries = fmt.parse_metadata(body)
            if name == 'rosbag2' and 'serialized_metadata' in entries:
                try:
                    out.rosbag2 = from_dict(yaml.safe_load(entries['serialized_metadata']))
                except (BagError, yaml.YAMLError):
                    pass   # a bad copy of the metadata costs nothing: rebuilt
        elif op == fmt.Op.DATA_END:
            out.complete = True
        else:
            _take_records([(op, pos, body)], out.schemas, out.channels, out.messages)
        pos = out.good_bytes = end
        if out.complete:
            break
    if not out.complete:
        out.stop_reason = out.dropped[-1][2] if out.dropped and out.dropped[-1][1] == limit \
            else 'file ends without data end record'
    _merge_summary(out, summary_schemas, summary_channels)
    # Keep only messages whose channel survived.
    kept = [m for m in out.messages if m.channel_id in out.channels]
    for m in out.messages:
        if m.channel_id not in out.channels:
            what, n = out.lost.get(m.channel_id, ('its channel record was lost', 0))
            out.lost[m.channel_id] = (what, n + 1)
    out.orphans = len(out.messages) - len(kept)
    out.messages = kept
    return out


def _merge_summary(out: Salvage, schemas: dict, channels: dict) -> None:
    """Prefer the summary's (CRC-checked) schemas and channels; fill in the missing ones."""
    for kind, found, copies in (('schema', out.schemas, schemas),
                                ('channel', out.channels, channels)):
        missing = sorted(k for k in copies if k not in found)
        differ = sorted(k for k in copies if k in found and found[k] != copies[k])
        found.update(copies)
        if missing:
            out.recovered.append(f'{kind} {", ".join(map(str, missing))} taken from the '
                                 'summary (lost in the data section)')
        if differ:
            out.recovered.append(f'{kind} {", ".join(map(str, differ))} differs from its '
                                 'summary copy: the summary (CRC checked) is used')


@dataclass(frozen=True)
class FileRepair:
    """The outcome for one file (``damage``: one line on what was dropped, or None)."""

    name: str
    messages: int
    chunks: int
    dropped_bytes: int
    stop_reason: str | None
    skipped: str | None = None
    damage: str | None = None


@dataclass(frozen=True)
class RepairReport:
    """The outcome of :func:`repair_bag`."""

    bag_dir: pathlib.Path
    backup_dir: pathlib.Path | None
    files: tuple[FileRepair, ...]
    metadata: BagMetadata
    source_dir: pathlib.Path | None = None

    def summary(self) -> str:
        """Return a short human-readable account, several lines."""
        lines = [f'repaired {self.bag_dir}: {self.metadata.message_count} messages in '
                 f'{len(self.metadata.relative_file_paths)} file(s)']
        for f in self.files:
            if f.skipped:
                lines.append(f'  {f.name}: skipped ({f.skipped})')
                continue
            tail = f'; dropped {f.dropped_bytes} bytes: {f.stop_reason}' if f.dropped_bytes \
                and f.stop_reason else (f'; dropped {f.dropped_bytes} bytes'
                                        if f.dropped_bytes else '')
            lines.append(f'  {f.name}: {f.messages} messages from {f.chunks} chunks{tail}')
        if self.backup_dir is not None:
            lines.append(f'  originals kept in {self.backup_dir}')
        return '\n'.join(lines)

    def warnings(self) -> list[str]:
        """Return one line per damaged file: what was kept and dropped (counts, bytes)."""
        where = self.source_dir or self.bag_dir
        return [f'{where / f.name}: {f.damage}' for f in self.files if f.damage]


_SPLIT = re.compile(r'^(.*)_(\d+)\.mcap$')


def _one_recording(files: list[pathlib.Path]) -> bool:
    """Whether file names say these are the split files of one recording (``X_<k>.mcap``)."""
    stems = {m.group(1) if (m := _SPLIT.match(p.name)) else None for p in files}
    return len(stems) == 1 and None not in stems


def _mcap_files(bag_dir: pathlib.Path) -> list[pathlib.Path]:
    try:
        found = [p for p in bag_dir.glob('*.mcap') if p.is_file()]
    except OSError as exc:
        raise BagError(f'{bag_dir}: cannot list: {exc.strerror}') from None
    return sorted(found, key=lambda p: (file_index(p.name), p.name))


def _bag_files(bag_dir: pathlib.Path) -> tuple[list[pathlib.Path], BagMetadata | None]:
    """
    Return the files of the bag in a directory, in split order, and its old metadata.

    The files are those ``metadata.yaml`` lists, followed by later splits of the same
    recording it does not know yet (a recorder killed after a split). Without metadata, the
    ``.mcap`` files count as one bag only when their names say they are one recording's
    splits (``X_0.mcap``, ``X_1.mcap``, ...).

    :raises BagError: the directory holds ``.mcap`` files that are not one bag.
    """
    old = None
    try:
        old = read_metadata_file(bag_dir)
    except BagError:
        pass
    found = _mcap_files(bag_dir)
    if old is not None:
        listed = list(dict.fromkeys(bag_dir / r for r in old.relative_file_paths
                                    if (bag_dir / r).is_file()))
        extra = [p for p in found if p not in listed]
        if listed and extra and not _one_recording(listed + extra):
            foreign = [p.name for p in extra if not _one_recording(listed + [p])]
            if foreign:
                raise BagError(
                    f'{bag_dir}: {", ".join(foreign)} not part of the bag {METADATA_FILE} '
                    f'describes; repair it alone: repair {bag_dir / foreign[0]} -o NEW_DIR')
        if listed:
            return listed + extra, old
    if len(found) > 1 and not _one_recording(found):
        raise BagError(
            f'{bag_dir}: {len(found)} .mcap files ({", ".join(p.name for p in found)}) and no '
            f"{METADATA_FILE} naming them as one bag's split files; repair one of them: "
            f'repair {bag_dir / found[0].name} -o NEW_DIR')
    return found, old


def _settle(salvages: list[Salvage]) -> None:
    """
    Find a schema for each channel whose schema record was lost, else drop its messages.

    The schema comes from the channel of the same topic in another file of the bag; the
    messages of a channel left without one are dropped and reported.
    """
    by_topic = {}
    for s in salvages:
        for ch in s.channels.values():
            if ch.schema_id in s.schemas:
                by_topic.setdefault(ch.topic, (s, s.schemas[ch.schema_id]))
    for s in salvages:
        for cid in sorted(s.channels):
            ch = s.channels[cid]
            if ch.schema_id == 0 or ch.schema_id in s.schemas:
                continue
            if ch.topic in by_topic:
                other, schema = by_topic[ch.topic]
                s.schemas[ch.schema_id] = fmt.SchemaRecord(
                    ch.schema_id, schema.name, schema.encoding, schema.data)
                s.recovered.append(f'schema of {ch.topic} taken from {other.path.name}')
                continue
            del s.channels[cid]
            n = sum(1 for m in s.messages if m.channel_id == cid)
            s.messages = [m for m in s.messages if m.channel_id != cid]
            s.lost[cid] = (f'{ch.topic} (its schema record was lost)', n)


def repair_bag(path: str | os.PathLike, output: str | os.PathLike | None = None,
               compression: str | None = None) -> RepairReport:
    """
    Make a bag whose recorder died, or whose files are damaged, readable.

    See the module docstring for where the result goes. A directory must hold one bag (see
    :func:`_bag_files`); a file path repairs the bag it belongs to, or, when its directory
    holds no such bag, that file alone (then ``output`` is required if other ``.mcap``
    files share its directory).

    :param path: the bag directory (or one of its ``.mcap`` files).
    :param output: write the repaired bag to this new directory instead of in place.
    :param compression: chunk compression of the new files (default: as the originals).
    :return: what was recovered.
    :raises BagError: no MCAP files, files that are not one bag, a file that is not a ROS 2
        MCAP, nothing recoverable, an existing backup or output directory, or a write
        failure.
    """
    path = pathlib.Path(path)
    if not os.path.lexists(path):
        raise BagError(f'{path}: no such file or directory')
    named = path.is_file()
    bag_dir = path.parent if named else path
    if not bag_dir.is_dir():
        raise BagError(f'{path}: not a bag directory')
    if compression is not None and compression not in fmt.COMPRESSIONS:
        raise BagError(f"unknown compression '{compression}' "
                       f"(choose from {', '.join(fmt.COMPRESSIONS)})")
    if named:
        try:
            files, old = _bag_files(bag_dir)
        except BagError:
            files, old = [], None
        if path.resolve() not in [f.resolve() for f in files]:
            others = [p for p in _mcap_files(bag_dir) if p.resolve() != path.resolve()]
            if others and output is None:
                raise BagError(f'{path}: its directory holds other .mcap files '
                               f'({", ".join(p.name for p in others)}) of no bag it belongs '
                               f'to; repair it into a new bag: repair {path} -o NEW_DIR')
            files, old = [path], None
    else:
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
            salvages.append(salvage_file(file))
        except TruncatedHeaderError:
            # A crash right after a split leaves the newest file empty or cut inside its
            # header: nothing to recover there. Anywhere else the bag is not one we wrote.
            if i == len(files) - 1 and len(files) > 1:
                skipped.append(FileRepair(file.name, 0, 0, file.stat().st_size, None,
                                          skipped='empty or cut inside its header'))
                continue
            raise
    _settle(salvages)
    for s in salvages:
        # Repair restores structure; a file of non-ROS topics is not a bag to restore.
        check_channel_types(s.path, s.schemas, s.channels)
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
                                  None if s.complete else s.stop_reason, damage=s.damage()))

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
    return RepairReport(out_dir, backup, tuple(reports + skipped), meta, bag_dir)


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
