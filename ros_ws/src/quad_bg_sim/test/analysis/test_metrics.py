"""
Run metrics on hand-built run records whose every metric is known in closed form.

The records are not simulated: each series is written from a formula (a body moving at a
constant speed, a drive delivering a constant or a sinusoidal power, a known stance pattern),
so each metric has an exact expected value.
"""

import math

import numpy as np
import pytest

from quad_bg_sim.analysis.metrics import compute_metrics, MetricsAccumulator
from quad_bg_sim.analysis.run_record import RunRecord

LEGS = ('front', 'rear')
JOINTS = ('front_link1', 'front_link2', 'rear_link1', 'rear_link2')
GROUPS = ('drive_front_link1', 'drive_front_link2', 'drive_rear_link1', 'drive_rear_link2',
          'mechanical', 'dissipated_armature_resistance', 'dissipated_foot_friction',
          'source_gravity', 'storage')
MASS, G = 600.0, 9.81


def make_record(n=101, dt=0.01, walking=True, speed=0.5, drift=0.02, yaw_rate=0.01,
                drive_power=(10.0, 20.0, 5.0, 0.0), offset=0.01, mass=MASS):
    """
    Build a record of ``n`` samples ``dt`` apart with constant rates.

    The body moves at ``speed`` (x) and ``drift`` (y) m/s and turns at ``yaw_rate``; each drive
    delivers a constant power; the mechanical work is half the drive energy, the armature
    takes a quarter, the feet a tenth, gravity gives 1 W and the rest is stored, so the energy
    balance closes exactly. Angles track their reference with a constant ``offset``.
    """
    t = np.arange(n) * dt
    nj, nl = len(JOINTS), len(LEGS) if walking else 0
    drive = np.outer(t, drive_power)
    total = drive.sum(axis=1)
    mechanical, armature, feet, gravity = 0.5 * total, 0.25 * total, 0.1 * total, 1.0 * t
    stored = total + gravity - armature - feet
    energies = np.column_stack([drive, mechanical, armature, feet, gravity, stored])
    reference = np.outer(np.sin(t), np.arange(1, nj + 1) * 0.1)
    stance = np.zeros((n, nl), dtype=bool)
    if walking:
        stance[:, 0] = np.arange(n) % 4 != 0          # front leg: 3 samples in 4 in stance
        stance[:, 1] = True
    body = np.column_stack([speed * t, drift * t, yaw_rate * t, np.full(n, speed),
                            np.full(n, drift), np.full(n, yaw_rate)])
    residual = np.full(n, 1e-12)
    residual[n // 2] = 3e-9
    return RunRecord(
        model='biped' if walking else 'leg', gait='walk' if walking else None, joints=JOINTS,
        legs=LEGS if walking else (), walking=walking, power_names=GROUPS, t=t,
        theta=reference + offset, omega=np.zeros((n, nj)), reference=reference,
        currents=np.zeros((n, nj)), body=body if walking else np.zeros((n, 6)), stance=stance,
        slip=np.full((n, nl), 0.2) * (1 + np.arange(nl)), energies=energies, stored=stored,
        residual=residual, meta={'body_mass_kg': mass, 'gravity': G})


def test_distance_speed_drift_and_heading():
    m = compute_metrics(make_record())
    assert m['duration_s'] == pytest.approx(1.0)
    assert m['distance_x_m'] == pytest.approx(0.5)
    assert m['mean_speed_mps'] == pytest.approx(0.5)
    assert m['drift_y_m'] == pytest.approx(0.02)
    assert m['heading_rad'] == pytest.approx(0.01)
    assert (m['model'], m['gait']) == ('biped', 'walk')


def test_energies_of_constant_drive_powers():
    m = compute_metrics(make_record())
    # 35 W for 1 s: 35 J net, all of it positive.
    assert m['energy_J']['net'] == pytest.approx(35.0)
    assert m['energy_J']['positive'] == pytest.approx(35.0)
    assert m['mechanical_work_J'] == pytest.approx(17.5)
    assert m['dissipated_J'] == pytest.approx({'armature_resistance': 8.75,
                                               'foot_friction': 3.5})
    assert m['source_J'] == pytest.approx({'gravity': 1.0})
    assert m['stored_change_J'] == pytest.approx(35.0 + 1.0 - 8.75 - 3.5)
    assert m['energy_balance_rel'] == pytest.approx(0.0, abs=1e-12)


def test_cost_of_transport_is_the_positive_energy_per_weight_and_distance():
    m = compute_metrics(make_record())
    assert m['cost_of_transport'] == pytest.approx(35.0 / (MASS * G * 0.5))


def test_positive_energy_counts_only_the_increments_of_each_drive():
    # A drive whose power is cos(2πt): its energy sin(2πt)/2π goes up and back down; over one
    # period the net is 0 and the positive energy is the rise, 2 · 1/(2π) (sampled finely).
    r = make_record(n=1001, dt=0.001, drive_power=(0.0, 0.0, 0.0, 0.0))
    r.energies[:, 0] = np.sin(2 * np.pi * r.t) / (2 * np.pi)
    r.energies[:, 1] = -np.sin(2 * np.pi * r.t) / (2 * np.pi)
    m = compute_metrics(r)
    assert m['energy_J']['net'] == pytest.approx(0.0, abs=1e-12)
    assert m['energy_J']['positive'] == pytest.approx(2 * 2 / (2 * np.pi), rel=1e-5)


def test_the_energy_balance_names_an_unbalanced_record():
    r = make_record()
    r.stored = r.stored * 0.9                  # stored 10 % less than what went in and out
    m = compute_metrics(r)
    stored = 0.9 * (35.0 + 1.0 - 8.75 - 3.5)
    throughput = max(35.0, stored, 8.75 + 3.5)
    assert m['energy_balance_rel'] == pytest.approx((35.0 + 1.0 - stored - 12.25) / throughput)


def test_tracking_stance_slip_and_residual():
    m = compute_metrics(make_record())
    assert m['tracking_rms_rad'] == pytest.approx(dict.fromkeys(JOINTS, 0.01))
    assert m['tracking_rms_stance_rad'] == pytest.approx(dict.fromkeys(JOINTS, 0.01))
    swing = m['tracking_rms_swing_rad']
    assert swing['front_link1'] == pytest.approx(0.01) and math.isnan(swing['rear_link1'])
    # 101 samples, every fourth one from 0 in swing: 26 swing, 75 stance.
    assert m['stance_fraction'] == pytest.approx({'front': 75 / 101, 'rear': 1.0})
    assert m['slip_mean_mps'] == pytest.approx((75 * 0.2 + 101 * 0.4) / (75 + 101))
    assert m['power_balance_max_rel'] == 3e-9
    r = make_record()
    assert m['max_angle_rad'] == pytest.approx(dict(zip(JOINTS, r.theta.max(axis=0))))
    assert m['min_angle_rad'] == pytest.approx(dict(zip(JOINTS, r.theta.min(axis=0))))


def test_a_run_that_goes_backwards_or_has_no_mass_has_no_cost_of_transport():
    assert compute_metrics(make_record(speed=-0.5))['cost_of_transport'] is None
    assert compute_metrics(make_record(mass=None))['cost_of_transport'] is None


def test_a_joints_only_run_has_no_walking_metrics():
    m = compute_metrics(make_record(walking=False))
    assert 'distance_x_m' not in m and 'stance_fraction' not in m
    assert m['energy_J']['net'] == pytest.approx(35.0)


def test_a_single_sample_has_zero_duration_and_no_speed():
    m = compute_metrics(make_record(n=1))
    assert m['duration_s'] == 0.0 and m['mean_speed_mps'] is None
    assert m['energy_J'] == {'net': 0.0, 'positive': 0.0}


def test_wall_time_gives_the_real_time_factor():
    r = make_record()
    r.meta['wall_s'] = 0.25
    m = compute_metrics(r)
    assert m['wall_s'] == 0.25 and m['rtf'] == pytest.approx(4.0)
    assert compute_metrics(make_record())['rtf'] is None


@pytest.mark.parametrize('cuts', [[50], [1, 2, 3], [10, 11, 60, 100], list(range(1, 1001, 7))])
def test_metrics_of_pieces_are_the_metrics_of_the_whole(cuts):
    r = make_record(n=1001, dt=0.001)
    r.energies[:, 0] = np.sin(2 * np.pi * r.t) / (2 * np.pi)     # a drive that goes both ways
    whole = compute_metrics(r)
    acc = MetricsAccumulator()
    edges = [0, *cuts, len(r.t)]
    for start, stop in zip(edges, edges[1:]):
        acc.add(r.part(start, stop))
    acc.add(r.part(0, 0))                   # an empty piece changes nothing
    pieces = acc.result()
    assert acc.n == len(r.t)
    _assert_same(whole, pieces)


def test_no_samples_is_one_clear_error():
    with pytest.raises(ValueError, match='^no samples: a run needs at least one$'):
        MetricsAccumulator().result()


def _assert_same(a, b, path=''):
    assert set(a) == set(b), path
    for key, value in a.items():
        if isinstance(value, dict):
            _assert_same(value, b[key], f'{path}{key}.')
        elif isinstance(value, float) and math.isnan(value):
            assert math.isnan(b[key]), path + key
        elif isinstance(value, float):
            assert b[key] == pytest.approx(value, rel=1e-12, abs=1e-15), path + key
        else:
            assert b[key] == value, path + key
