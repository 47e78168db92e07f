"""
The gait comparison.

Its table, metrics file and figures from short offline runs, the flagging of runs whose
settings differ, the checks on its inputs and the installed ``compare`` command.
"""

import copy
import json
import math
import pathlib
import subprocess

import pytest

from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.runner import run, RunConfig
from quad_msgs_tools.compare import (check_output_dir, comparison_table, file_label,
                                     offline_configs, parameter_differences, parse_gaits,
                                     run_offline, summary, write_comparison)

GAITS = ['trot', 'pace', 'bound', 'amble']
DURATION = 1.0
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
WORKSPACE = pathlib.Path(__file__).resolve().parents[3]
SETUP = WORKSPACE / 'install' / 'setup.bash'
EXECUTABLE = WORKSPACE / 'install' / 'quad_msgs_tools' / 'lib' / 'quad_msgs_tools' / 'compare'


def table_rows(text: str) -> list[list[str]]:
    """Return the cells of every markdown table line of ``text`` (header and rule too)."""
    return [[c.strip() for c in line.strip().strip('|').split('|')]
            for line in text.splitlines() if line.startswith('|')]


def png_size(path: pathlib.Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), path
    return int.from_bytes(data[16:20], 'big'), int.from_bytes(data[20:24], 'big')


@pytest.fixture(scope='module')
def progress_calls() -> list:
    return []


@pytest.fixture(scope='module')
def records(progress_calls):
    configs = offline_configs(GAITS, model='quad', duration=DURATION)
    return run_offline(configs, lambda *call: progress_calls.append(call))


@pytest.fixture(scope='module')
def written(records, tmp_path_factory):
    out = tmp_path_factory.mktemp('comparison') / 'nested' / 'dir'
    return out, write_comparison(records, out)


# -- offline runs ------------------------------------------------------------------------------
def test_offline_runs_one_record_per_gait_in_order(records):
    assert list(records) == GAITS
    for gait, record in records.items():
        assert record.model == 'quad' and record.gait == gait
        assert record.t[-1] == pytest.approx(DURATION)


def test_progress_names_each_run_and_reaches_100_percent(progress_calls):
    count = len(GAITS)
    for index, gait in enumerate(GAITS):
        calls = [c for c in progress_calls if c[2] == gait]
        assert {c[0] for c in calls} == {index} and {c[1] for c in calls} == {count}
        fractions = [c[3] for c in calls]
        assert fractions[0] == 0.0 and fractions[-1] == 1.0
        assert fractions == sorted(set(fractions)), 'fractions must rise, each reported once'


# -- the outputs -------------------------------------------------------------------------------
def test_writes_table_metrics_and_figures(written):
    out, result = written
    expected = {'comparison.md', 'metrics.json', 'body_x.png', 'path_xy.png',
                *(f'angles_{g}.png' for g in GAITS)}
    assert {p.name for p in out.iterdir()} == expected
    for name in expected - {'comparison.md', 'metrics.json'}:
        width, height = png_size(out / name)
        assert width > 300 and height > 200, name
    assert {p.name for p in result.files.values()} == expected


def test_table_has_a_row_per_gait_matching_the_metrics(written, records):
    out, result = written
    rows = table_rows(result.table)
    header, rule, body = rows[0], rows[1], rows[2:]
    assert header[0] == 'run' and all(set(c) <= set('-:') for c in rule)
    assert [r[0] for r in body] == GAITS
    assert all(len(r) == len(header) for r in rows)
    for column in ('distance_x_m', 'drift_y_m', 'heading_rad', 'mean_speed_mps',
                   'energy_net_J', 'energy_positive_J', 'mechanical_work_J',
                   'dissipated_foot_friction_J', 'dissipated_armature_resistance_J',
                   'cost_of_transport', 'stance_front_left', 'stance_rear_right',
                   'slip_mean_mps', 'tracking_rms_max_rad'):
        assert column in header, column
    for row in body:
        m = compute_metrics(records[row[0]])
        cell = dict(zip(header, row))
        assert float(cell['distance_x_m']) == pytest.approx(m['distance_x_m'], rel=1e-3)
        assert float(cell['energy_positive_J']) == pytest.approx(m['energy_J']['positive'],
                                                                 rel=1e-3)
        assert float(cell['stance_rear_left']) == pytest.approx(
            m['stance_fraction']['rear_left'], rel=1e-3)
        assert float(cell['tracking_rms_max_rad']) == pytest.approx(
            max(m['tracking_rms_rad'].values()), rel=1e-3)
    # The same table is in comparison.md.
    assert result.table in (out / 'comparison.md').read_text()


