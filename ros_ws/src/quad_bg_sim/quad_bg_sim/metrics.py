"""
Run metrics (MODEL.md §11) from a :class:`~quad_bg_sim.record.RunRecord`.

One code path: offline runs and recorded bags both become a RunRecord first. Energies come
from the cumulative group energies, so the positive-only drive energy is the sum of each motor's
positive increments between samples (its resolution is the sample period).
"""

from typing import Any

import numpy as np

from .record import RunRecord


def _per_joint(record: RunRecord, values: np.ndarray) -> dict[str, float]:
    return {j: float(v) for j, v in zip(record.joints, values)}


def _rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis)) if len(x) else np.full(x.shape[1:], np.nan)


def compute_metrics(record: RunRecord) -> dict[str, Any]:
    """
    Compute the metrics dictionary of one run (the ``simulate --json`` object).

    :return: keys ``model``, ``gait``, ``duration_s``, ``wall_s``, ``rtf``,
        ``tracking_rms_rad``, ``max_angle_rad``, ``min_angle_rad``, ``energy_J`` (net,
        positive), ``mechanical_work_J``, ``dissipated_J``, ``power_balance_max_rel``,
        ``energy_balance_rel`` and, for walking models, ``distance_x_m``, ``drift_y_m``,
        ``heading_rad``, ``mean_speed_mps``, ``cost_of_transport``, ``stance_fraction``,
        ``slip_mean_mps``, ``tracking_rms_stance_rad``, ``tracking_rms_swing_rad``.
    """
    duration = float(record.t[-1] - record.t[0]) if len(record.t) > 1 else 0.0
    wall = record.meta.get('wall_s')
    error = record.theta - record.reference
    drives = [i for i, n in enumerate(record.power_names) if n.startswith('drive_')]
    drive = record.energies[:, drives] - record.energies[0, drives]
    increments = np.diff(drive, axis=0)
    net = float(drive[-1].sum()) if len(drive) else 0.0
    positive = float(np.clip(increments, 0.0, None).sum())
    dissipated = {n[len('dissipated_'):]: float(record.energy(n)[-1] - record.energy(n)[0])
                  for n in record.power_names if n.startswith('dissipated_')}
    external = {n[len('source_'):]: float(record.energy(n)[-1] - record.energy(n)[0])
                for n in record.power_names if n.startswith('source_')}
    stored = float(record.stored[-1] - record.stored[0])
    balance = net + sum(external.values()) - stored - sum(dissipated.values())
    throughput = max(abs(net), positive, abs(stored), sum(abs(v) for v in dissipated.values()))
    out: dict[str, Any] = {
        'model': record.model,
        'gait': record.gait,
        'duration_s': duration,
        'wall_s': wall,
        'rtf': (duration / wall) if wall else None,
        'tracking_rms_rad': _per_joint(record, _rms(error)),
        'max_angle_rad': _per_joint(record, record.theta.max(axis=0)),
        'min_angle_rad': _per_joint(record, record.theta.min(axis=0)),
        'energy_J': {'net': net, 'positive': positive},
        'mechanical_work_J': float(record.energy('mechanical')[-1] - record.energy(
            'mechanical')[0]),
        'dissipated_J': dissipated,
        'source_J': external,
        'stored_change_J': stored,
        'power_balance_max_rel': float(np.max(record.residual)) if len(record.residual) else None,
        'energy_balance_rel': abs(balance) / throughput if throughput > 0 else 0.0,
    }
    if record.walking:
        out.update(_walking(record, error, duration, positive))
    return out


def _walking(record: RunRecord, error: np.ndarray, duration: float,
             positive: float) -> dict[str, Any]:
    x, y, psi = record.body[:, 0], record.body[:, 1], record.body[:, 2]
    distance = float(x[-1] - x[0])
    mass, g = record.meta.get('body_mass_kg'), record.meta.get('gravity', 9.81)
    cot = positive / (mass * g * distance) if mass and distance > 0 else None
    leg_of_joint = [next(i for i, leg in enumerate(record.legs) if j.startswith(leg + '_link'))
                    for j in record.joints]
    stance_of_joint = record.stance[:, leg_of_joint]
    stance_slip = record.slip[record.stance]
    return {
        'distance_x_m': distance,
        'drift_y_m': float(y[-1] - y[0]),
        'heading_rad': float(psi[-1] - psi[0]),
        'mean_speed_mps': distance / duration if duration > 0 else None,
        'cost_of_transport': cot,
        'stance_fraction': {leg: float(record.stance[:, i].mean())
                            for i, leg in enumerate(record.legs)},
        'slip_mean_mps': float(stance_slip.mean()) if stance_slip.size else 0.0,
        'tracking_rms_stance_rad': {
            j: float(_rms(error[stance_of_joint[:, i], i])) for i, j in enumerate(record.joints)},
        'tracking_rms_swing_rad': {
            j: float(_rms(error[~stance_of_joint[:, i], i])) for i, j in enumerate(record.joints)},
    }
