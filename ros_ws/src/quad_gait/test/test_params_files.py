"""ROS 2 parameter files checked before rclpy reads them: one line naming file and problem."""

from dataclasses import dataclass

import pytest

from quad_gait.params_files import check_params_file, check_params_files, params_files


@dataclass(frozen=True)
class Spec:
    name: str
    kind: str
    low: float | None = None
    high: float | None = None


SPECS = (Spec('rate', 'double', 1.0, 100.0), Spec('count', 'integer', 0, 10),
         Spec('name', 'string'), Spec('enabled', 'bool'), Spec('angles', 'double_array'),
         Spec('files', 'string_array'))


def _file(tmp_path, text):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    return path


def test_params_files_are_found_inside_ros_args_only():
    argv = ['x', '--params-file', 'no', '--ros-args', '-p', 'a:=1', '--params-file', 'a.yaml',
            '--', '--params-file', 'no2', '--ros-args', '--params-file', 'b.yaml']
    assert params_files(argv) == ['a.yaml', 'b.yaml']


def test_a_good_file_passes(tmp_path):
    path = _file(tmp_path, 'node:\n  ros__parameters:\n    rate: 5.0\n    count: 3\n'
                 '    name: a\n    enabled: true\n    angles: [0.1, 0.2]\n    files: [a]\n'
                 '    use_sim_time: true\n')
    assert check_params_file(path, 'node', SPECS) == []
    # Empty lists, as `ros2 param dump` writes them, pass too.
    empty = _file(tmp_path, 'node:\n  ros__parameters:\n    angles: []\n    files: []\n')
    assert check_params_file(empty, 'node', SPECS) == []
    assert check_params_files(['n', '--ros-args', '--params-file', str(path)], 'node',
                              SPECS) == []


P = 'node:\n  ros__parameters:\n'
BAD_FILES = [
    ('node: [\n', 'not valid YAML (line 2)'),
    ('- a\n', 'not a ROS 2 parameter file'),
    ('node:\n  rate: 5.0\n', 'not a ROS 2 parameter file'),
    ('node:\n  ros__parameters: 3\n', 'node: ros__parameters is not a mapping'),
    ('other:\n  ros__parameters:\n    rate: 5.0\n',
     "no section for node 'node' (sections: other)"),
    (P + '    rat: 5.0\n', "node: unknown parameter 'rat' of node 'node' (did you mean 'rate'?)"),
    ('/ns/node:\n  ros__parameters:\n    sub:\n      rate: 5.0\n',
     "unknown parameter 'sub.rate'"),
    (P + '    rate: 5\n', 'parameter rate: expected a double, got integer 5 (write a decimal'),
    (P + '    rate: 500.0\n', 'parameter rate: 500.0 is out of its range [1.0, 100.0]'),
    (P + '    count: 11\n', 'parameter count: 11 is out of its range'),
    (P + '    count: 1.0\n', 'parameter count: expected an integer'),
    (P + '    enabled: 1\n', 'parameter enabled: expected true or false'),
    (P + '    name: 3\n', 'parameter name: expected a string'),
    (P + '    angles: [1, 2]\n', 'parameter angles: expected a list of doubles'),
    (P + '    rate: .nan\n', 'parameter rate: nan is not a finite'),
    (P + '    use_sim_time: 1\n', 'parameter use_sim_time: expected true or false'),
]


@pytest.mark.parametrize('text, words', BAD_FILES)
def test_a_bad_file_is_one_line_naming_the_file(tmp_path, text, words):
    path = _file(tmp_path, text)
    with pytest.raises(ValueError) as exc:
        check_params_file(path, 'node', SPECS)
    message = str(exc.value)
    assert message.startswith(f'--params-file {path}: ') and '\n' not in message
    assert words in message, message


def test_a_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r'^--params-file .*nope.yaml: no such file$'):
        check_params_file(tmp_path / 'nope.yaml', 'node', SPECS)


def test_an_unknown_name_in_a_wildcard_section_is_a_warning(tmp_path):
    path = _file(tmp_path, '/**:\n  ros__parameters:\n    other_nodes_knob: 1\n    rate: 5.0\n')
    warnings = check_params_file(path, 'node', SPECS)
    assert len(warnings) == 1 and "unknown parameter 'other_nodes_knob'" in warnings[0]
    # ... but its known names are still checked.
    path = _file(tmp_path, '/**:\n  ros__parameters:\n    rate: 0.5\n')
    with pytest.raises(ValueError, match='out of its range'):
        check_params_file(path, 'node', SPECS)
