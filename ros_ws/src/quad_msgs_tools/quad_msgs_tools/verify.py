"""
Verification of a bag against itself: ``info --verify``.

Every record of every file is read: each chunk must decompress and match its CRC, the data
section CRC and the summary CRC must match where the writer stored them, the summary
(statistics, chunk indexes, message indexes, schemas, channels) must describe exactly what
the data section holds, and ``metadata.yaml`` must list the files and count their messages
as they are. Each problem is one line naming the file and the byte offset (or chunk).
"""

from dataclasses import dataclass, field
import os
import pathlib
import zlib

from quad_msgs_tools import mcap_format as fmt
from quad_msgs_tools.errors import BagError
from quad_msgs_tools.metadata import METADATA_FILE, read_metadata_file
from quad_msgs_tools.reader import check_channel_types, definition_text, open_ros2_mcap

# More problems than this in one file are summed up in one last line.
MAX_PROBLEMS_PER_FILE = 20


@dataclass
class _Chunk:
    offset: int
    length: int
    record: fmt.ChunkRecord
    entries: dict[int, list[tuple[int, int]]]
    index_length: int = 0


@dataclass
class FileCheck:
    """What one file holds, as counted from its data section."""

    path: pathlib.Path
    chunks: int = 0
    messages: int = 0
    topic_counts: dict[str, int] = field(default_factory=dict)
    topic_types: dict[str, str] = field(default_factory=dict)
    start_time: int = 0
    end_time: int = 0
    problems: list[str] = field(default_factory=list)
    damaged: bool = False

    def problem(self, text: str) -> None:
        """Note a problem; the file's name is prefixed."""
        self.problems.append(f'{self.path}: {text}')


@dataclass
class BagCheck:
    """The outcome of :func:`verify_bag`: problems of the bag, of each file, of its metadata."""

    files: list[FileCheck]
    problems: list[str]
    metadata_problems: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """Return every problem, one line each, capped per file."""
        out = list(self.problems)
        for f in self.files:
            out += f.problems[:MAX_PROBLEMS_PER_FILE]
            if len(f.problems) > MAX_PROBLEMS_PER_FILE:
                out.append(f'{f.path}: and {len(f.problems) - MAX_PROBLEMS_PER_FILE} more '
                           'problems')
        return out + self.metadata_problems

    def verified(self) -> str:
        """Return the line printed when there is no problem."""
        chunks = sum(f.chunks for f in self.files)
        messages = sum(f.messages for f in self.files)
        return (f'verified: {len(self.files)} file(s), {chunks} chunks (CRC checked), '
                f'{messages} messages; summary, indexes and {METADATA_FILE} match the data')


def _scan_data(check: FileCheck, view: memoryview, start: int, limit: int, data: dict) -> None:
    """Read the data section record by record; resynchronise after a bad one."""
    pos = start
    last_chunk = None
    while pos < limit:
        why, op, end = fmt.frame(view, pos, limit)
        records = None
        if why is None:
            if op == fmt.Op.FOOTER:
                check.problem(f'byte {pos}: footer inside the data section')
                return
            try:
                records = fmt.check_record(op, view[pos + 9:end])
            except BagError as exc:
                what = f'chunk {len(data["chunks"])}' if op == fmt.Op.CHUNK else \
                    f'record (opcode {op:#04x})'
                why = f'{what}: {exc}'
        if why is not None:
            nxt = fmt.find_record(view, pos + 1, limit)
            check.problem(f'bytes {pos}-{nxt}: {why}')
            check.damaged = True
            pos, last_chunk = nxt, None
            continue
        body = view[pos + 9:end]
        if op == fmt.Op.CHUNK:
            entries: dict[int, list[tuple[int, int]]] = {}
            for inner_op, offset, inner in fmt.RecordScanner(records):
                if inner_op == fmt.Op.MESSAGE:
                    m = fmt.parse_message(inner)
                    entries.setdefault(m.channel_id, []).append((m.log_time, offset))
                    data['messages'].append((m.channel_id, m.log_time))
                elif inner_op == fmt.Op.SCHEMA:
                    s = fmt.parse_schema(inner)
                    data['schemas'].setdefault(s.schema_id, s)
                elif inner_op == fmt.Op.CHANNEL:
                    c = fmt.parse_channel(inner)
                    data['channels'].setdefault(c.channel_id, c)
            last_chunk = _Chunk(pos, end - pos, fmt.parse_chunk(body), entries)
            data['chunks'][pos] = last_chunk
        elif op == fmt.Op.MESSAGE_INDEX:
            data['indexes'][pos] = fmt.parse_message_index(body)
            if last_chunk is not None:
                last_chunk.index_length += end - pos
        elif op == fmt.Op.SCHEMA:
            s = fmt.parse_schema(body)
            data['schemas'].setdefault(s.schema_id, s)
        elif op == fmt.Op.CHANNEL:
            c = fmt.parse_channel(body)
            data['channels'].setdefault(c.channel_id, c)
        elif op == fmt.Op.MESSAGE:
            m = fmt.parse_message(body)
            data['messages'].append((m.channel_id, m.log_time))
        elif op == fmt.Op.DATA_END:
            crc = fmt.parse_data_end(body)
            if crc and zlib.crc32(view[:pos]) != crc:
                check.problem(f'data section CRC mismatch (data end record at byte {pos})')
            data['data_end'] = pos
            return
        if op != fmt.Op.MESSAGE_INDEX:
            last_chunk = None if op != fmt.Op.CHUNK else last_chunk
        pos = end