def test_metrics_json_holds_every_metric_per_run(written, records):
    out, _ = written
    data = json.loads((out / 'metrics.json').read_text())
    assert list(data['runs']) == GAITS
    assert data['parameter_differences'] == {}
    for gait, record in records.items():
        m = compute_metrics(record)
        got = data['runs'][gait]
        assert set(m) <= set(got)
        assert got['distance_x_m'] == m['distance_x_m']
        assert got['dissipated_J'] == m['dissipated_J']
        assert got['settings']['duration_s'] == DURATION
        assert got['settings']['parameters']['M_b'] == 600.0


def test_comparison_md_reports_findings_and_shared_settings(written):
    out, result = written
    text = (out / 'comparison.md').read_text()
    far = max(result.metrics, key=lambda g: result.metrics[g]['distance_x_m'])
    assert f'Farthest: {far}' in text
    assert 'All runs share model, settings and parameters.' in text
    for name in ('body_x.png', 'path_xy.png', 'angles_amble.png'):
        assert name in text


def test_summary_says_whether_the_thesis_claim_holds():
    near = {'distance_x_m': 1.0, 'cost_of_transport': 50.0}
    far = {'distance_x_m': 4.0, 'cost_of_transport': 100.0}
    lines = summary({'a': near, 'b': far})
    assert lines[0] == 'Farthest: b (4 m).'
    assert lines[1] == 'Lowest cost of transport: a (50).'
    assert lines[2].endswith('efficient" does not hold for these runs.')
    cheap_far = {**far, 'cost_of_transport': 10.0}
    assert summary({'a': near, 'b': cheap_far})[2].endswith('efficient" holds for these runs.')
    assert summary({'leg': {'distance_x_m': None}}) == []
    # A lead of less than 0.1 % is reported as a tie.
    level = {'distance_x_m': 3.999, 'cost_of_transport': 90.0}
    assert summary({'a': near, 'b': far, 'c': level})[0] == 'Farthest: b (4 m; c within 0.1%).'


def test_table_of_runs_without_walking_metrics_shows_n_a():
    m = {'energy_J': {'net': 2.0, 'positive': 3.0}, 'tracking_rms_rad': {'a': 0.1, 'b': 0.3},
         'tracking_rms_swing_rad': {'a': float('nan')}}
    rows = table_rows(comparison_table({'leg': m}))
    cell = dict(zip(rows[0], rows[2]))
    assert cell['distance_x_m'] == 'n/a' and cell['tracking_rms_swing_max_rad'] == 'n/a'
    assert cell['energy_positive_J'] == '3' and cell['tracking_rms_max_rad'] == '0.3'


def test_file_labels_are_safe_and_unique(records, tmp_path):
    assert file_label('bags/run 1/trot.mcap') == 'bags_run_1_trot.mcap'
    assert file_label('../..') == 'run'
    two = {'a/b': records['trot'], 'a b': records['amble']}
    result = write_comparison(two, tmp_path)
    names = sorted(p.name for k, p in result.files.items() if k.startswith('angles_'))
    assert names == ['angles_a_b.png', 'angles_a_b_2.png']


def test_nan_metrics_become_json_null(records, tmp_path):
    record = copy.deepcopy(records['trot'])
    record.stance[:] = True   # never in swing: the swing RMS is a mean over no samples
    write_comparison({'planted': record}, tmp_path)
    text = (tmp_path / 'metrics.json').read_text()
    assert 'NaN' not in text
    swing = json.loads(text)['runs']['planted']['tracking_rms_swing_rad']
    assert all(v is None for v in swing.values())


# -- runs whose settings differ ----------------------------------------------------------------
def test_identical_runs_have_no_differences(records):
    assert parameter_differences(records) == []
    assert parameter_differences({'one': records['trot']}) == []


