"""
``sweep``: study files, designs, the one-point worker, the local backend, the results.

The study parser refuses every bad input with one line naming the file and the key; designs
are deterministic for a seed (grid counts, Latin-hypercube strata); one point's metrics are
those of the installed ``simulate --json`` bit for bit; a diverging point is a row with its
error and the sweep goes on; a sweep killed with SIGKILL resumes with every row exactly once,
equal to a clean run's; the executable's bad inputs are one line and exit code 2.
"""

import csv
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import executable, ros_env  # noqa: E402,I100

from quad_bg_sim.sweep import backends, results, study as studies  # noqa: E402,I100
from quad_bg_sim.sweep.worker import columns, run_metrics  # noqa: E402

DOMAIN = 88
# Two short quad trots: enough for the bit-identity and the failure tests.
QUAD = 'model: quad\ngait: trot\nduration: 1.0\n'


def _study(tmp_path, text: str, name: str = 'study.yaml') -> pathlib.Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _sweep(*args, timeout=300):
    return subprocess.run(executable('quad_bg_sim', 'sweep') + [str(a) for a in args],
                          env=ros_env(DOMAIN), capture_output=True, text=True, timeout=timeout)


def _error_line(result, prog='sweep'):
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'Traceback' not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), result.stderr
    return lines[0]


def _csv_rows(out: pathlib.Path) -> list[dict]:
    with open(out / 'results.csv', newline='') as stream:
        return list(csv.DictReader(stream))


# --- study files --------------------------------------------------------------------------


def test_a_study_parses_with_every_axis_kind(tmp_path):
    path = _study(tmp_path, """
        name: demo
        model: quad
        gait: [trot, pace]
        duration: 2
        fixed: {R_m: 0.2}
        parameters:
          mu_f: [0.5, 0.7]
          servo.natural_frequency: {from: 100, to: 140, steps: 3}
          v_reg: {distribution: loguniform, low: 0.001, high: 0.1}
          gait.step_period: {distribution: normal, mean: 1.0, sd: 0.05}
          cmd_vel.vx: {distribution: uniform, low: 0.2, high: 0.4}
        design: lhs
        samples: 5
        seed: 3
        metrics: [distance_x_m, dissipated_J, i2r_share]
        objective: {maximise: {distance_x_m: 1.0, energy_J.positive: -1.0e-6}}
    """)
    s = studies.load_study(path)
    assert s.name == 'demo' and s.gaits == ('trot', 'pace') and s.gait == 'trot'
    assert s.parameter_names == ('mu_f', 'servo.natural_frequency', 'v_reg',
                                 'gait.step_period', 'cmd_vel.vx')
    assert s.parameters[1].values == (100.0, 120.0, 140.0)
    assert 'dissipated_J.armature_resistance' in s.metrics and 'dissipated_J' not in s.metrics
    assert s.metrics[-1] == 'energy_J.positive'      # added for the objective
    assert s.objective.sense == 'maximise' and len(s.objective.terms) == 2
    bounds = studies.parameter_bounds(s)
    assert bounds['mu_f'] == (0.5, 0.7) and bounds['v_reg'] == (0.001, 0.1)
    assert bounds['gait.step_period'] == pytest.approx((0.85, 1.15))
    assert s.parameters[2].log and not s.parameters[0].log
    points = studies.design_points(s)
    assert len(points) == 10 and [p['gait'] for p in points] == ['trot'] * 5 + ['pace'] * 5
    assert points[0] == {**points[5], 'gait': 'trot'}       # the same design for each gait
    row = {'distance_x_m': 2.0, 'energy_J.positive': 1e6, 'error': ''}
    assert studies.objective_value(s, row) == pytest.approx(1.0)
    assert studies.objective_value(s, {**row, 'error': 'diverged'}) is None