def _summary(check: FileCheck, view: memoryview, at: int, footer: fmt.FooterRecord) -> dict:
    out = {'schemas': {}, 'channels': {}, 'statistics': None, 'chunk_indexes': []}
    if not footer.summary_start:
        check.problem(f'no summary section (footer at byte {at} names none)')
        return out
    scanner = fmt.RecordScanner(view, footer.summary_start, at)
    for op, pos, body in scanner:
        try:
            if op == fmt.Op.SCHEMA:
                s = fmt.parse_schema(body)
                out['schemas'][s.schema_id] = s
            elif op == fmt.Op.CHANNEL:
                c = fmt.parse_channel(body)
                out['channels'][c.channel_id] = c
            elif op == fmt.Op.STATISTICS:
                out['statistics'] = fmt.parse_statistics(body)
            elif op == fmt.Op.CHUNK_INDEX:
                out['chunk_indexes'].append(fmt.parse_chunk_index(body))
        except BagError as exc:
            check.problem(f'summary record at byte {pos} malformed: {exc}')
    if scanner.stop_reason is not None:
        check.problem(f'summary section: {scanner.stop_reason}')
    return out


def _compare(check: FileCheck, data: dict, summary: dict) -> None:
    stats = summary['statistics']
    counts: dict[int, int] = {}
    for cid, _ in data['messages']:
        counts[cid] = counts.get(cid, 0) + 1
    if stats is None:
        check.problem('summary has no statistics record')
    elif check.damaged:
        pass    # counts differ because of the damage already reported
    else:
        if stats.message_count != len(data['messages']):
            check.problem(f'statistics count {stats.message_count} messages, the data section '
                          f'holds {len(data["messages"])}')
        for cid in sorted(set(counts) | set(stats.channel_counts)):
            if counts.get(cid, 0) != stats.channel_counts.get(cid, 0):
                check.problem(f'statistics count {stats.channel_counts.get(cid, 0)} messages on '
                              f'channel {cid}, the data section holds {counts.get(cid, 0)}')
        if stats.chunk_count != len(data['chunks']):
            check.problem(f'statistics count {stats.chunk_count} chunks, the data section '
                          f'holds {len(data["chunks"])}')
        times = [t for _, t in data['messages']]
        if times and (stats.start_time, stats.end_time) != (min(times), max(times)):
            check.problem(f'statistics span {stats.start_time}-{stats.end_time} ns, the '
                          f'messages {min(times)}-{max(times)} ns')
    indexed = set()
    for n, ci in enumerate(summary['chunk_indexes']):
        chunk = data['chunks'].get(ci.chunk_start)
        if chunk is None:
            check.problem(f'chunk index {n} points at byte {ci.chunk_start}, where no intact '
                          'chunk starts')
            continue
        indexed.add(ci.chunk_start)
        rec = chunk.record
        if (ci.chunk_length, ci.compression, ci.compressed_size, ci.uncompressed_size) != (
                chunk.length, rec.compression, len(rec.records), rec.uncompressed_size):
            check.problem(f'chunk index {n} disagrees with the chunk at byte {ci.chunk_start} '
                          '(length, compression or sizes)')
        times = [t for entries in chunk.entries.values() for t, _ in entries]
        if times and (ci.start_time, ci.end_time) != (min(times), max(times)):
            check.problem(f'chunk index {n} spans {ci.start_time}-{ci.end_time} ns, the chunk '
                          f'at byte {ci.chunk_start} {min(times)}-{max(times)} ns')
        if ci.index_offsets and ci.index_length != chunk.index_length:
            check.problem(f'chunk index {n}: message indexes of {ci.index_length} bytes, '
                          f'{chunk.index_length} follow the chunk at byte {ci.chunk_start}')
        if ci.index_offsets or ci.index_length:
            for cid in sorted(set(chunk.entries) | set(ci.index_offsets)):
                where = ci.index_offsets.get(cid)
                found = data['indexes'].get(where) if where is not None else None
                if found is None or found[0] != cid:
                    check.problem(f'chunk at byte {ci.chunk_start}: no message index of '
                                  f'channel {cid} at the offset its chunk index gives')
                elif sorted(found[1]) != sorted(chunk.entries.get(cid, [])):
                    check.problem(f'message index at byte {where} (channel {cid}) lists '
                                  f'{len(found[1])} messages, the chunk at byte '
                                  f'{ci.chunk_start} holds {len(chunk.entries.get(cid, []))}')
    if summary['chunk_indexes'] or stats is not None:
        for offset in sorted(set(data['chunks']) - indexed):
            check.problem(f"chunk at byte {offset} is not in the summary's chunk indexes")
    for kind in ('schemas', 'channels'):
        for key, rec in summary[kind].items():
            if key in data[kind] and data[kind][key] != rec:
                check.problem(f'{kind[:-1]} {key} of the summary differs from its copy in the '
                              'data section')
            elif key not in data[kind]:
                check.problem(f'{kind[:-1]} {key} is in the summary only (not in the data '
                              'section)')


