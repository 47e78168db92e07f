"""
Planar walking over the thesis' 10 s.

Forward motion, straight paths, mirror symmetry, static stability of the amble, tracking under
load and the power balance with contact and friction.

The 10 s runs are shared by every test of the module (each takes 1-8 s of CPU).
"""

from typing import Callable

import numpy as np
import pytest

from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.analysis.run_record import RunRecord
from quad_bg_sim.runner import run, RunConfig

DURATION = 10.0

# (model, gait) of every walking run the thesis makes (MODEL.md 9).
WALKING = [('quad', 'trot'), ('quad', 'pace'), ('quad', 'bound'), ('quad', 'amble'),
           ('biped', 'walk'), ('biped_single', 'walk')]
DYNAMIC = [run_id for run_id in WALKING if run_id[1] != 'amble']
EVERY = WALKING + [('leg', 'swing')]

Runs = Callable[..., tuple[RunRecord, dict]]


@pytest.fixture(scope='module')
def runs() -> Runs:
    """Return ``get(model, gait, mirrored=False)`` -> (record, metrics) of a 10 s run."""
    cache: dict[tuple, tuple[RunRecord, dict]] = {}

    def get(model: str, gait: str, mirrored: bool = False) -> tuple[RunRecord, dict]:
        key = (model, gait, mirrored)
        if key not in cache:
            record = run(RunConfig(model=model, gait=gait, duration=DURATION, mirrored=mirrored))
            cache[key] = (record, compute_metrics(record))
        return cache[key]
    return get


def ids(run_ids) -> list[str]:
    return [f'{model}-{gait}' for model, gait in run_ids]


@pytest.mark.slow
@pytest.mark.parametrize('model,gait', DYNAMIC, ids=ids(DYNAMIC))
def test_dynamic_gaits_move_forward(runs, model, gait):
    _, m = runs(model, gait)
    assert m['distance_x_m'] > 0.0
    assert m['mean_speed_mps'] == pytest.approx(m['distance_x_m'] / m['duration_s'])
    # Thesis: the dynamically stable gaits travel farther than the amble, by far here.
    assert m['distance_x_m'] > 10 * abs(runs('quad', 'amble')[1]['distance_x_m'])


@pytest.mark.slow
@pytest.mark.parametrize('gait', ['trot', 'bound'])
def test_trot_and_bound_walk_straight(runs, gait):
    record, m = runs('quad', gait)
    assert abs(m['drift_y_m']) < 0.01
    assert abs(m['heading_rad']) < 0.01
    # Straight all along, not only at the end.
    assert np.abs(record.body[:, 1]).max() < 0.01
    assert np.abs(record.body[:, 2]).max() < 0.01


@pytest.mark.slow
@pytest.mark.parametrize('model,gait', WALKING + [('quad', 'pace_mirrored')],
                         ids=ids(WALKING) + ['quad-pace-mirrored'])
def test_body_state_stays_finite(runs, model, gait):
    mirrored = gait.endswith('_mirrored')
    record, _ = runs(model, gait.removesuffix('_mirrored'), mirrored)
    assert len(record.t) == round(DURATION / 2e-3) + 1
    for name in ('body', 'theta', 'omega', 'currents', 'energies', 'slip'):
        assert np.isfinite(getattr(record, name)).all(), name
    # Plausible, not just finite: the body moves at walking speed, links stay near the schedule.
    assert np.abs(record.body[:, 3:5]).max() < 5.0
    assert np.abs(record.theta - record.reference).max() < 0.2


@pytest.mark.slow
def test_mirrored_pace_walks_the_mirrored_path(runs):
    record, m = runs('quad', 'pace')
    mirror, mm = runs('quad', 'pace', mirrored=True)
    # Pace turns, so the mirror check compares two paths that are not the same.
    assert abs(m['heading_rad']) > 0.5 and abs(m['drift_y_m']) > 0.5
    np.testing.assert_array_equal(record.t, mirror.t)
    np.testing.assert_allclose(mirror.body[:, 0], record.body[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(mirror.body[:, 1], -record.body[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(mirror.body[:, 2], -record.body[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(mirror.body[:, 5], -record.body[:, 5], rtol=0, atol=1e-9)
    assert mm['distance_x_m'] == pytest.approx(m['distance_x_m'], abs=1e-9)
    assert mm['drift_y_m'] == pytest.approx(-m['drift_y_m'], abs=1e-9)
    assert mm['heading_rad'] == pytest.approx(-m['heading_rad'], abs=1e-9)
    # The legs swap sides: each leg's stance is its mirror image's.
    swap = {'front_left': 'front_right', 'front_right': 'front_left',
            'rear_left': 'rear_right', 'rear_right': 'rear_left'}
    for leg, other in swap.items():
        i, j = record.legs.index(leg), mirror.legs.index(other)
        np.testing.assert_array_equal(mirror.stance[:, j], record.stance[:, i], err_msg=leg)


@pytest.mark.slow
def test_amble_keeps_three_feet_on_the_ground(runs):
    record, m = runs('quad', 'amble')
    in_stance = record.stance.sum(axis=1)
    assert in_stance.min() >= 3
    # Every leg takes its turn in swing: the check is not met by legs that never move.
    assert (~record.stance).any(axis=0).all()
    assert all(f < 1.0 for f in m['stance_fraction'].values())


@pytest.mark.slow
def test_trot_tracks_the_schedule_under_load(runs):
    record, m = runs('quad', 'trot')
    assert set(m['tracking_rms_rad']) == set(record.joints)
    for joint, rms in m['tracking_rms_rad'].items():
        assert rms < 0.02, joint
    # The load is real: feet slip against friction and the servo works for it.
    assert m['dissipated_J']['foot_friction'] > 0.0
    assert m['slip_mean_mps'] > 0.0


@pytest.mark.slow
@pytest.mark.parametrize('model,gait', EVERY, ids=ids(EVERY))
def test_power_balance_with_contact_and_friction(runs, model, gait):
    record, m = runs(model, gait)
    assert m['power_balance_max_rel'] < 1e-6
    # The cumulative balance closes to the integrator's accuracy (see the step-halving test).
    assert m['energy_balance_rel'] < 1e-5
    if record.walking:
        assert m['dissipated_J']['foot_friction'] > 0.0
        switched = np.diff(record.stance.astype(int), axis=0) != 0
        assert switched.any(), 'no foot ever touched down or lifted off'


@pytest.mark.parametrize('model,gait', EVERY, ids=ids(EVERY))
def test_energy_balance_shrinks_when_the_step_is_halved(model, gait):
    rel = [compute_metrics(run(RunConfig(model=model, gait=gait, duration=1.0,
                                         physics_step=step)))['energy_balance_rel']
           for step in (1e-3, 5e-4)]
    # A second-order integrator and trapezoidal energies: about a quarter; at least a half.
    assert rel[1] < 0.5 * rel[0], rel