@pytest.mark.parametrize('text, key, words', [
    ('model: quad\nparameters: {mu_f: [0.5}\n', '', 'not valid YAML (line 2)'),
    ('- just a list\n', '', 'expected a mapping'),
    (QUAD + 'parameters: {mu_ff: [0.5]}\n', 'parameters.mu_ff', "did you mean 'mu_f'?"),
    (QUAD + 'parameters: {servo.natural_freq: [100]}\n', 'parameters.servo.natural_freq',
     "did you mean 'servo.natural_frequency'?"),
    (QUAD + 'parameters: {mu_f: []}\n', 'parameters.mu_f', 'empty list'),
    (QUAD + 'parameters: {mu_f: {from: 0.2, to: 0.9, steps: 0}}\n', 'parameters.mu_f.steps',
     'empty range'),
    (QUAD + 'parameters: {mu_f: {from: 0.5, to: 0.5, steps: 3}}\n', 'parameters.mu_f',
     'empty range'),
    (QUAD + 'parameters: {mu_f: {distribution: uniform, low: 0.9, high: 0.2}}\ndesign: random\n'
     'samples: 3\n', 'parameters.mu_f', 'empty range'),
    (QUAD + 'parameters: {mu_f: {distribution: normal, mean: 0.5, sd: 0}}\ndesign: lhs\n'
     'samples: 3\n', 'parameters.mu_f.sd', 'empty range'),
    (QUAD + 'parameters: {mu_f: {distribution: gamma, low: 0, high: 1}}\n',
     'parameters.mu_f.distribution', "unknown distribution 'gamma'"),
    (QUAD + 'parameters: {mu_f: [0.5]}\ndesign: sobol\n', 'design', "unknown design 'sobol'"),
    (QUAD + 'parameters: {mu_f: [0.5]}\ndesign: lhs\n', 'samples', 'needs the number'),
    (QUAD + 'parameters: {mu_f: [0.5]}\nsamples: 4\n', 'samples', 'only for the random'),
    (QUAD + 'parameters: {mu_f: {distribution: uniform, low: 0.1, high: 0.9}}\n',
     'parameters.mu_f', 'a distribution in a grid design'),
    (QUAD + 'parameters: {mu_f: [0.5]}\nmetrics: [distance_m]\n', 'metrics[0]',
     "unknown metric 'distance_m' (did you mean 'distance_x_m'?)"),
    (QUAD + 'parameters: {mu_f: [0.5]}\nobjective: {maximise: speed}\n', 'objective.maximise',
     "unknown metric 'speed'"),
    (QUAD + 'parameters: {mu_f: [0.5]}\nobjective: {improve: distance_x_m}\n',
     'objective.improve', "expected 'maximise' or 'minimise'"),
    (QUAD + 'parameters: {mu_f: [-0.5]}\n', 'parameters.mu_f[0]', 'outside its range'),
    (QUAD + 'parameters: {servo.damping_ratio: [0.7, 0]}\n', 'parameters.servo.damping_ratio[1]',
     'must be > 0'),
    (QUAD + 'parameters: {mu_f: [0.5]}\nfixed: {R_mm: 0.2}\n', 'fixed.R_mm',
     "did you mean 'R_m'?"),
    (QUAD + 'parameters: {mu_f: [0.5]}\ndesing: grid\n', 'desing', "did you mean 'design'?"),
    ('model: quad\ngait: gallop\nparameters: {mu_f: [0.5]}\n', 'gait', "unknown gait 'gallop'"),
    ('model: quadd\nparameters: {mu_f: [0.5]}\n', 'model', "unknown model 'quadd'"),
    ('model: quad\nduration: 0\nparameters: {mu_f: [0.5]}\n', 'duration',
     'expected a number > 0'),
    ('model: quad\nparameters: {mu_f: [0.5]}\nphysics_step: 0.5\n', '',
     'physics step 0.5 s is above the largest stable step'),
    ('model: leg\nparameters: {K_1: [1]}\nmetrics: [distance_x_m]\n', 'metrics[0]',
     'unknown metric'),
])
def test_a_bad_study_is_one_line_naming_the_file_and_the_key(tmp_path, text, key, words):
    path = _study(tmp_path, text)
    with pytest.raises(ValueError) as caught:
        studies.load_study(path)
    message = str(caught.value)
    assert '\n' not in message
    assert message.startswith(f'{path}: {key}' if key else f'{path}: '), message
    assert words in message, message