def verify_file(path: pathlib.Path) -> FileCheck:
    """
    Check one MCAP file against itself.

    :param path: the file.
    :return: its counts and problems.
    """
    check = FileCheck(path)
    try:
        stream, size, _, start = open_ros2_mcap(path)
    except BagError as exc:
        check.problems.append(str(exc))
        return check
    with stream:
        stream.seek(0)
        buf = stream.read()
    view = memoryview(buf)
    data = {'chunks': {}, 'indexes': {}, 'schemas': {}, 'channels': {}, 'messages': [],
            'data_end': None}
    try:
        found = fmt.read_footer(view)
    except BagError:
        found = None
    limit = size
    if found is None:
        check.problem('no footer at the end (the recording did not finish, or its end is '
                      'damaged: run repair)')
    else:
        at, footer = found
        if footer.summary_crc and fmt.summary_crc(view, at, footer) != footer.summary_crc:
            check.problem(f'summary CRC mismatch (footer at byte {at})')
        if not start <= (footer.summary_start or at) <= at:
            check.problem(f'footer at byte {at} gives summary start {footer.summary_start}, '
                          'outside the file')
            found = None
        else:
            limit = footer.summary_start or at
    _scan_data(check, view, start, limit, data)
    if data['data_end'] is None:
        check.problem('no data end record')
    if found is not None:
        _compare(check, data, _summary(check, view, *found))
    channels = dict(data['channels'])
    try:
        check_channel_types(path, data['schemas'], channels)
    except BagError as exc:
        check.problems.append(str(exc))
    for schema in data['schemas'].values():
        try:
            definition_text(path, schema)
        except BagError as exc:
            check.problems.append(str(exc))
    check.chunks = len(data['chunks'])
    check.messages = len(data['messages'])
    for cid, t in data['messages']:
        ch = channels.get(cid)
        if ch is None:
            check.problem(f'messages on channel {cid}, which has no channel record')
            channels[cid] = fmt.ChannelRecord(cid, 0, f'<channel {cid}>', '', {})
            ch = channels[cid]
        check.topic_counts[ch.topic] = check.topic_counts.get(ch.topic, 0) + 1
    for ch in channels.values():
        schema = data['schemas'].get(ch.schema_id)
        if schema is not None:
            check.topic_types[ch.topic] = schema.name
    times = [t for _, t in data['messages']]
    if times:
        check.start_time, check.end_time = min(times), max(times)
    return check


