"""
The leg alone (thesis §3.2-3.3, Fig. 3.5).

Free-swing tracking, the fixed-step integrator against the Radau reference, and the installed
``simulate`` executable run as a real process.
"""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.runner import run, RunConfig
from quad_gait.gaits import load_gaits

WORKSPACE = pathlib.Path(__file__).resolve().parents[4]
SETUP = WORKSPACE / 'install' / 'setup.bash'
EXECUTABLE = WORKSPACE / 'install' / 'quad_bg_sim' / 'lib' / 'quad_bg_sim' / 'simulate'
JOINTS = ('leg_link1', 'leg_link2')
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def swing():
    """Run the 10 s free swing of the thesis (Fig. 3.5): record and metrics."""
    record = run(RunConfig(model='leg', duration=10.0))
    return record, compute_metrics(record)


def test_free_swing_tracks_each_link_within_0_01_rad(swing):
    record, m = swing
    assert record.joints == JOINTS
    assert set(m['tracking_rms_rad']) == set(JOINTS)
    for joint, rms in m['tracking_rms_rad'].items():
        assert rms < 0.01, joint
    # The reference is the thesis schedule (first step) repeated every second.
    gait = load_gaits()['swing']
    for k in (0, 1250, 2500, 4999):
        np.testing.assert_allclose(record.reference[k],
                                   gait.reference(record.t[k], JOINTS)[0], atol=1e-12)


@pytest.mark.slow
def test_fixed_step_agrees_with_radau_reference(swing):
    record, _ = swing
    reference = run(RunConfig(model='leg', duration=10.0, method='radau'))
    np.testing.assert_array_equal(record.t, reference.t)
    error = np.abs(record.theta - reference.theta).max()
    assert error < 1e-4, f'ros2 and radau differ by {error:.3g} rad'


# -- the installed executable ------------------------------------------------------------------
@pytest.fixture(scope='module')
def installed_env() -> dict[str, str]:
    """Return the environment ``source install/setup.bash`` gives."""
    if not EXECUTABLE.is_file():
        pytest.fail(f'{EXECUTABLE} is not built: colcon build --packages-select quad_bg_sim')
    out = subprocess.run(['bash', '-c', f'source "{SETUP}" >/dev/null && env -0'],
                         capture_output=True, check=True, timeout=30).stdout
    env = dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
    # The installed package first, whatever the caller's PYTHONPATH holds.
    site = next((p for p in env.get('PYTHONPATH', '').split(os.pathsep)
                 if 'install/quad_bg_sim' in p), None)
    assert site, 'setup.bash did not put quad_bg_sim on PYTHONPATH'
    return env


def simulate(env: dict[str, str], *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXECUTABLE), *args], capture_output=True, text=True, env=env,
                          timeout=timeout)


@pytest.fixture(scope='module')
def cli_json(installed_env) -> dict:
    result = simulate(installed_env, '--model', 'leg', '--duration', '10', '--json', '--quiet')
    assert result.returncode == 0, result.stderr
    assert result.stderr == ''
    return json.loads(result.stdout)


def test_cli_json_has_the_run_metrics(cli_json, swing):
    m = cli_json
    assert m['model'] == 'leg'
    assert m['gait'] is None
    assert m['duration_s'] == pytest.approx(10.0, abs=1e-9)
    assert m['wall_s'] > 0.0
    assert m['rtf'] == pytest.approx(m['duration_s'] / m['wall_s'])
    for key in ('tracking_rms_rad', 'max_angle_rad', 'min_angle_rad'):
        assert set(m[key]) == set(JOINTS), key
    for joint in JOINTS:
        assert 0.0 < m['tracking_rms_rad'][joint] < 0.01
        assert m['min_angle_rad'][joint] < m['max_angle_rad'][joint]
    assert m['energy_J']['positive'] >= m['energy_J']['net'] > 0.0
    assert m['power_balance_max_rel'] < 1e-6
    # The installed executable runs the same deterministic simulation as the source tree.
    _, here = swing
    for key in ('tracking_rms_rad', 'max_angle_rad', 'min_angle_rad'):
        for joint in JOINTS:
            assert m[key][joint] == pytest.approx(here[key][joint], rel=1e-9), (key, joint)
    assert m['energy_J']['net'] == pytest.approx(here['energy_J']['net'], rel=1e-9)


def test_cli_extreme_angles_are_the_schedules(cli_json):
    """
    Fig. 3.5: the links swing between the extremes of the first-step pattern.

    Within 0.02 rad: the schedule's rate jumps at every step boundary (SF1: -2.72 rad/s at
    t = 1, +0.87 rad/s at t = 0), where Link1 overshoots its minimum by about 0.01 rad.
    """
    gait = load_gaits()['swing']
    t = np.linspace(0.0, 1.0, 20001)
    ref = np.array([gait.reference(x, JOINTS)[0] for x in t])
    for i, joint in enumerate(JOINTS):
        assert cli_json['max_angle_rad'][joint] == pytest.approx(ref[:, i].max(), abs=0.02)
        assert cli_json['min_angle_rad'][joint] == pytest.approx(ref[:, i].min(), abs=0.02)


def test_cli_plot_writes_a_png(installed_env, tmp_path):
    target = tmp_path / 'plots' / 'leg.png'
    result = simulate(installed_env, '--model', 'leg', '--duration', '1', '--json', '--quiet',
                      '--plot', str(target))
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)['plot'] == str(target)
    data = target.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    # IHDR: a real image, not an empty canvas.
    width, height = int.from_bytes(data[16:20], 'big'), int.from_bytes(data[20:24], 'big')
    assert width > 100 and height > 100


BAD_INPUTS = {
    'unknown model': (['--model', 'hexapod'], 'hexapod'),
    'negative duration': (['--duration', '-1'], 'duration'),
    'control period not a multiple of the step': (['--control-period', '0.0015'],
                                                  'control_period'),
    'unknown --set name': (['--set', 'no_such_parameter=1'], 'no_such_parameter'),
    'bad --set syntax': (['--set', 'K_1'], 'K_1'),
    'bad --set number': (['--set', 'K_1=ten'], 'K_1=ten'),
}


@pytest.mark.parametrize('args,named', BAD_INPUTS.values(), ids=BAD_INPUTS.keys())
def test_cli_bad_input_is_one_line_and_exit_2(installed_env, args, named):
    result = simulate(installed_env, '--model', 'leg', '--duration', '0.1', '--quiet', *args,
                      timeout=60)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert result.stdout == ''
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith('simulate: error:') and named in lines[0]
