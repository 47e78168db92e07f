"""
``optimise``: Optuna over a study's parameters, the installed executable on short runs.

A tiny study (quad trot, 0.4 s runs, a few trials): the report names the best trial and its
improvement over the nominal gait, and the best point re-run through ``simulate`` gives the
same metrics bit for bit; two processes on one storage add up to one study; bad input is one
line and exit 2, before any run.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

pytest.importorskip('optuna', reason='optuna is not installed (requirements.txt pins it)')

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nodes_support import executable, ros_env  # noqa: E402,I100

STUDY = """\
name: tiny_trot
model: quad
gait: trot
duration: 0.4
parameters:
  gait.step_period: {from: 0.8, to: 1.2, steps: 3}
  servo.natural_frequency: [110.0, 130.0, 150.0]
design: grid
metrics: [distance_x_m, energy_J.positive, slip_mean_mps]
objective: {maximise: distance_per_joule_m_per_J}
"""


def _env() -> dict:
    env = ros_env(int(os.environ.get('ROS_DOMAIN_ID', '42')))
    env.pop('RAY_ADDRESS', None)
    return env


def _optimise(*args, timeout=300):
    return subprocess.run(executable('quad_bg_sim', 'optimise') + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout, env=_env())


def _popen(*args):
    return subprocess.Popen(executable('quad_bg_sim', 'optimise') + [str(a) for a in args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env())


@pytest.fixture
def study(tmp_path):
    path = tmp_path / 'tiny.yaml'
    path.write_text(STUDY)
    return path


def _one_line(result, prog='optimise'):
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), result.stderr
    return lines[0]


def test_the_best_point_is_reported_and_confirmed_by_simulate(study, tmp_path):
    out = tmp_path / 'out'
    r = _optimise(study, '--trials', '4', '--workers', '2', '--seed', '1', '--out', out,
                  '--json', '--quiet')
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert report['trials_run'] == 4 and report['trials_in_study'] == 4
    best = report['best']
    assert set(best['params']) == {'gait.step_period', 'servo.natural_frequency'}
    assert 0.8 <= best['params']['gait.step_period'] <= 1.2
    assert best['params']['servo.natural_frequency'] in (110.0, 130.0, 150.0)
    assert best['objective'] == pytest.approx(
        best['metrics']['distance_x_m'] / best['metrics']['energy_J.positive'], rel=1e-12)
    nominal = report['nominal']['objective']
    assert nominal is not None
    assert report['improvement']['absolute'] == pytest.approx(best['objective'] - nominal)
    confirmation = report['confirmation']
    assert confirmation['identical'], confirmation
    assert confirmation['command'].startswith('simulate --model quad --gait trot')
    assert json.loads((out / 'best.json').read_text())['best'] == best
    trials = (out / 'trials.csv').read_text().splitlines()
    assert len(trials) == 5 and trials[0].startswith('number,state,objective')
    # The default storage is an SQLite file in --out: a second run continues the study.
    again = _optimise(study, '--trials', '2', '--workers', '2', '--out', out, '--json',
                      '--quiet', '--no-confirm')
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout.strip().splitlines()[-1])['trials_in_study'] == 6


def test_the_text_report_names_the_improvement_and_the_confirmation(study, tmp_path):
    r = _optimise(study, '--trials', '2', '--workers', '1', '--out', tmp_path / 'o', '--quiet')
    assert r.returncode == 0, r.stderr
    assert 'best: trial' in r.stdout and 'nominal gait: objective' in r.stdout
    assert 'improvement' in r.stdout
    assert 'confirmed by simulate, bit-identical metrics' in r.stdout


def test_two_processes_share_one_study_through_the_storage(study, tmp_path):
    import optuna
    storage = f'sqlite:///{tmp_path / "shared.db"}'
    procs = [_popen(study, '--trials', '3', '--workers', '1', '--seed', str(seed),
                    '--storage', storage, '--out', tmp_path / f'w{seed}', '--json', '--quiet',
                    '--no-confirm') for seed in (1, 2)]
    outputs = [p.communicate(timeout=300) for p in procs]
    for p, (stdout, stderr) in zip(procs, outputs):
        assert p.returncode == 0, stderr
    shared = optuna.load_study(study_name='tiny_trot', storage=storage)
    assert len(shared.trials) == 6
    assert sorted(t.number for t in shared.trials) == list(range(6))
    assert all(t.state.name == 'COMPLETE' for t in shared.trials)
    # Each process reports the best of the whole study at its end; the later one saw all six.
    seen = [json.loads(stdout.strip().splitlines()[-1])['trials_in_study']
            for stdout, _ in outputs]
    assert max(seen) == 6 and min(seen) >= 3


def test_a_journal_file_storage_works_too(study, tmp_path):
    r = _optimise(study, '--trials', '2', '--workers', '1', '--storage',
                  tmp_path / 'journal.log', '--out', tmp_path / 'o', '--json', '--quiet',
                  '--no-confirm')
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])['trials_in_study'] == 2
    assert (tmp_path / 'journal.log').stat().st_size > 0


@pytest.mark.parametrize('edit, args, words', [
    (None, ['--trials', '0'], '--trials must be at least 1'),
    (None, ['--batch', '0'], '--batch must be at least 1'),
    (None, ['--address', '127.0.0.1:6379'], '--address and --ray-local need --backend ray'),
    (None, ['--storage', 'nosuch://x/y'], '--storage nosuch://x/y'),
    (None, ['--storage', 'plain.txt'], 'journal file ending in .log'),
    (None, ['--backend', 'ray'], 'needs a cluster'),
    ('objective: {maximise: distance_per_joule_m_per_J}', [], 'objective: missing'),
    ('objective: {maximise: distance_per_joul}', [], "unknown metric 'distance_per_joul'"),
    ('objective: {best: distance_x_m}', [], "objective.best: expected 'maximise'"),
    ('objective: distance_x_m', [], 'objective: expected {maximise: METRIC}'),
    ('gait: trot', [], None),
])
def test_bad_input_is_one_line_before_any_run(study, tmp_path, edit, args, words):
    text = STUDY
    if edit is not None:
        if edit.startswith('objective') and words == 'objective: missing':
            text = text.replace(edit + '\n', '')
        elif edit.startswith('objective'):
            text = text.replace('objective: {maximise: distance_per_joule_m_per_J}', edit)
        else:
            text = text.replace('gait: trot', 'gait: [trot, pace]')
            words = 'optimise searches one gait'
    study.write_text(text)
    r = _optimise(study, '--out', tmp_path / 'out', '--quiet', *args, timeout=120)
    line = _one_line(r)
    assert words in line, line
    assert not (tmp_path / 'out' / 'best.json').exists()


def test_a_missing_study_file_is_one_line(tmp_path):
    line = _one_line(_optimise(tmp_path / 'nope.yaml', '--out', tmp_path / 'o'))
    assert 'nope.yaml' in line and 'cannot read' in line
