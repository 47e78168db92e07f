"""
The bag commands as a user runs them.

Every bad input gives one line on stderr, exit status 2 and no traceback; SIGINT closes a
recording; a full disk stops it and leaves what was written readable.
"""

import os
import pathlib
import resource
import shutil
import signal
import subprocess
import sys
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bag_talker import (  # noqa: E402,I100
    ROBOT_DESCRIPTION, ros_env, run_tool, talker_command, tool, TOPICS, wait_for_line)
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'ros_ws' / 'src'
                       / 'quad_msgs_tools' / 'test'))
from bagfactory import cdr_string, foreign_mcap, STRING, string_bag  # noqa: E402,I100

ERROR_DOMAIN, SIGINT_DOMAIN, DISK_DOMAIN = 63, 64, 67


def good_bag(path, type_name=STRING):
    # One String 'x' at log time 1; the type need not be installed.
    string_bag(path, times=(1,), type_name=type_name, text='x', definition='string data\n')


def make_input(kind: str, root: pathlib.Path) -> pathlib.Path:
    """Create one malformed (or unusual) input; return the path to give the tools."""
    bag = root / kind
    bag.mkdir()
    file = bag / f'{kind}_0.mcap'
    if kind == 'empty_file':
        file.write_bytes(b'')
    elif kind == 'truncated_header':
        file.write_bytes(b'\x89MCAP0\r\n\x01\x40\x00\x00\x00\x00\x00\x00\x00\x04\x00')
    elif kind == 'random_bytes':
        file.write_bytes(os.urandom(10_000))
    elif kind == 'wrong_profile':
        foreign_mcap(file, profile='ros1')
    elif kind == 'no_schema':
        foreign_mcap(file, schema=None)
    elif kind == 'missing_metadata':
        shutil.rmtree(bag)
        good_bag(bag)
        os.unlink(bag / 'metadata.yaml')
        return bag
    elif kind == 'uninstalled_type':
        shutil.rmtree(bag)
        good_bag(bag, 'ghost_msgs/msg/Ghost')
        return bag
    return file


# What each tool makes of each input: an error message fragment, or None for success.
MATRIX = {
    'empty_file': ('empty file', 'empty file', 'empty file'),
    'truncated_header': ('truncated inside the MCAP header',) * 3,
    'random_bytes': ('not an MCAP file (bad magic)',) * 3,
    'wrong_profile': ("MCAP profile is 'ros1', not a ROS 2 bag",) * 3,
    'no_schema': ('has no schema (unknown message type)',) * 3,
    # A bag without metadata.yaml is exactly what repair is for.
    'missing_metadata': ('no metadata.yaml (was the recorder killed? run: repair',) * 2
    + (None,),
    # Inspecting and repairing need no message classes; replaying does.
    'uninstalled_type': (None, "message type 'ghost_msgs/msg/Ghost' is not installed", None),
}


@pytest.mark.parametrize('kind', sorted(MATRIX))
@pytest.mark.parametrize('tool_index, name', [(0, 'info'), (1, 'play'), (2, 'repair')])
def test_malformed_inputs(tmp_path, kind, tool_index, name):
    path = make_input(kind, tmp_path)
    result = run_tool(name, path, '--output', tmp_path / 'out') if name == 'repair' \
        else run_tool(name, path, env=ros_env(ERROR_DOMAIN))
    expected = MATRIX[kind][tool_index]
    assert 'Traceback' not in result.stderr + result.stdout
    if expected is None:
        assert result.returncode == 0, result.stderr
        return
    assert result.returncode == 2
    assert result.stderr.endswith('\n') and result.stderr.count('\n') == 1, result.stderr
    assert result.stderr.startswith(f'{name}: error: ') and expected in result.stderr