def test_a_missing_study_file_is_one_line(tmp_path):
    with pytest.raises(ValueError, match=r'nothing\.yaml: cannot read'):
        studies.load_study(tmp_path / 'nothing.yaml')


# --- designs ------------------------------------------------------------------------------


def _parsed(doc: dict) -> studies.Study:
    return studies.parse_study({'model': 'quad', 'gait': 'trot', 'duration': 1.0, **doc},
                               'inline.yaml')


def test_a_grid_is_the_product_of_its_axes_in_order():
    r_m = {'from': 0.05, 'to': 0.2, 'num': 4, 'scale': 'log'}
    s = _parsed({'parameters': {'mu_f': [0.3, 0.5, 0.7], 'R_m': r_m,
                                'servo.damping_ratio': [0.7, 0.9]}})
    points = studies.design_points(s)
    assert len(points) == 3 * 4 * 2
    assert points[0] == {'mu_f': 0.3, 'R_m': 0.05, 'servo.damping_ratio': 0.7}
    assert points[1]['servo.damping_ratio'] == 0.9 and points[-1]['mu_f'] == 0.7
    r_m = sorted({p['R_m'] for p in points})
    assert r_m[0] == pytest.approx(0.05) and r_m[-1] == pytest.approx(0.2)
    assert r_m[1] / r_m[0] == pytest.approx(r_m[2] / r_m[1])       # geometric spacing
    assert len({tuple(p.values()) for p in points}) == len(points)


def test_a_latin_hypercube_puts_one_sample_in_every_stratum_of_every_axis():
    n = 20
    s = _parsed({'parameters': {'mu_f': {'distribution': 'uniform', 'low': 0.0, 'high': 1.0},
                                'v_reg': {'distribution': 'uniform', 'low': 0.01,
                                          'high': 0.02}},
                 'design': 'lhs', 'samples': n, 'seed': 7})
    points = studies.design_points(s)
    assert len(points) == n
    strata = sorted(int(p['mu_f'] * n) for p in points)
    assert strata == list(range(n))
    strata = sorted(int((p['v_reg'] - 0.01) / 0.01 * n) for p in points)
    assert strata == list(range(n))


@pytest.mark.parametrize('design', ['random', 'lhs'])
def test_a_seed_gives_the_same_points_and_another_seed_others(design):
    doc = {'parameters': {'mu_f': {'distribution': 'uniform', 'low': 0.2, 'high': 0.9},
                          'R_m': {'distribution': 'normal', 'mean': 0.1, 'sd': 0.01},
                          'v_reg': {'distribution': 'loguniform', 'low': 1e-3, 'high': 1e-1},
                          'servo.damping_ratio': [0.6, 0.7, 0.8]},
           'design': design, 'samples': 30}
    a = studies.design_points(_parsed({**doc, 'seed': 1}))
    assert a == studies.design_points(_parsed({**doc, 'seed': 1}))
    assert a != studies.design_points(_parsed({**doc, 'seed': 2}))
    assert all(0.2 <= p['mu_f'] <= 0.9 and 1e-3 <= p['v_reg'] <= 1e-1 for p in a)
    assert {p['servo.damping_ratio'] for p in a} <= {0.6, 0.7, 0.8}
    r_m = [p['R_m'] for p in a]
    assert abs(sum(r_m) / len(r_m) - 0.1) < 0.01


# --- backends and results -----------------------------------------------------------------


def test_chunks_and_their_default_size():
    items = [(i, {}) for i in range(10)]
    chunks = backends.chunked(items, 4)
    assert [len(c) for c in chunks] == [4, 4, 2] and sum(chunks, []) == items
    assert backends.default_chunk_size(1000, 2) == backends.MAX_CHUNK
    assert backends.default_chunk_size(24, 2) == 3 and backends.default_chunk_size(1, 8) == 1
    with pytest.raises(ValueError):
        backends.chunked(items, 0)


