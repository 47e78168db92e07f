"""
``simulate`` and ``equations`` as processes: bad settings are refused before any work.

Steps outside the model's stable range, a record that cannot fit in memory, unwritable output
files and impossible plant parameters each give one ``error:`` line naming the option, exit
code 2 and no traceback; a step with poor accuracy runs and warns with the measured error; a
long run streams its samples (metrics over the whole run, the record capped).
"""

import json
import pathlib
import subprocess
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import executable, FROM_SOURCE, ros_env  # noqa: E402,I100


def _command(exe):
    if exe == 'equations' and FROM_SOURCE:
        return [sys.executable, '-m', 'quad_bg_sim.cli.equations']
    return executable('quad_bg_sim', exe)


def _run(*args, exe='simulate', timeout=120, cwd=None):
    return subprocess.run(_command(exe) + list(args), env=ros_env(79),
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


def _error_line(result, prog='simulate'):
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'Traceback' not in result.stderr
    assert result.stdout == ''
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), result.stderr
    return lines[0]


@pytest.mark.parametrize('args, words', [
    (['--model', 'quad', '--gait', 'trot', '--step', '0.1', '--control-period', '0.1'],
     "--step: physics step 0.1 s is above the largest stable step of model 'quad', 0.01 s"),
    (['--model', 'quad', '--control-period', '0.02'],
     '--control-period: control period 0.02 s is above the largest stable control period of '
     "model 'quad'"),
    (['--model', 'quad3d', '--step', '0.002', '--control-period', '0.002'],
     "--step: physics step 0.002 s is above the largest stable step of model 'quad3d'"),
    (['--model', 'leg', '--step', '1e-7', '--control-period', '2e-3'],
     '--step: physics step 1e-07 s is below the smallest step'),
])
def test_an_unstable_step_is_refused_before_the_run(args, words):
    line = _error_line(_run(*args, '--json'))
    assert words in line, line


def test_a_step_of_poor_accuracy_runs_and_warns_with_the_measured_error():
    # quad3d_held: stable up to 10 ms, accurate up to 4 ms (config/step_limits.yaml).
    result = _run('--model', 'quad3d_held', '--step', '0.005', '--control-period', '0.005',
                  '--duration', '1', '--json', '--quiet')
    assert result.returncode == 0, result.stderr
    measured = json.loads(result.stdout)['energy_balance_rel']
    warnings = [line for line in result.stderr.splitlines() if 'warning' in line]
    assert len(warnings) == 1, result.stderr
    assert warnings[0].startswith(f'simulate: warning: energy-balance error {measured:.2g} ')


def test_the_default_step_does_not_warn():
    result = _run('--model', 'quad', '--duration', '1', '--json', '--quiet')
    assert result.returncode == 0 and result.stderr == '', result.stderr


def test_a_record_too_large_for_memory_is_one_line_before_the_run():
    line = _error_line(_run('--model', 'quad', '--duration', '1e6', '--record-duration', '1e6'))
    assert line.startswith('simulate: error: --record-duration 1e+06 s: the run record would '
                           'take '), line
    assert 'memory available' in line