@pytest.mark.parametrize('args, message', [
    (['info', '/no/such/bag'], 'no such file or directory'),
    (['play', 'BAG', '--rate', '0'], '--rate must be positive'),
    (['play', 'BAG', '--topics', 'nope'], 'has no topic /nope'),
    (['record', '--compression', 'gzip'], "invalid choice: 'gzip'"),
    (['record', '-o', 'BAG'], 'already exists; choose another name'),
    (['record', '-o', 'FILE/bag'], 'cannot create'),
    (['record', '-o', 'x', '--name', 'y'], 'either --output or --name'),
    (['record', '--exclude', '('], 'is not a regular expression'),
    (['repair', 'BAG', '--compression', 'rar'], "invalid choice: 'rar'"),
])
def test_bad_arguments(tmp_path, args, message):
    good_bag(tmp_path / 'bag')
    (tmp_path / 'file').write_text('')
    args = [str(a).replace('BAG', str(tmp_path / 'bag')).replace('FILE', str(tmp_path / 'file'))
            for a in args]
    result = subprocess.run(tool(*args), capture_output=True, text=True, timeout=60,
                            env=ros_env(ERROR_DOMAIN), cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count('\n') == 1 and message in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr


def start_recorder(bag, env, *extra, **popen):
    proc = subprocess.Popen(tool('record', '-o', bag, *extra), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **popen)
    return proc


@pytest.mark.dds
def test_sigint_closes_the_bag_with_the_latched_message(tmp_path):
    from quad_msgs_tools.reader import BagReader
    env = ros_env(SIGINT_DOMAIN)
    bag = tmp_path / 'latched'
    talker = subprocess.Popen(talker_command(tmp_path / 't.json', 30, latched=True), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_for_line(talker, 'talker: publishing', 30)
        # Started after the latched message went out: transient local QoS still gets it.
        recorder = start_recorder(bag, env, '--topics', 'robot_description')
        deadline = time.monotonic() + 30
        while not (bag / 'latched_0.mcap').exists() or BagWriterProbe.count(bag) < 1:
            assert time.monotonic() < deadline and recorder.poll() is None
            time.sleep(0.1)
        recorder.send_signal(signal.SIGINT)
        out, err = recorder.communicate(timeout=30)
    finally:
        talker.send_signal(signal.SIGTERM)
        talker.communicate(timeout=30)
    assert recorder.returncode == 0, err
    assert '/robot_description [std_msgs/msg/String]: 1 messages' in out
    reader = BagReader(bag)
    [msg] = list(reader.messages())
    assert cdr_string(ROBOT_DESCRIPTION) == msg.data
    profiles = reader.metadata.topic('/robot_description').topic_metadata.offered_qos_profiles
    assert [p.durability for p in profiles] == ['transient_local']


class BagWriterProbe:
    """Counts messages already on disk in an unfinished bag (what a crash would keep)."""

    @staticmethod
    def count(bag: pathlib.Path) -> int:
        from quad_msgs_tools.errors import BagError
        from quad_msgs_tools.repair import salvage_file
        try:
            return sum(len(salvage_file(f).messages) for f in bag.glob('*.mcap'))
        except BagError:
            return 0


@pytest.mark.dds
@pytest.mark.slow
def test_full_disk_stops_the_recording_and_leaves_it_readable(tmp_path):
    from quad_msgs_tools.reader import BagReader
    from quad_msgs_tools.ros_adapters import message_class
    from rclpy.serialization import deserialize_message
    env = ros_env(DISK_DOMAIN)
    bag = tmp_path / 'full'
    limit = 2 * 1024 * 1024     # a few chunks of the 1.2 MB/s the talker produces

    def small_disk():
        # Every file the recorder writes may grow to `limit` bytes, then writes fail (EFBIG),
        # as on a full disk; Python ignores SIGXFSZ, so the write call reports it.
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    recorder = start_recorder(bag, env, '--topics', *TOPICS, preexec_fn=small_disk)
    talker = subprocess.Popen(talker_command(tmp_path / 't.json', 30, wait_subscribers=1),
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = recorder.communicate(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        talker.send_signal(signal.SIGTERM)
        talker.communicate(timeout=30)
    assert recorder.returncode == 1
    errors = [line for line in err.splitlines() if line.startswith('record: error:')]
    assert len(errors) == 1 and 'File too large' in errors[0], err
    print(errors[0])
    assert 'Traceback' not in err
    if 'run: repair' in errors[0]:
        assert run_tool('repair', bag, env=env).returncode == 0
    else:
        assert errors[0].endswith('what was written is readable')
    reader = BagReader(bag)
    assert 0 < reader.metadata.message_count
    assert (bag / 'full_0.mcap').stat().st_size <= limit
    for topic in TOPICS:
        cls = message_class(reader.topics[topic])
        seqs = [int(deserialize_message(m.data, cls).header.frame_id)
                for m in reader.messages(topics=[topic])]
        assert seqs == list(range(len(seqs))) and seqs


def test_installed_console_scripts(tmp_path):
    install = pathlib.Path(__file__).resolve().parents[1] / 'ros_ws' / 'install'
    lib = install / 'quad_msgs_tools' / 'lib' / 'quad_msgs_tools'
    if not lib.is_dir():
        pytest.skip('quad_msgs_tools is not built (colcon build installs the executables)')
    for name in ('record', 'play', 'info', 'repair'):
        assert os.access(lib / name, os.X_OK), name
    good_bag(tmp_path / 'bag')
    env = ros_env(ERROR_DOMAIN)
    python = f'python{sys.version_info[0]}.{sys.version_info[1]}'
    site = install / 'quad_msgs_tools' / 'lib' / python / 'site-packages'
    env['PYTHONPATH'] = os.pathsep.join([str(site), env['PYTHONPATH']])
    result = subprocess.run([str(lib / 'info'), str(tmp_path / 'bag')], capture_output=True,
                            text=True, env=env, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'Topic: /a | Type: std_msgs/msg/String | Count: 1' in result.stdout