def test_the_local_backend_yields_every_result_with_bounded_chunks_in_flight():
    taken = []

    def source():
        for i in range(40):
            taken.append(i)
            yield [i, i]

    seen = []
    with backends.LocalBackend(2) as pool:
        for result in pool.imap_unordered(sum, source()):
            assert len(taken) - len(seen) <= 2 * pool.workers
            seen.append(result)
    assert sorted(seen) == [2 * i for i in range(40)]
    assert backends.LocalBackend().workers == backends.default_workers()


def test_results_are_appended_read_back_exactly_and_a_cut_row_is_dropped(tmp_path):
    cols = ['index', 'gait', 'mu_f', 'distance_x_m', 'wall_s', 'git_commit', 'error']
    rows = [{'index': i, 'gait': 'trot', 'mu_f': 0.1 * i + 1e-17,
             'distance_x_m': math.pi / (i + 1), 'wall_s': 0.5, 'git_commit': 'abc', 'error': ''}
            for i in range(5)]
    rows[3].update(distance_x_m=None, error='the run diverged, at t = 0.1 s')
    with results.ResultsWriter(tmp_path, cols) as writer:
        writer.write(rows[:2])
        writer.write(rows[2:4])
    with open(tmp_path / 'results.csv', 'a') as stream:
        stream.write('4,trot,0.4,1.2')                  # a row cut short by a kill
    assert results.done_indices(tmp_path) == {0, 1, 2, 3}    # the failed row is done too
    with pytest.raises(ValueError, match='already holds results'):
        results.ResultsWriter(tmp_path, cols)
    with pytest.raises(ValueError, match="not the study's"):
        results.ResultsWriter(tmp_path, cols[:-1], resume=True)
    writer = results.ResultsWriter(tmp_path, cols, resume=True)
    writer.write(rows[4:])
    writer.close()
    assert results.read_results(tmp_path) == rows
    table = results.read_table(tmp_path)
    assert table.column_names == cols and table.column('index').to_pylist() == list(range(5))
    assert table.column('distance_x_m').to_pylist() == [r['distance_x_m'] for r in rows]


def test_plots_of_synthetic_rows(tmp_path):
    from quad_bg_sim.sweep.plots import pareto_front, write_plots
    s = _parsed({'gait': ['trot', 'pace'],
                 'parameters': {'mu_f': [0.3, 0.5, 0.7], 'R_m': [0.05, 0.1]},
                 'metrics': ['mean_speed_mps', 'cost_of_transport']})
    rows = []
    for i, p in enumerate(studies.design_points(s)):
        rows.append({'index': i, **p, 'mean_speed_mps': p['mu_f'] * (1 + p['R_m']),
                     'cost_of_transport': 10 + p['R_m'] * 100 - p['mu_f'], 'error': ''})
    rows[0]['error'] = 'failed'
    paths = write_plots(s, rows, tmp_path)
    assert sorted(p.name for p in paths) == [
        'cost_of_transport.png', 'heatmap_cost_of_transport.png',
        'heatmap_mean_speed_mps.png', 'mean_speed_mps.png', 'pareto.png']
    assert all(p.stat().st_size > 1000 for p in paths)
    assert pareto_front([(1, 5), (2, 6), (2, 4), (0.5, 1), (3, 9)]) == [3, 2, 4]


# --- runs ---------------------------------------------------------------------------------