def verify_bag(path: str | os.PathLike) -> BagCheck:
    """
    Check a bag directory (or one ``.mcap`` file) against itself.

    :param path: the bag.
    :return: the problems found (none: the bag is verified).
    :raises BagError: the path does not exist.
    """
    path = pathlib.Path(path)
    problems: list[str] = []
    meta = None
    if path.is_dir():
        try:
            meta = read_metadata_file(path)
        except BagError as exc:
            problems.append(str(exc))
        found = sorted(p for p in path.glob('*.mcap') if p.is_file())
        if meta is not None:
            files = []
            for rel in meta.relative_file_paths:
                if path / rel in files:
                    problems.append(f'{path / METADATA_FILE}: lists {rel} twice')
                elif (path / rel).is_file():
                    files.append(path / rel)
                else:
                    problems.append(f'{path / rel}: listed in {METADATA_FILE} but missing')
            for p in found:
                if p not in files:
                    problems.append(f'{p}: not listed in {path / METADATA_FILE}')
        else:
            files = found
        if not found and not files:
            problems.append(f'{path}: no .mcap files')
    elif path.is_file():
        files = [path]
    elif os.path.lexists(path):
        raise BagError(f'{path}: not a file or directory')
    else:
        raise BagError(f'{path}: no such file or directory')
    checks = [verify_file(f) for f in files]
    after: list[str] = []
    if meta is not None and not any(c.damaged for c in checks):
        _compare_metadata(path / METADATA_FILE, meta, checks, after)
    return BagCheck(checks, problems, after)


def _compare_metadata(where: pathlib.Path, meta, checks: list[FileCheck],
                      problems: list[str]) -> None:
    total = sum(c.messages for c in checks)
    if meta.message_count != total:
        problems.append(f'{where}: message_count is {meta.message_count}, the files hold '
                        f'{total}')
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    for c in checks:
        for topic, n in c.topic_counts.items():
            counts[topic] = counts.get(topic, 0) + n
        types.update(c.topic_types)
    listed = {t.topic_metadata.name: t for t in meta.topics_with_message_count}
    for topic in sorted(set(listed) | set(counts)):
        info = listed.get(topic)
        if info is None:
            problems.append(f'{where}: topic {topic} is missing ({counts[topic]} messages in '
                            'the files)')
            continue
        if info.message_count != counts.get(topic, 0):
            problems.append(f'{where}: topic {topic} counts {info.message_count} messages, the '
                            f'files hold {counts.get(topic, 0)}')
        if topic in types and info.topic_metadata.type_name != types[topic]:
            problems.append(f'{where}: topic {topic} has type {info.topic_metadata.type_name}, '
                            f'the files {types[topic]}')
    by_name = {c.path.name: c for c in checks}
    for i, f in enumerate(meta.files):
        c = by_name.get(pathlib.Path(f.path).name)
        if c is None:
            continue
        if f.message_count != c.messages:
            problems.append(f'{where}: files[{i}] ({f.path}) counts {f.message_count} '
                            f'messages, the file holds {c.messages}')
        elif c.messages and (f.starting_time_ns, f.duration_ns) != (
                c.start_time, c.end_time - c.start_time):
            problems.append(f'{where}: files[{i}] ({f.path}) gives start {f.starting_time_ns} '
                            f'and duration {f.duration_ns} ns, the file holds '
                            f'{c.start_time} and {c.end_time - c.start_time}')
    counted = [c for c in checks if c.messages]
    if counted:
        start = min(c.start_time for c in counted)
        end = max(c.end_time for c in counted)
        if (meta.starting_time_ns, meta.duration_ns) != (start, end - start):
            problems.append(f'{where}: starting_time {meta.starting_time_ns} and duration '
                            f'{meta.duration_ns} ns, the files hold {start} and {end - start}')