def test_a_changed_parameter_of_a_real_run_is_flagged(records):
    changed = run(RunConfig(model='quad', gait='pace', duration=DURATION,
                            overrides={'mu_f': 0.5}))
    diffs = parameter_differences({'trot': records['trot'], 'pace slippery': changed})
    assert [d.name for d in diffs] == ['parameters.mu_f']
    assert diffs[0].values == {'trot': 0.7, 'pace slippery': 0.5}
    assert diffs[0].describe() == 'parameters.mu_f: trot 0.7, pace slippery 0.5'


def test_settings_and_model_differences_are_flagged(records):
    other = copy.deepcopy(records['pace'])
    other.model = 'quad3d'
    other.meta.update({'duration_s': 8.0, 'physics_step_s': 5e-4, 'method': 'radau'})
    other.meta['parameters'] = {**other.meta['parameters'], 'K_1': 12.0}
    del other.meta['parameters']['c']
    diffs = {d.name: d.values for d in parameter_differences({'a': records['trot'], 'b': other})}
    assert list(diffs) == ['model', 'duration_s', 'physics_step_s', 'method', 'parameters.K_1',
                           'parameters.c']
    assert diffs['duration_s'] == {'a': DURATION, 'b': 8.0}
    assert diffs['parameters.c'] == {'a': 0.25, 'b': None}


def test_values_equal_to_rounding_are_not_flagged(records):
    other = copy.deepcopy(records['pace'])
    other.meta['duration_s'] = DURATION * (1 + 1e-13)
    other.meta['parameters'] = {**other.meta['parameters'], 'M_b': 600.0 + 1e-11}
    assert parameter_differences({'a': records['trot'], 'b': other}) == []


def test_unrecorded_settings_are_flagged(records):
    """A bag-derived record may lack the settings: it cannot be shown to match."""
    bare = copy.deepcopy(records['pace'])
    for key in ('parameters', 'method', 'duration_s'):
        del bare.meta[key]
    diffs = {d.name: d for d in parameter_differences({'a': records['trot'], 'bag': bare})}
    assert set(diffs) == {'method', 'parameters'}   # the sampled span stands for the duration
    assert diffs['parameters'].values == {'a': 'recorded', 'bag': None}
    assert 'bag not recorded' in diffs['method'].describe()
    shorter = copy.deepcopy(bare)
    shorter.t = shorter.t[:100]
    assert 'duration_s' in {d.name for d in parameter_differences({'a': records['trot'],
                                                                   'bag': shorter})}


def test_differences_are_written_to_the_outputs(records, tmp_path):
    other = copy.deepcopy(records['pace'])
    other.meta['duration_s'] = 2.0
    write_comparison({'trot': records['trot'], 'pace': other}, tmp_path)
    assert '- duration_s: trot 1.0, pace 2.0' in (tmp_path / 'comparison.md').read_text()
    data = json.loads((tmp_path / 'metrics.json').read_text())
    assert data['parameter_differences'] == {'duration_s': {'trot': 1.0, 'pace': 2.0}}


# -- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize('text', ['', ' ', 'trot,', ',trot', 'trot,,pace'])
def test_parse_gaits_rejects_empty_names(text):
    with pytest.raises(ValueError, match='--gaits'):
        parse_gaits(text)


def test_parse_gaits_rejects_a_repeated_gait():
    with pytest.raises(ValueError, match="'trot' is given twice"):
        parse_gaits('trot,pace,trot')
    assert parse_gaits(' trot , pace') == ['trot', 'pace']


@pytest.mark.parametrize('gaits,model,match', [
    (['gallop'], 'quad', "unknown gait 'gallop'"),
    (['walk'], 'quad', "gait 'walk' does not define leg 'front_left'"),
    (['trot'], 'biped', "gait 'trot' does not define leg 'front'"),
    (['swing'], 'quad', "gait 'swing'"),
    (['trot'], 'hexapod', "unknown model 'hexapod'"),
    ([], 'quad', 'no gaits'),
])
def test_offline_configs_reject_gaits_that_do_not_fit(gaits, model, match):
    with pytest.raises(ValueError, match=match):
        offline_configs(gaits, model=model, duration=1.0)


@pytest.mark.parametrize('duration', [0.0, -1.0, math.nan, math.inf])
def test_offline_configs_reject_bad_durations(duration):
    with pytest.raises(ValueError, match='duration'):
        offline_configs(['trot'], duration=duration)