def _simulate_metrics(point: dict, duration: float) -> dict:
    sets = [f'{k}={v!r}' for k, v in point.items() if k != 'gait']
    result = subprocess.run(
        executable('quad_bg_sim', 'simulate') + ['--model', 'quad', '--gait', point['gait'],
                                                 '--duration', str(duration), '--json',
                                                 '--quiet', '--set', *sets],
        env=ros_env(DOMAIN), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return run_metrics(json.loads(result.stdout))


def test_a_point_is_bit_identical_to_simulate_and_a_diverging_point_is_recorded(tmp_path):
    # A knee spring of 1e200 N m/rad makes the state non-finite at the first step (the
    # integrator is robust to everything short of that): those runs fail; the sweep records
    # them and runs the others.
    path = _study(tmp_path, """
        model: quad
        gait: [trot, bound]
        duration: 1.0
        parameters:
          mu_f: [0.5, 0.9]
          K_1: [10.0, 1.0e+200]
          servo.natural_frequency: [120.0]
          gait.step_period: [0.9]
        metrics: [distance_x_m, slip_mean_mps, energy_J, dissipated_J, i2r_share,
                  distance_per_joule_m_per_J, tracking_rms_rad]
    """)
    out = tmp_path / 'out'
    result = _sweep(path, '--out', out, '--workers', '2', '--chunk-size', '2', '--plot')
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr
    s = studies.load_study(path)
    rows = results.read_results(out)
    assert [r['index'] for r in rows] == list(range(8))
    assert list(results.read_table(out).column_names) == list(columns(s))
    assert (out / 'study.yaml').read_text() == path.read_text()
    summary = json.loads((out / 'summary.json').read_text())
    failed = [r for r in rows if r['error']]
    assert [r['index'] for r in failed] == [1, 3, 5, 7]
    assert all(r['K_1'] == 1e200 and 'integration failed' in r['error'] for r in failed)
    assert summary['failed'] == len(failed) and summary['ok'] == 8 - len(failed)
    for r in failed:
        assert '\n' not in r['error'] and all(r[m] is None for m in s.metrics)
    good = [r for r in rows if not r['error']]
    assert {r['gait'] for r in good} == {'trot', 'bound'}
    for r in good[:2] + good[-1:]:
        point = {'gait': r['gait'], **{n: r[n] for n in s.parameter_names}}
        expected = _simulate_metrics(point, 1.0)
        assert {m: r[m] for m in s.metrics} == {m: expected[m] for m in s.metrics}
    assert r['git_commit'] and summary['git_commit'] == r['git_commit']
    assert {pathlib.Path(p).name for p in summary['plots']} >= {'distance_x_m.png',
                                                                'heatmap_distance_x_m.png'}


def _wait_for_rows(journal: pathlib.Path, count: int, proc, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if journal.exists() and journal.read_text().count('\n') > count:
            return
        assert proc.poll() is None, 'the sweep ended before it could be killed'
        time.sleep(0.05)
    raise AssertionError(f'no {count} rows in {journal} within {timeout} s')


def test_resume_after_kill_9_loses_no_finished_row(tmp_path):
    path = _study(tmp_path, """
        model: leg
        duration: 1.0
        parameters:
          K_1: {from: 5, to: 15, steps: 6}
          servo.damping_ratio: [0.6, 0.8, 1.0]
        metrics: [energy_J.positive, tracking_rms_rad]
    """)
    out, clean = tmp_path / 'killed', tmp_path / 'clean'
    argv = executable('quad_bg_sim', 'sweep') + [str(path), '--out', str(out), '--workers', '1',
                                                 '--chunk-size', '1', '--quiet']
    proc = subprocess.Popen(argv, env=ros_env(DOMAIN), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        _wait_for_rows(out / 'results.csv', 3, proc, timeout=120)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)       # the orphaned pool workers, if any
        except ProcessLookupError:
            pass
        proc.communicate()
    kept = results.done_indices(out)
    assert 3 <= len(kept) < 18
    before = {r['index']: r for r in results.read_results(out)}
    result = _sweep(path, '--out', out, '--resume', '--workers', '2', '--quiet')
    assert result.returncode == 0, result.stderr
    assert json.loads((out / 'summary.json').read_text())['ran_now'] == 18 - len(kept)
    indices = [int(r['index']) for r in _csv_rows(out)]
    assert sorted(indices) == list(range(18))               # every index exactly once
    assert _sweep(path, '--out', clean, '--quiet').returncode == 0

    def comparable(rows):
        return [{k: v for k, v in r.items() if k != 'wall_s'} for r in rows]

    resumed = results.read_results(out)
    assert comparable(resumed) == comparable(results.read_results(clean))
    assert all(resumed[i] == before[i] for i in kept)       # the kept rows are untouched
    assert comparable(results.read_table(out).to_pylist()) == comparable(resumed)


# --- the executable's bad inputs ----------------------------------------------------------


def test_the_executable_refuses_bad_input_with_one_line(tmp_path):
    good = _study(tmp_path, 'model: leg\nduration: 0.2\nparameters: {K_1: [5]}\n', 'good.yaml')
    other = _study(tmp_path, 'model: leg\nduration: 0.2\nparameters: {K_1: [6]}\n', 'other.yaml')
    bad = _study(tmp_path, 'model: leg\nparameters: {K_11: [5]}\n', 'bad.yaml')
    out = tmp_path / 'out'
    cases = [
        ([tmp_path / 'missing.yaml', '--out', out], 'missing.yaml: cannot read'),
        ([bad, '--out', out], "parameters.K_11: unknown parameter 'K_11'"),
        ([good], 'the following arguments are required: --out'),
        ([good, '--out', out, '--workers', '0'], '--workers: expected at least 1'),
        ([good, '--out', out, '--chunk-size', 'x'], '--chunk-size: expected a whole number'),
        ([good, '--out', out, '--backend', 'dask'], "invalid choice: 'dask'"),
        ([good, '--out', out, '--address', '127.0.0.1:6379'], '--address is for --backend ray'),
        ([good, '--out', good], f'--out: {good} is a file, not a folder'),
    ]
    for args, words in cases:
        line = _error_line(_sweep(*args))
        assert words in line, line
    assert not out.exists()
    assert _sweep(good, '--out', out, '--quiet').returncode == 0
    line = _error_line(_sweep(good, '--out', out))
    assert 'already holds results' in line and '--resume' in line
    line = _error_line(_sweep(other, '--out', out, '--resume'))
    assert 'is not the study' in line
    try:
        import quad_bg_sim.sweep.ray_backend  # noqa: F401
        import ray  # noqa: F401
    except ImportError:
        line = _error_line(_sweep(good, '--out', tmp_path / 'ray', '--backend', 'ray'))
        assert '--backend ray: Ray is not available' in line


def test_the_named_settings_build_the_run_config_simulate_builds():
    from quad_bg_sim.settings import build_run_config
    from quad_gait.velocity_profile import Segment
    config = build_run_config('quad', 'trot', settings={
        'mu_f': 0.5, 'servo.natural_frequency': 150.0, 'gait.step_period': 0.8,
        'cmd_vel.vx': 0.3, 'motor.mu_scale': 2.0, 'mu_rear_link2': 1.0})
    assert config.servo_gains == {'natural_frequency': 150.0}
    assert config.step_period == 0.8 and config.heading_hold
    assert config.cmd_vel == (Segment(0.0, 0.3, 0.0),)
    assert config.overrides['mu_f'] == 0.5
    assert config.overrides['mu_front_link1'] == 4.2 and config.overrides['mu_rear_link2'] == 2.0
    assert build_run_config('quad', settings={'mu_f': 0.5}).overrides == {'mu_f': 0.5}
    for settings, words in [({'servo.damping_ratio': 0.0}, 'must be > 0'),
                            ({'motor.mu_scale': -1.0}, 'must be > 0'),
                            ({'gait.step_period': math.inf}, 'not a finite number')]:
        with pytest.raises(ValueError, match=words):
            build_run_config('quad', settings=settings)
    with pytest.raises(ValueError, match='together'):
        build_run_config('quad', settings={'cmd_vel.vx': 0.3}, profile=(Segment(0.0, 0.2),))
