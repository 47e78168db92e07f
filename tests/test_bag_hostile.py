"""
Every bag tool on hostile bags: one line naming the file, a non-zero exit, never a traceback.

The bags are built in tmp_path from a small good bag written with the project's writer
(/joint_states and /a, several chunks), then damaged: corrupt schema text, a flipped bit in
the summary or in a chunk, a cut, random bytes, an empty file, a folder without .mcap, an
unreadable file, a zero-length chunk, a garbage metadata.yaml, one naming missing files, one
listing a file twice, one with a start time past the calendar, two unrelated recordings in
one folder.
"""

import os
import pathlib
import struct
import subprocess
import sys
import zlib

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bag_talker import ros_env, tool  # noqa: E402,I100
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'ros_ws' / 'src'
                       / 'quad_msgs_tools' / 'test'))
from bagfactory import joint_state_cdr, ManualClock  # noqa: E402,I100

DOMAIN = 66
NAME = 'hostile'


def good_bag(bag: pathlib.Path, definitions=None) -> pathlib.Path:
    """Write the small good bag: 4 chunks of 5 messages; return its file."""
    from quad_msgs_tools.metadata import TopicMetadata
    from quad_msgs_tools.writer import BagWriter
    clock = ManualClock()
    extra = {'definitions': definitions} if definitions else {}
    with BagWriter(bag, fsync=False, chunk_interval_s=1.0, clock=clock, **extra) as w:
        w.add_topic(TopicMetadata('/joint_states', 'sensor_msgs/msg/JointState'))
        w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
        for i in range(20):
            t = 1_000_000_000 + i * 1_000_000
            w.write('/joint_states', joint_state_cdr(i * 1_000_000, ['j0'], [0.1 * i]), t, t)
            if i % 5 == 4:
                clock.now += 1.0
                w.tick()
    return w.file_paths[0]


def footer_fields(data: bytes) -> tuple[int, int]:
    """Return (footer record offset, summary start) of a finished file."""
    at = len(data) - 8 - 29
    assert data[at] == 0x02
    return at, struct.unpack_from('<Q', data, at + 9)[0]


