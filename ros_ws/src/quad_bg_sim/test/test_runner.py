"""The offline runner: step limits, a record streamed in chunks, the memory check."""

import math

import numpy as np
import pytest

from quad_bg_sim import runner
from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.analysis.run_record import SAMPLE_FIELDS
from quad_bg_sim.models import build_model, MODELS
from quad_bg_sim.runner import (accuracy_warning, check_record_fits, check_steps,
                                control_period_problem, run, run_streamed, RunConfig,
                                step_limits)
from quad_gait.gaits import load_models


def test_every_model_has_step_limits_and_its_defaults_are_inside_them():
    for model_id in MODELS:
        lim = step_limits(model_id)
        assert lim.min_physics_step < lim.accurate_physics_step <= lim.max_physics_step
        assert lim.max_physics_step <= lim.max_control_period
        check_steps(model_id, 1e-3, 2e-3)


def test_a_step_outside_the_stable_range_is_refused_naming_the_option():
    with pytest.raises(ValueError, match=r'^--step: physics step 0.1 s is above the largest '
                                         r"stable step of model 'quad'"):
        check_steps('quad', 0.1, 0.1, '--step', '--control-period')
    with pytest.raises(ValueError, match=r'^--control-period: control period 0.1 s'):
        check_steps('quad', 1e-3, 0.1, '--step', '--control-period')
    with pytest.raises(ValueError, match=r'^physics_step: physics step 1e-07 s is below'):
        check_steps('quad', 1e-7, 2e-3)


def test_run_refuses_an_unstable_step_before_running():
    with pytest.raises(ValueError, match='largest stable step'):
        run(RunConfig(model='quad', gait='trot', physics_step=0.1, control_period=0.1))


def test_accuracy_warning_gives_the_measured_error():
    lim = step_limits('quad3d_held')
    assert accuracy_warning('quad3d_held', 1e-3, lim.energy_tolerance / 2) is None
    assert accuracy_warning('quad3d_held', 1e-3, None) is None
    text = accuracy_warning('quad3d_held', 1e-3, 10 * lim.energy_tolerance)
    assert text.startswith('warning: energy-balance error 0.01 ')
    assert 'accurate step' in accuracy_warning('quad3d_held', 5e-3, None)
    text = accuracy_warning('quad3d_held', 2 * lim.accurate_physics_step, 1e-9)
    assert text.startswith('warning: energy-balance error 1e-09') and 'accurate step' in text
    assert accuracy_warning('quad', 1e-3, math.nan).startswith('warning:')


def test_the_record_is_refused_when_it_does_not_fit_in_memory():
    with pytest.raises(ValueError, match=r'^--record-duration 1e\+06 s: the run record would '
                                         r'take 2.5 GB'):
        check_record_fits(5_000_000, 500, '--record-duration 1e+06 s', available=1_000_000_000)
    check_record_fits(1000, 500, 'x', available=1_000_000_000)


def test_a_huge_duration_is_not_preallocated(monkeypatch):
    # 1e6 s at 500 samples/s: a pre-allocated record would be hundreds of GB. Stop the run at
    # its first progress report: by then it must have allocated only a chunk.
    class Stop(Exception):
        pass

    def stop(_):
        raise Stop

    with pytest.raises(Stop):
        run_streamed(RunConfig(model='leg', duration=1e6, record_duration=1.0), stop)


def test_a_whole_run_record_that_cannot_fit_is_refused():
    with pytest.raises(ValueError, match=r'^duration 1e\+09 s: the run record would take'):
        run(RunConfig(model='leg', duration=1e9))


@pytest.mark.parametrize('model_id', ['leg', 'quad'])
def test_metrics_streamed_in_chunks_match_the_whole_record(monkeypatch, model_id):
    config = RunConfig(model=model_id, duration=1.0)
    whole = compute_metrics(run(config))
    monkeypatch.setattr(runner, 'CHUNK_SAMPLES', 37)
    record, streamed = run_streamed(config)
    assert len(record.t) == 501 and not record.meta['record_truncated']
    capped, capped_metrics = run_streamed(RunConfig(model=model_id, duration=1.0,
                                                    record_duration=0.2))
    assert len(capped.t) == 101 and capped.meta['record_truncated']
    assert capped_metrics['record_truncated'] == {
        'record_duration_s': 0.2, 'samples_kept': 101, 'samples_run': 501}
    np.testing.assert_array_equal(capped.theta, record.theta[:101])
    for metrics in (streamed, capped_metrics):
        _assert_close(whole, metrics)


def _assert_close(a, b, path=''):
    for key, value in a.items():
        if key in ('wall_s', 'rtf'):
            continue
        if isinstance(value, dict):
            _assert_close(value, b[key], f'{path}{key}.')
        elif isinstance(value, float):
            assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), path + key
        else:
            assert b[key] == value, path + key


