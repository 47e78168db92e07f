"""Tests of the installed ``schedule`` executable, run as a real process."""

import json
import os
import pathlib
import subprocess
import sys

import pytest
import yaml

from quad_gait.config import config_path

WORKSPACE = pathlib.Path(__file__).resolve().parents[3]
PREFIX = WORKSPACE / 'install' / 'quad_gait'
EXECUTABLE = PREFIX / 'lib' / 'quad_gait' / 'schedule'
PYTHON = f'python{sys.version_info.major}.{sys.version_info.minor}'
SITE = PREFIX / 'lib' / PYTHON / 'site-packages'

THESIS = {
    'SF1': [-4.1045, 6.3509, -3.1115, 0.8651, 0.1047],
    'SF2': [1.8198, -16.2177, 20.0207, -5.6228, 0.1047],
    'SF3': [4.4651, -6.8821, 3.2073, -0.7903, 0.3839],
    'SF4': [21.7451, -36.2261, 19.3993, -4.9183, 0.8832],
}


def schedule(*args):
    if not EXECUTABLE.is_file():
        pytest.fail(f'{EXECUTABLE} is not built: colcon build --packages-select quad_gait')
    env = dict(os.environ)
    # The installed package first, whatever the caller's environment holds.
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(SITE), env.get('PYTHONPATH')]))
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        filter(None, [str(PREFIX), env.get('AMENT_PREFIX_PATH')]))
    return subprocess.run([str(EXECUTABLE), *args], capture_output=True, text=True, env=env,
                          timeout=60)


def test_json_reproduces_thesis_polynomials():
    result = schedule('--json')
    assert result.returncode == 0, result.stderr
    coefficients = json.loads(result.stdout)
    assert list(coefficients) == ['SF1', 'SF2', 'SF3', 'SF4']
    for sid, printed in THESIS.items():
        assert len(coefficients[sid]) == 5
        for got, want in zip(coefficients[sid], printed):
            assert got == pytest.approx(want, abs=1.5e-4), sid


def test_table_is_readable():
    result = schedule()
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].split() == ['schedule', 't^4', 't^3', 't^2', 't', '1']
    assert lines[1].split()[0] == 'SF1' and '-4.1045' in lines[1] and '0.8651' in lines[1]
    assert 'Link2, second step' in lines[4] and '21.7451' in lines[4]


def test_custom_knot_table(tmp_path):
    data = yaml.safe_load(config_path('knots_table_3_1.yaml').read_text())
    # Knots on the parabola t^2 fit the parabola.
    data['schedules'] = {'P': {'name': 'parabola', 'link': 'link1', 'pattern': 'x',
                               'values': [t * t for t in data['knot_times']]}}
    path = tmp_path / 'knots.yaml'
    path.write_text(yaml.safe_dump(data))
    result = schedule('--json', '--knots', str(path))
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)['P'] == pytest.approx([0, 0, 1, 0, 0], abs=1e-12)


@pytest.mark.parametrize('content, expected', [
    (None, 'cannot read'),
    ('knot_times: [0, 1\n', 'not valid YAML'),
    ('step_period: 1.0\nknot_times: [0, 0.25, 0.5, 0.75, 1]\nschedules: {SF1: {name: a, '
     'link: link1, pattern: p, values: [1, 2, 3]}}\n', "'schedules.SF1.values'"),
])
def test_bad_file_is_one_line_on_stderr(tmp_path, content, expected):
    path = tmp_path / 'bad.yaml'
    if content is not None:
        path.write_text(content)
    for args in (('--json', '--knots', str(path)), ('--knots', str(path))):
        result = schedule(*args)
        assert result.returncode == 2
        assert result.stdout == ''
        assert 'Traceback' not in result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and expected in lines[0], lines


def test_bad_arguments_exit_2():
    result = schedule('--frobnicate')
    assert result.returncode == 2 and 'Traceback' not in result.stderr
