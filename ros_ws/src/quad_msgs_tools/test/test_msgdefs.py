"""Schema text and type hash as rosbag2 builds them, on a synthetic install and the real one."""

import json
import pathlib
import sys

import pytest

from quad_msgs_tools.errors import UnknownMessageTypeError
from quad_msgs_tools.msgdefs import (
    message_definition, msg_dependencies, normalize_type_name, prefix_path,
    type_description_hash)


SEP = '=' * 80 + '\n'


def install(prefix: pathlib.Path, package: str, files: dict[str, str],
            indexed: bool = True) -> None:
    """Lay out share/<package>/msg/* as ament does, optionally without the index marker."""
    for name, text in files.items():
        path = prefix / 'share' / package / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    if indexed:
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text('')


@pytest.fixture
def demo(tmp_path, monkeypatch):
    install(tmp_path, 'demo_msgs', {
        'msg/Robot.msg': '# a robot\nstd_msgs/Header header\nLeg[4] legs\nLeg spare\n'
                         'uint8 MODE_WALK=1\nstring<=8 nick\n',
        'msg/Leg.msg': 'Joint[] joints\nplain_msgs/Stamp stamp\n',
        'msg/Joint.msg': 'float64 q  # angle\n',
        'msg/Robot.json': json.dumps({'type_hashes': [
            {'type_name': 'demo_msgs/msg/Robot', 'hash_string': 'RIHS01_' + 'ab' * 32}]}),
        'msg/Only.idl': '#include "demo_msgs/msg/Joint.idl"\nmodule demo_msgs {};\n',
        'msg/Joint.idl': 'module demo_msgs { module msg { struct Joint { double q; }; }; };\n',
    })
    install(tmp_path, 'std_msgs', {'msg/Header.msg': 'builtin_interfaces/Time stamp\n'
                                                     'string frame_id\n'})
    install(tmp_path, 'builtin_interfaces', {'msg/Time.msg': 'int32 sec\nuint32 nanosec\n'})
    # A package without the ament index marker is still found through share/<pkg>.
    install(tmp_path, 'plain_msgs', {'msg/Stamp.msg': 'builtin_interfaces/Time t\n'},
            indexed=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    return tmp_path


def test_dependencies_follow_rosbag2s_field_scan():
    text = ('# comment Foo bar\nstd_msgs/Header header\n  Leg[4] legs\nint32 X=3\n'
            'string<=5 s\nfloat64[<=3] f\nother_pkg/Thing[] things\n')
    assert msg_dependencies(text, 'demo_msgs') == ['demo_msgs/Leg', 'other_pkg/Thing',
                                                   'std_msgs/Header']


def test_full_text_sorted_depth_first_each_dependency_once(demo):
    d = message_definition('demo_msgs/msg/Robot')
    robot = (demo / 'share/demo_msgs/msg/Robot.msg').read_text()
    expected = (robot
                + '\n' + SEP + 'MSG: demo_msgs/Leg\n' + 'Joint[] joints\nplain_msgs/Stamp stamp\n'
                + '\n' + SEP + 'MSG: demo_msgs/Joint\n' + 'float64 q  # angle\n'
                + '\n' + SEP + 'MSG: plain_msgs/Stamp\n' + 'builtin_interfaces/Time t\n'
                + '\n' + SEP + 'MSG: builtin_interfaces/Time\n' + 'int32 sec\nuint32 nanosec\n'
                + '\n' + SEP + 'MSG: std_msgs/Header\n'
                + 'builtin_interfaces/Time stamp\nstring frame_id\n')
    assert (d.type_name, d.encoding) == ('demo_msgs/msg/Robot', 'ros2msg')
    assert d.text == expected
    assert message_definition('demo_msgs/Robot') == d


def test_idl_fallback_when_there_is_no_msg_file(demo):
    d = message_definition('demo_msgs/msg/Only')
    assert d.encoding == 'ros2idl'
    assert d.text == (SEP + 'IDL: demo_msgs/msg/Only\n'
                      + '#include "demo_msgs/msg/Joint.idl"\nmodule demo_msgs {};\n'
                      + '\n' + SEP + 'IDL: demo_msgs/msg/Joint\n'
                      + 'module demo_msgs { module msg { struct Joint { double q; }; }; };\n')


def test_type_hash_from_the_type_description(demo):
    assert type_description_hash('demo_msgs/msg/Robot') == 'RIHS01_' + 'ab' * 32
    with pytest.raises(UnknownMessageTypeError, match='no readable type description'):
        type_description_hash('demo_msgs/msg/Leg')


@pytest.mark.parametrize('name, message', [
    ('nope_msgs/msg/X', "package 'nope_msgs' is not installed|no .msg or .idl"),
    ('demo_msgs/msg/Missing', 'no .msg or .idl definition installed'),
    ('Robot', 'not of the form pkg/msg/Type'),
    ('demo_msgs/msg/Robot/extra', 'not of the form pkg/msg/Type'),
])
def test_unknown_types(demo, name, message):
    with pytest.raises(UnknownMessageTypeError, match=message):
        message_definition(name)


def test_missing_dependency_names_it(demo):
    install(demo, 'demo_msgs', {'msg/Broken.msg': 'ghost_msgs/Ghost g\n'})
    with pytest.raises(UnknownMessageTypeError, match='dependency ghost_msgs/Ghost'):
        message_definition('demo_msgs/msg/Broken')


def test_environment_prefix_comes_last(monkeypatch, tmp_path):
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path}/a:{tmp_path}/b')
    assert prefix_path() == (tmp_path / 'a', tmp_path / 'b', pathlib.Path(sys.prefix))
    assert normalize_type_name('std_msgs/String') == 'std_msgs/msg/String'


def test_installed_joint_state_matches_its_json_hash(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    d = message_definition('sensor_msgs/msg/JointState')
    assert d.text.startswith((pathlib.Path(sys.prefix) / 'share/sensor_msgs/msg/JointState.msg')
                             .read_text())
    assert [line for line in d.text.splitlines() if line.startswith('MSG: ')] == [
        'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert type_description_hash('sensor_msgs/msg/JointState') == (
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e')