def test_offline_configs_reject_a_control_period_off_the_step():
    with pytest.raises(ValueError, match='control_period'):
        offline_configs(['trot'], duration=1.0, control_period=1.5e-3)


def test_unwritable_output_dir_raises_naming_it(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    with pytest.raises(OSError, match='a_file/out'):
        check_output_dir(blocker / 'out')
    with pytest.raises(ValueError, match='no runs'):
        write_comparison({}, tmp_path / 'empty')


# -- the installed command ---------------------------------------------------------------------
@pytest.fixture(scope='module')
def installed_env() -> dict[str, str]:
    """Return the environment ``source install/setup.bash`` gives."""
    if not EXECUTABLE.is_file():
        pytest.fail(f'{EXECUTABLE} is not built: colcon build --packages-select quad_msgs_tools')
    out = subprocess.run(['bash', '-c', f'source "{SETUP}" >/dev/null && env -0'],
                         capture_output=True, check=True, timeout=30).stdout
    return dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)


def compare(env: dict[str, str], *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXECUTABLE), *args], capture_output=True, text=True, env=env,
                          timeout=timeout)


def test_command_runs_the_gaits_and_prints_the_table(installed_env, tmp_path):
    out = tmp_path / 'out'
    result = compare(installed_env, '--offline', '--gaits', 'trot,amble', '--model', 'quad',
                     '--duration', '1', '--out', str(out))
    assert result.returncode == 0, result.stderr
    rows = table_rows(result.stdout)
    assert [r[0] for r in rows[2:]] == ['trot', 'amble']
    assert result.stdout.strip() in (out / 'comparison.md').read_text()
    for name in ('metrics.json', 'body_x.png', 'path_xy.png', 'angles_trot.png',
                 'angles_amble.png'):
        assert (out / name).is_file(), name
    # Progress while the batch runs: which run, how far.
    assert 'run 1/2 trot' in result.stderr and 'run 2/2 amble' in result.stderr
    assert '100.0 %' in result.stderr
    assert 'Traceback' not in result.stderr


def _blocked(tmp_path: pathlib.Path) -> str:
    (tmp_path / 'a_file').write_text('')
    return str(tmp_path / 'a_file' / 'out')


BAD_COMMANDS = {
    'unknown gait': (['--gaits', 'trot,gallop'], 'gallop'),
    'gait for another model': (['--gaits', 'walk'], "'walk'"),
    'repeated gait': (['--gaits', 'trot,trot'], 'twice'),
    'unknown model': (['--model', 'hexapod'], 'hexapod'),
    'negative duration': (['--duration', '-2'], 'duration'),
    'zero duration': (['--duration', '0'], 'duration'),
    'duration not a number': (['--duration', 'ten'], 'ten'),
    'unwritable --out': (['--out', _blocked], 'a_file/out'),
    'unknown option': (['--no-such-option'], 'no-such-option'),
    'a bag and --offline': (['some.mcap'], 'give bags or --offline, not both'),
}


@pytest.mark.parametrize('args,named', BAD_COMMANDS.values(), ids=BAD_COMMANDS.keys())
def test_command_bad_input_is_one_line_and_exit_2(installed_env, tmp_path, args, named):
    args = [a(tmp_path) if callable(a) else a for a in args]
    base = ['--offline', '--gaits', 'trot', '--duration', '1', '--out', str(tmp_path / 'o')]
    result = compare(installed_env, *base, *args, timeout=60)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr and result.stdout == ''
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith('compare: error:') and named in lines[0]
    # Nothing ran and nothing was written.
    assert not (tmp_path / 'o').exists()


def test_command_without_offline_says_what_to_give(installed_env, tmp_path):
    result = compare(installed_env, '--gaits', 'trot', '--out', str(tmp_path / 'o'), timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == 'compare: error: nothing to compare: give bags or --offline'


@pytest.mark.parametrize('content', [None, b'', b'\x89MCAP0\r\n', b'not a bag at all'])
def test_command_on_a_bad_bag_is_one_line_and_exit_2(installed_env, tmp_path, content):
    bag = tmp_path / 'run.mcap'
    if content is not None:
        bag.write_bytes(content)
    result = compare(installed_env, str(bag), '--out', str(tmp_path / 'o'), timeout=60)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr and result.stdout == ''
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('compare: error: ') and 'run.mcap' in lines[0]
