"""The offline runner: step limits, a record streamed in chunks, the memory check."""

import math

import numpy as np
import pytest

from quad_bg_sim import runner
from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.models import MODELS
from quad_bg_sim.runner import (accuracy_warning, check_record_fits, check_steps, run,
                                run_streamed, RunConfig, step_limits)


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
