"""Bad node parameters: the node exits at start-up with one line naming the parameter."""

import json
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
    ('trot', {'heading_hold': 'sideways'},
     "parameter heading_hold: expected one of auto, on, off, got 'sideways'"),
    ('trot', {'cmd_vel_profile': '/nonexistent/profile.yaml'}, '/nonexistent/profile.yaml'),
    ('trot', {'cmd_vel_timeout': -1.0}, 'parameter cmd_vel_timeout: out of range Min: 0.0'),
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


def _one_error(result, exe):
    assert result.returncode == 2, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if 'error:' in line]
    assert len(errors) == 1 and errors[0].startswith(f'{exe}: error: '), result.stderr
    assert 'Traceback' not in result.stderr
    return errors[0]


@pytest.mark.parametrize('values, words', [
    ({'model': 'quad3d', 'physics_step': 0.005, 'publish_rate': 200.0},
     'parameter physics_step: physics step 0.005 s is above the largest stable step of model '
     "'quad3d'"),
    ({'parameter_overrides': ['M_b=-5']},
     'parameter parameter_overrides: parameter M_b = -5 is outside its range (0, inf) kg'),
    ({'parameter_overrides': ['M_bb=5']},
     "parameter parameter_overrides: unknown parameter 'M_bb' (did you mean 'M_b'?)"),
])
def test_impossible_settings_are_refused_before_the_run(tmp_path, values, words):
    result = subprocess.run(executable('quad_bg_sim', 'sim') + params(**values),
                            env=ros_env(78), capture_output=True, text=True, timeout=120,
                            cwd=tmp_path)
    assert words in _one_error(result, 'sim')
    assert 'deriving the equations' not in result.stderr


def test_a_parameter_table_with_a_negative_mass_is_refused(tmp_path):
    table = tmp_path / 'mine.yaml'
    table.write_text('source: test\nparameters:\n  M_b: -5.0\n')
    result = subprocess.run(executable('quad_bg_sim', 'sim') + params(
        params_files=[str(table)]), env=ros_env(78), capture_output=True, text=True,
        timeout=120, cwd=tmp_path)
    assert f'{table}: parameter M_b = -5 is outside its range' in _one_error(result, 'sim')


def test_a_publish_period_beyond_the_servos_stable_one_warns_and_runs(tmp_path):
    # The commands come from another node: the sim warns about the period, it does not refuse it.
    result = subprocess.run(executable('quad_bg_sim', 'sim') + params(
        publish_rate=50.0, duration=0.1, wait_for_commands=False), env=ros_env(78),
        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if 'control period' in line]
    assert len(warnings) == 1 and 'WARN' in warnings[0], result.stderr
    assert ('parameter publish_rate: control period 0.02 s is above the largest stable control'
            " period of model 'quad'") in warnings[0]
    assert 'Traceback' not in result.stderr


@pytest.mark.parametrize('name', ['metrics_file', 'record_file'])
def test_an_unwritable_output_file_is_refused_before_the_run(tmp_path, name):
    (tmp_path / 'afile').write_text('')
    target = tmp_path / 'afile' / 'out.json'
    result = subprocess.run(executable('quad_bg_sim', 'sim') + params(
        **{name: str(target), 'duration': 0.1, 'wait_for_commands': False}),
        env=ros_env(78), capture_output=True, text=True, timeout=120, cwd=tmp_path)
    line = _one_error(result, 'sim')
    assert line.startswith(f'sim: error: parameter {name}: cannot write {target}'), line
    assert 'clock running' not in result.stderr


PARAMS_FILES = {
    'missing': (None, 'no such file'),
    'invalid YAML': ('NODE: [\n', 'not valid YAML'),
    'not a params file': ('- 1\n- 2\n', 'not a ROS 2 parameter file'),
    'no ros__parameters': ('NODE:\n  duration: 1.0\n', 'not a ROS 2 parameter file'),
    'wrong type': ('NODE:\n  ros__parameters:\n    KNOB: 5\n',
                   'parameter KNOB: expected a double, got integer 5'),
    'out of range': ('NODE:\n  ros__parameters:\n    KNOB: -1.0\n',
                     'parameter KNOB: -1.0 is out of its range'),
    'unknown name': ('NODE:\n  ros__parameters:\n    KNOBB: 1.0\n',
                     "unknown parameter 'KNOBB' of node 'NODE' (did you mean 'KNOB'?)"),
}


@pytest.mark.parametrize('exe, node, knob', [('sim', 'sim', 'duration'),
                                             ('gait', 'gait', 'damping_ratio')])
@pytest.mark.parametrize('text, words', PARAMS_FILES.values(), ids=PARAMS_FILES.keys())
def test_a_bad_params_file_is_one_line_naming_the_file(tmp_path, exe, node, knob, text,
                                                       words):
    path = tmp_path / 'bad.yaml'
    if text is not None:
        path.write_text(text.replace('NODE', node).replace('KNOB', knob))
    package = 'quad_bg_sim' if exe == 'sim' else 'quad_gait'
    result = subprocess.run(executable(package, exe) + ['--ros-args', '--params-file',
                                                        str(path)],
                            env=ros_env(78), capture_output=True, text=True, timeout=120,
                            cwd=tmp_path)
    line = _one_error(result, exe)
    assert line.startswith(f'{exe}: error: --params-file {path}: '), line
    assert words.replace('NODE', node).replace('KNOB', knob) in line, line


@pytest.mark.slow
def test_unknown_names_in_a_shared_section_warn_and_the_run_goes_on(tmp_path):
    path = tmp_path / 'shared.yaml'
    path.write_text('/**:\n  ros__parameters:\n    damping_ratio: 1.0\n    duration: 0.2\n')
    metrics = tmp_path / 'm.json'
    result = subprocess.run(executable('quad_bg_sim', 'sim') + [
        '--ros-args', '--params-file', str(path)] + params(
        model='leg', wait_for_commands=False, metrics_file=str(metrics))[1:],
        env=ros_env(78), capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if 'warning:' in line]
    assert len(warnings) == 1 and "unknown parameter 'damping_ratio'" in warnings[0]
    assert warnings[0].startswith(f'sim: warning: --params-file {path}: /**: ')
    assert json.loads(metrics.read_text())['duration_s'] == pytest.approx(0.2)
    assert 'Traceback' not in result.stderr


@pytest.mark.slow
def test_a_poorly_accurate_step_warns_with_the_measured_energy_error(tmp_path):
    # quad3d_held's accurate step is 4 ms (config/step_limits.yaml): 5 ms is stable, poor.
    metrics = tmp_path / 'm.json'
    result = subprocess.run(executable('quad_bg_sim', 'sim') + params(
        model='quad3d_held', physics_step=0.005, publish_rate=200.0, duration=0.5,
        wait_for_commands=False,
        metrics_file=str(metrics)), env=ros_env(78), capture_output=True, text=True,
        timeout=180, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    measured = json.loads(metrics.read_text())['energy_balance_rel']
    lines = [line for line in result.stderr.splitlines() if 'warning: energy-balance error'
             in line]
    assert len(lines) == 1, result.stderr
    assert f'energy-balance error {measured:.2g} ' in lines[0]
    assert 'Traceback' not in result.stderr