def make(kind: str, root: pathlib.Path) -> tuple[pathlib.Path, str]:
    """
    Build one hostile input.

    :return: (the path to give the tools, the name their errors must contain).
    """
    from quad_msgs_tools import mcap_format as fmt
    from quad_msgs_tools.msgdefs import MessageDefinition, message_definition
    bag = root / NAME
    file = bag / f'{NAME}_0.mcap'
    if kind == 'corrupt_schema_text':
        def broken(type_name):
            real = message_definition(type_name)
            if type_name != 'sensor_msgs/msg/JointState':
                return real
            return MessageDefinition(type_name, 'ros2msg', 'std_msgs/Header header\n'
                                     'string[ name\nfloat64[] position ]] x\n')
        good_bag(bag, definitions=broken)
        return bag, file.name
    good_bag(bag)
    data = bytearray(file.read_bytes())
    at, summary_start = footer_fields(bytes(data))
    if kind == 'flipped_summary':
        data[data.index(b'Header header', summary_start)] ^= 0x20
    elif kind == 'corrupt_chunk':
        from mcap.reader import make_reader
        with open(file, 'rb') as f:
            ci = make_reader(f).get_summary().chunk_indexes[1]
        data[ci.chunk_start_offset + ci.chunk_length - 5] ^= 0x04
    elif kind == 'truncated':
        del data[len(data) * 6 // 10:]
    elif kind == 'random_bytes':
        data = bytearray(os.urandom(4000))
    elif kind == 'empty_file':
        data = bytearray()
    elif kind == 'zero_length_chunk':
        # The second chunk index points at a chunk record with no body at all.
        from mcap.reader import make_reader
        with open(file, 'rb') as f:
            ci = make_reader(f).get_summary().chunk_indexes[1]
        start = ci.chunk_start_offset
        data[start:start + 9] = fmt.record(fmt.Op.CHUNK, b'')
        # Pad the rest of the old chunk as a harmless (skipped) attachment-free filler: a
        # metadata record of the right length keeps every later offset where it was.
        gap = ci.chunk_length - 9
        filler = fmt.metadata('', {'pad': 'x' * (gap - 9 - 4 - 4 - 4 - 4 - 3)})
        assert len(filler) == gap
        data[start + 9:start + ci.chunk_length] = filler
        crc_start = summary_start
        crc = zlib.crc32(bytes(data[crc_start:at + 9 + 16]))
        data[at + 9 + 16:at + 9 + 20] = struct.pack('<I', crc)
    elif kind == 'two_recordings':
        (bag / 'metadata.yaml').unlink()
        good_bag(root / 'other')
        file.rename(bag / 'first.mcap')
        (root / 'other' / 'other_0.mcap').rename(bag / 'second.mcap')
        return bag, NAME
    elif kind == 'metadata_lists_a_file_twice':
        meta = (bag / 'metadata.yaml').read_text()
        (bag / 'metadata.yaml').write_text(meta.replace(
            f'- {NAME}_0.mcap', f'- {NAME}_0.mcap\n  - {NAME}_0.mcap'))
        return bag, 'metadata.yaml'
    elif kind == 'absurd_start_time':
        meta = (bag / 'metadata.yaml').read_text()
        (bag / 'metadata.yaml').write_text(meta.replace(
            'nanoseconds_since_epoch: 1000000000', 'nanoseconds_since_epoch: 10000000000000000000'
            '0000', 1))
        return bag, 'metadata.yaml'
    elif kind == 'no_mcap':
        file.unlink()
        (bag / 'metadata.yaml').unlink()
        return bag, NAME
    elif kind == 'unreadable':
        file.chmod(0)
        return bag, file.name
    elif kind == 'garbage_metadata':
        (bag / 'metadata.yaml').write_bytes(b'\x00\xff: [[\n')
        return bag, 'metadata.yaml'
    elif kind == 'metadata_names_missing_files':
        meta = (bag / 'metadata.yaml').read_text()
        (bag / 'metadata.yaml').write_text(meta.replace(f'{NAME}_0.mcap', 'gone_0.mcap'))
        return bag, 'gone_0.mcap'
    file.write_bytes(bytes(data))
    return bag, file.name


# What each tool does with each input: 'error' (non-zero exit, the name in stderr) or 'ok'.
TOOLS = ('info', 'verify', 'repair', 'play', 'compare')
MATRIX = {
    'corrupt_schema_text': ('ok', 'error', 'ok', 'ok', 'error'),
    'flipped_summary': ('error', 'error', 'ok', 'error', 'error'),
    'corrupt_chunk': ('ok', 'error', 'ok', 'error', 'error'),
    'truncated': ('error', 'error', 'ok', 'error', 'error'),
    'random_bytes': ('error',) * 5,
    'empty_file': ('error',) * 5,
    'no_mcap': ('error',) * 5,
    'unreadable': ('error',) * 5,
    'zero_length_chunk': ('ok', 'error', 'ok', 'error', 'error'),
    'garbage_metadata': ('error', 'error', 'ok', 'error', 'error'),
    'metadata_names_missing_files': ('error', 'error', 'ok', 'error', 'error'),
    'two_recordings': ('error',) * 5,
    'metadata_lists_a_file_twice': ('error', 'error', 'ok', 'error', 'error'),
    'absurd_start_time': ('ok', 'error', 'ok', 'ok', 'error'),
}
READABLE_FOR_COMPARE = {('absurd_start_time', 'compare')}
# Replaying a bag that opens starts DDS (then fails, or plays, mid-way).
DDS = {(k, 'play') for k, row in MATRIX.items() if row[0] == 'ok'}


def command(name: str, path: pathlib.Path, tmp_path: pathlib.Path) -> list:
    if name == 'verify':
        return tool('info', path, '--verify')
    if name == 'repair':
        return tool('repair', path, '--output', tmp_path / 'repaired')
    if name == 'compare':
        return tool('compare', path, '--out', tmp_path / 'comparison', '--quiet')
    return tool(name, path)


def cases():
    out = []
    for kind in sorted(MATRIX):
        for i, name in enumerate(TOOLS):
            marks = [pytest.mark.dds] if (kind, name) in DDS else []
            if name == 'compare':
                marks.append(pytest.mark.slow)    # it imports the engine and its plots
            if kind == 'unreadable':
                marks.append(pytest.mark.skipif(os.geteuid() == 0,
                                                reason='root reads unreadable files'))
            out.append(pytest.param(kind, name, MATRIX[kind][i], marks=marks,
                                    id=f'{kind}-{name}'))
    return out


@pytest.mark.parametrize('kind, name, expected', cases())
def test_hostile_bag(tmp_path, kind, name, expected):
    path, named = make(kind, tmp_path)
    result = subprocess.run(command(name, path, tmp_path), capture_output=True, text=True,
                            timeout=120, env=ros_env(DOMAIN))
    assert 'Traceback' not in result.stderr + result.stdout, result.stderr
    if expected == 'ok':
        assert result.returncode == 0, result.stderr
        return
    assert result.returncode != 0, result.stdout
    errors = [line for line in result.stderr.splitlines() if ': error: ' in line]
    # compare reads a bag that opens fine to the end, then says the run (the bag) lacks the
    # energy topic the metrics need: that names the bag, not the damaged metadata.
    assert errors and (named in errors[0] or (kind, name) in READABLE_FOR_COMPARE
                       and f'run {NAME}: its record lacks' in errors[0]), result.stderr
    assert all(named in line or NAME in line for line in errors), result.stderr
    if name != 'verify':
        assert len(result.stderr.splitlines()) == 1, result.stderr


@pytest.mark.slow
def test_the_good_bag_passes_info_verify_and_repair(tmp_path):
    good_bag(tmp_path / NAME)
    for name in ('info', 'verify', 'repair'):
        result = subprocess.run(command(name, tmp_path / NAME, tmp_path), capture_output=True,
                                text=True, timeout=120, env=ros_env(DOMAIN))
        assert result.returncode == 0 and 'Traceback' not in result.stderr, result.stderr
    verify = subprocess.run(command('verify', tmp_path / 'repaired', tmp_path),
                            capture_output=True, text=True, timeout=60, env=ros_env(DOMAIN))
    assert verify.returncode == 0 and 'chunks (CRC checked), 20 messages' in verify.stdout
    # It has no energy topic: compare says so naming the run (the bag), no traceback.
    result = subprocess.run(command('compare', tmp_path / NAME, tmp_path), capture_output=True,
                            text=True, timeout=120, env=ros_env(DOMAIN))
    assert result.returncode == 2 and f'run {NAME}: its record lacks' in result.stderr


def test_repair_says_on_stderr_what_it_kept_and_dropped(tmp_path):
    path, _ = make('corrupt_chunk', tmp_path)
    result = subprocess.run(command('repair', path, tmp_path), capture_output=True, text=True,
                            timeout=60, env=ros_env(DOMAIN))
    assert result.returncode == 0, result.stderr
    [line] = result.stderr.splitlines()
    assert line.startswith(f'repair: warning: {path / (NAME + "_0.mcap")}: kept 3 chunks '
                           '(15 messages); dropped ')
    assert 'the summary lists 4 chunks and 20 messages: 1 chunks and 5 messages lost' in line
    assert 'repaired' in result.stdout


def test_repair_refuses_two_recordings_listing_them(tmp_path):
    path, _ = make('two_recordings', tmp_path)
    result = subprocess.run(command('repair', path, tmp_path), capture_output=True, text=True,
                            timeout=60, env=ros_env(DOMAIN))
    assert result.returncode == 2 and result.stderr.count('\n') == 1
    assert '2 .mcap files (first.mcap, second.mcap) and no metadata.yaml' in result.stderr
    named = subprocess.run(tool('repair', path / 'second.mcap', '-o', tmp_path / 'one'),
                           capture_output=True, text=True, timeout=60, env=ros_env(DOMAIN))
    assert named.returncode == 0, named.stderr
    verify = subprocess.run(command('verify', tmp_path / 'one', tmp_path), capture_output=True,
                            text=True, timeout=60, env=ros_env(DOMAIN))
    assert verify.returncode == 0 and ', 20 messages;' in verify.stdout