@pytest.mark.parametrize('model_id', ['leg', 'quad'])
def test_a_record_streamed_in_chunks_is_the_whole_run_record(monkeypatch, model_id):
    config = RunConfig(model=model_id, duration=0.5)
    whole = run(config)
    monkeypatch.setattr(runner, 'CHUNK_SAMPLES', 37)      # 251 samples: 6 full chunks and 29
    streamed = run(config)
    for name in SAMPLE_FIELDS:
        a, b = getattr(whole, name), getattr(streamed, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert (streamed.model, streamed.gait) == (whole.model, whole.gait)
    assert streamed.joints == whole.joints


def test_the_same_configuration_gives_the_same_record_bit_for_bit():
    config = RunConfig(model='biped_single', duration=0.3)
    first, second = run(config), run(config)
    for name in SAMPLE_FIELDS:
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name),
                                      err_msg=name)


def test_samples_are_at_the_exact_control_instants():
    record = run(RunConfig(model='leg', duration=0.2, control_period=4e-3))
    np.testing.assert_array_equal(record.t, np.round(np.arange(51) * 4e-3, 9))


@pytest.mark.parametrize('kept, samples, truncated', [
    (0.0, 1, True), (0.0031, 3, True), (0.05, 26, True), (0.1, 51, False), (5.0, 51, False)])
def test_record_duration_keeps_the_first_samples(kept, samples, truncated):
    whole = run(RunConfig(model='leg', duration=0.1))
    record, metrics = run_streamed(RunConfig(model='leg', duration=0.1, record_duration=kept))
    assert len(record.t) == samples and record.meta['record_truncated'] is truncated
    for name in SAMPLE_FIELDS:
        np.testing.assert_array_equal(getattr(record, name), getattr(whole, name)[:samples])
    if truncated:
        assert metrics['record_truncated'] == {'record_duration_s': kept,
                                               'samples_kept': samples, 'samples_run': 51}
    else:
        assert 'record_truncated' not in metrics
    assert metrics['duration_s'] == pytest.approx(0.1)


def test_progress_is_reported_in_order_up_to_the_end():
    seen = []
    run(RunConfig(model='leg', duration=3.0), seen.append)
    assert seen == pytest.approx([1 / 3, 2 / 3, 1.0])


@pytest.mark.parametrize('changes, message', [
    ({'duration': 0}, 'duration must be a positive number of seconds, got 0'),
    ({'duration': -1.0}, 'duration must be a positive number of seconds, got -1.0'),
    ({'duration': math.inf}, 'duration must be a positive number of seconds, got inf'),
    ({'physics_step': math.nan}, 'physics_step must be a positive number of seconds, got nan'),
    ({'control_period': '2ms'}, "control_period must be a positive number of seconds, got '2ms'"),
    ({'record_duration': -0.5}, 'record_duration must be a number of seconds >= 0, got -0.5'),
    ({'record_duration': math.nan}, 'record_duration must be a number of seconds >= 0, got nan'),
    ({'control_period': 2.5e-3}, r'control_period 0.0025 s must be a whole number of physics '
                                 r'steps \(0.001 s\)'),
    ({'control_period': 5e-4}, r'control_period 0.0005 s must be a whole number of physics '
                               r'steps \(0.001 s\)'),
])
def test_a_bad_run_configuration_is_one_line_naming_the_setting(changes, message):
    with pytest.raises(ValueError, match=f'^{message}$'):
        RunConfig(model='leg', **changes)


def test_the_step_limits_themselves_are_accepted():
    lim = step_limits('quad')
    check_steps('quad', lim.max_physics_step, lim.max_control_period)
    check_steps('quad', lim.min_physics_step, lim.max_control_period)
    assert control_period_problem('quad', lim.max_control_period) is None
    problem = control_period_problem('quad', 2 * lim.max_control_period, '--control-period')
    assert problem.startswith('--control-period: control period ') and '\n' not in problem


@pytest.mark.parametrize('content, message', [
    (None, 'cannot read'),
    ('models: [\n', "no valid step limits for model 'leg'"),
    ('models: {quad: {max_physics_step: 0.01}}\n', "no valid step limits for model 'leg'"),
    ('energy_tolerance: 0.001\nmin_physics_step: 1e-5\nmodels: {leg: {max_physics_step: x, '
     'max_control_period: 0.01, accurate_physics_step: 0.01}}\n',
     "no valid step limits for model 'leg'"),
])
def test_a_bad_step_limits_file_is_one_line_naming_it(tmp_path, content, message):
    path = tmp_path / 'step_limits.yaml'
    if content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=message) as info:
        step_limits('leg', str(path))
    assert str(info.value).startswith(f'{path}: ') and '\n' not in str(info.value)


def test_an_unknown_gait_or_one_without_the_models_legs_is_refused():
    with pytest.raises(ValueError, match=r"^unknown gait 'gallop' \(valid: .*trot"):
        run(RunConfig(model='quad', gait='gallop', duration=0.1))
    with pytest.raises(ValueError, match=r"^gait 'swing' does not define leg 'front_left' of "
                                         r"model 'quad' \(gaits for it: .*trot"):
        run(RunConfig(model='quad', gait='swing', duration=0.1))


def test_the_models_built_are_the_model_table_of_quad_gait():
    # One model table (quad_gait config/gaits.yaml): a model added here only, or there only,
    # fails; the legs of every model as built are the table's, in its order.
    table = load_models()
    assert list(MODELS) == list(table)
    for model_id, entry in table.items():
        assert build_model(model_id).legs == entry.legs, model_id
