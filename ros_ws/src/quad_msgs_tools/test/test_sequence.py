"""The recorder's sequence check and its start-up checks of the output path (no ROS)."""

import datetime
import os
import subprocess
import sys

import pytest

from quad_msgs_tools.errors import BagError
from quad_msgs_tools.recording import bag_directory, check_writable
from quad_msgs_tools.sequence import SequenceCheck, stamp_reader

MS = 1_000_000


def _check(stamps_ms):
    check = SequenceCheck()
    for t in stamps_ms:
        check.add(None if t is None else t * MS)
    return check.summary()


def test_a_complete_sequence_with_repeats_of_the_first_state_has_no_gap():
    out = _check([0, 0, 0, 2, 4, 6, 8])
    assert (out['messages'], out['states'], out['missing'], out['gaps']) == (7, 5, 0, [])
    assert (out['first_stamp_ns'], out['last_stamp_ns'], out['period_ns']) == (0, 8 * MS, 2 * MS)


def test_gaps_are_counted_exactly_with_the_states_either_side():
    out = _check([0, 2, 4, 12, 14, 20])
    assert out['missing'] == 3 + 2
    assert out['gaps'] == [{'after_ns': 4 * MS, 'before_ns': 12 * MS, 'missing': 3},
                           {'after_ns': 14 * MS, 'before_ns': 20 * MS, 'missing': 2}]


def test_a_gap_before_the_period_is_known_is_found():
    out = _check([0, 10, 12, 14])
    assert out['gaps'] == [{'after_ns': 0, 'before_ns': 10 * MS, 'missing': 4}]


def test_a_reset_restarts_the_sequence_without_counting_a_gap():
    out = _check([0, 2, 4, 0, 2, 4, 6])
    assert (out['missing'], out['restarts'], out['states']) == (0, 1, 7)


def test_nanosecond_jitter_of_float_stamps_is_not_a_gap():
    check = SequenceCheck()
    for k in range(1000):
        check.add(k * 2 * MS + (k % 3) - 1)
    assert check.summary()['missing'] == 0


def test_stamps_are_read_from_cdr_bytes():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from quad_msgs_tools.msgdefs import message_definition
    js = JointState()
    js.header.stamp.sec, js.header.stamp.nanosec = 5, 7
    read = stamp_reader('sensor_msgs/msg/JointState',
                        message_definition('sensor_msgs/msg/JointState').text)
    assert read(serialize_message(js)) == 5_000_000_007
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 2, 4
    assert stamp_reader('rosgraph_msgs/msg/Clock')(serialize_message(clock)) == 2_000_000_004
    array = Float64MultiArray(data=[1.0, 2.0])
    array.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1)
                        for label in ('front_left/stance', 'x', 'stamp=3.002000000')]
    read = stamp_reader('std_msgs/msg/Float64MultiArray')
    assert read(serialize_message(array)) == 3_002_000_000
    array.layout.dim = array.layout.dim[:2]
    assert read(serialize_message(array)) is None
    assert stamp_reader('visualization_msgs/msg/MarkerArray', message_definition(
        'visualization_msgs/msg/MarkerArray').text) is None


def test_an_empty_output_is_refused():
    with pytest.raises(BagError, match="--output ''"):
        bag_directory('', None, 'bags', datetime.datetime(2026, 1, 1))


def test_record_refuses_an_empty_output_in_one_line(tmp_path):
    result = subprocess.run([sys.executable, '-m', 'quad_msgs_tools.cli.record', '-o', ''],
                            capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        "record: error: --output '': give a bag directory (or leave -o out for the default)"]
    assert not (tmp_path / 'bags').exists()


def test_an_unwritable_output_is_named_at_start_up(tmp_path):
    check_writable(tmp_path / 'a' / 'b', '--output')
    (tmp_path / 'file').write_text('x')
    with pytest.raises(BagError, match='is not a directory'):
        check_writable(tmp_path / 'file' / 'bag', '--output')
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip('running as a user who may write anywhere')
        with pytest.raises(BagError, match=f'cannot create it, {locked} is not writable'):
            check_writable(locked / 'bag', '--output')
    finally:
        locked.chmod(0o700)
