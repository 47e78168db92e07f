"""Bad node parameters: the node exits at start-up with one line naming the parameter."""

import pathlib
import subprocess
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import executable, params, ros_env  # noqa: E402,I100

pytestmark = [pytest.mark.dds]


@pytest.mark.parametrize('exe, values, words', [
    ('sim', {'model': 'nope'}, "parameter model: unknown model 'nope' (valid: leg"),
    ('sim', {'publish_rate': 300.0},
     'parameter publish_rate: 300 Hz is not a whole number of physics steps'),
    ('sim', {'publish_rate': 500}, 'parameter publish_rate: expected a double, got'),
    ('sim', {'publish_rate': 9000.0},
     'parameter publish_rate: out of range Min: 1.0, Max: 5000.0, value: 9000.0'),
    ('sim', {'method': 'euler'}, "parameter method: unknown integrator 'euler'"),
    ('sim', {'model': 'leg', 'initial_angles': [0.1]},
     'parameter initial_angles: 1 angles for 2 joints'),
    ('sim', {'model': 'leg', 'parameter_overrides': ['mu_f']},
     "parameter parameter_overrides: 'mu_f': expected NAME=NUMBER"),
    ('sim', {'model': 'leg', 'initial_gait': 'trot'}, "gait 'trot' does not define leg 'leg'"),
    ('gait', {'gait': 'gallop'}, "unknown gait 'gallop'"),
    ('trot', {'model': 'leg'}, "gait 'trot' does not apply to model 'leg' (gaits for it: swing"),
    ('walk', {'model': 'quad'}, "gait 'walk' does not apply to model 'quad'"),
    ('gait', {'damping_ratio': -1.0}, 'parameter damping_ratio: out of range Min: 0.0'),
])
def test_bad_parameters_are_one_line_errors(tmp_path, exe, values, words):
    package = 'quad_bg_sim' if exe == 'sim' else 'quad_gait'
    result = subprocess.run(executable(package, exe) + params(**values), env=ros_env(78),
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if 'error:' in line]
    assert len(errors) == 1 and errors[0].startswith(f'{exe}: error: '), result.stderr
    assert words in errors[0], errors[0]
    assert 'Traceback' not in result.stderr