@pytest.mark.slow
def test_a_very_long_run_starts_without_preallocating_it():
    # 1e6 s: a pre-allocated record would be hundreds of GB. The run starts and reports its
    # progress (stopped there: it would take hours).
    proc = subprocess.Popen(executable('quad_bg_sim', 'simulate') + [
        '--model', 'leg', '--duration', '1e6'], env=ros_env(79), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        seen = ''
        while '%' not in seen:
            char = proc.stderr.read(1)
            if not char:
                break
            seen += char
        assert '%' in seen, seen + proc.stderr.read()
        assert proc.poll() is None
    finally:
        proc.kill()
        proc.wait(10)
    assert 'Traceback' not in seen and 'Memory' not in seen


def test_a_long_run_keeps_its_record_capped_and_its_metrics_whole(tmp_path):
    plot = tmp_path / 'angles.png'
    result = _run('--model', 'leg', '--duration', '3', '--record-duration', '1', '--json',
                  '--quiet', '--plot', str(plot))
    assert result.returncode == 0, result.stderr
    metrics = json.loads(result.stdout)
    assert metrics['duration_s'] == pytest.approx(3.0)
    assert metrics['record_truncated'] == {'record_duration_s': 1.0, 'samples_kept': 501,
                                           'samples_run': 1501}
    assert 'simulate: note: the run record keeps the first 1 s' in result.stderr
    assert plot.is_file()


@pytest.mark.parametrize('option', ['--plot'])
def test_an_unwritable_output_is_refused_before_the_run(tmp_path, option):
    (tmp_path / 'afile').write_text('')
    target = tmp_path / 'afile' / 'out.png'
    # Without --quiet: a run that had started would have printed its progress.
    line = _error_line(_run('--model', 'leg', '--duration', '2', option, str(target)))
    assert line.startswith(f'simulate: error: {option}: cannot write {target}'), line


def test_equations_refuses_an_unwritable_dot_file_before_deriving(tmp_path):
    (tmp_path / 'afile').write_text('')
    target = tmp_path / 'afile' / 'leg.dot'
    line = _error_line(_run('--model', 'leg', '--dot', str(target), exe='equations'),
                       'equations')
    assert line.startswith(f'equations: error: --dot: cannot write {target}'), line


@pytest.mark.parametrize('table, words', [
    ('  M_b: -5\n', 'parameter M_b = -5 is outside its range (0, inf) kg'),
    ('  mu_f: -0.5\n', 'parameter mu_f = -0.5 is outside its range [0, inf)'),
    ('  M_bb: 600.0\n', "unknown parameter 'M_bb' (did you mean 'M_b'?)"),
    ('  I_bx: 10.0\n', "unknown parameter 'I_bx'"),
])
def test_a_bad_parameter_file_names_the_file_and_the_parameter(tmp_path, table, words):
    path = tmp_path / 'mine.yaml'
    path.write_text('source: test\nparameters:\n' + table)
    line = _error_line(_run('--model', 'quad', '--duration', '0.1', '--quiet', '--params',
                            'table_3_3_planar.yaml', 'planar_contact.yaml', str(path)))
    assert str(path) in line and words in line, line


@pytest.mark.parametrize('assignment, words', [
    ('M_b=-5', '--set: parameter M_b = -5 is outside its range (0, inf) kg (body mass)'),
    ('v_reg=0', '--set: parameter v_reg = 0 is outside its range (0, inf) m/s'),
    ('K_1=-1', '--set: parameter K_1 = -1 is outside its range [0, inf)'),
    ('mu_F=0.5', "--set: unknown parameter 'mu_F' (did you mean 'mu_f'?)"),
])
def test_an_impossible_set_value_is_refused(assignment, words):
    line = _error_line(_run('--model', 'quad', '--duration', '0.1', '--quiet', '--set',
                            assignment))
    assert words in line, line


# -- velocity profiles (--cmd-vel) -----------------------------------------------------------
@pytest.mark.parametrize('content, words', [
    ('segments:\n  - {t: 1.0, vx: 0.3}\n  - {t: 0.5, vx: 0.2}\n', 'times must increase'),
    ('segments:\n  - {t: 0.0, vx: .nan}\n', 'segments[0].vx'),
    ('segments: [{t: 0, vx: 0.2\n', 'profile.yaml'),
    ('speed: 3\n', "'segments': missing"),
    ('segments:\n  - {t: 0.0, vx: .inf}\n', "segments[0].vx': expected a finite number"),
])
def test_a_bad_velocity_profile_is_one_line_before_the_run(tmp_path, content, words):
    path = tmp_path / 'profile.yaml'
    path.write_text(content)
    line = _error_line(_run('--model', 'quad', '--gait', 'trot', '--cmd-vel', str(path)))
    assert str(path) in line and words in line


def test_a_velocity_profile_for_a_model_that_does_not_walk_is_refused(tmp_path):
    path = tmp_path / 'profile.yaml'
    path.write_text('segments:\n  - {t: 0.0, vx: 0.3}\n')
    line = _error_line(_run('--model', 'leg', '--cmd-vel', str(path)))
    assert "model 'leg' does not walk" in line


def test_a_steered_run_reports_its_tracking_and_warns_of_clamped_commands(tmp_path):
    path = tmp_path / 'profile.yaml'
    path.write_text('segments:\n  - {t: 0.0, vx: 0.3}\n  - {t: 1.0, vx: 99.0}\n')
    result = _run('--model', 'quad', '--gait', 'trot', '--duration', '2', '--cmd-vel',
                  str(path), '--json', '--quiet')
    assert result.returncode == 0, result.stderr
    tracking = json.loads(result.stdout)['cmd_vel_tracking']
    assert set(tracking) >= {'vx_rms_mps', 'wz_rms_radps', 'vx_mean_ratio', 'final_pose'}
    assert tracking['heading_hold'] is True                     # auto: on with --cmd-vel
    assert result.stderr.strip().splitlines() == [
        f'simulate: warning: --cmd-vel {path}: segment at 1 s: linear.x 99 m/s outside 0 .. '
        f"{tracking['envelope']['vx_max_mps']:.3f} (clamped)"]
