"""
Run metrics (MODEL.md §11) from a :class:`~quad_bg_sim.analysis.run_record.RunRecord`.

One code path: offline runs and recorded bags both become a RunRecord first. Energies come
from the cumulative group energies, so the positive-only drive energy is the sum of each motor's
positive increments between samples (its resolution is the sample period).
"""

from typing import Any

import numpy as np

from .run_record import RunRecord


def _per_joint(record: RunRecord, values: np.ndarray) -> dict[str, float]:
    return {j: float(v) for j, v in zip(record.joints, values)}


def _rms(sum_squares: np.ndarray, count: np.ndarray | int) -> np.ndarray:
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(np.asarray(count) > 0, np.sqrt(sum_squares / np.maximum(count, 1)),
                        np.nan)


class MetricsAccumulator:
    """
    The run metrics computed over consecutive pieces of a run, in constant memory.

    Feed the samples in order with :meth:`add` (pieces of a :class:`RunRecord` with the same
    model; one piece is the whole run), then :meth:`result`. Every metric is a first/last
    difference, an extreme or a sum over the samples, so the pieces may be dropped once
    added: a long run's metrics cover the whole run while its record is capped.
    """

    def __init__(self) -> None:
        self.n = 0
        self._first: RunRecord | None = None
        self._last: RunRecord | None = None

    def add(self, piece: RunRecord) -> None:
        """Add the next samples of the run (``piece`` is read now, not kept)."""
        if len(piece.t) == 0:
            return
        error = piece.theta - piece.reference
        drives = [i for i, n in enumerate(piece.power_names) if n.startswith('drive_')]
        drive = piece.energies[:, drives]
        if self._last is not None:
            drive = np.vstack([self._last.energies[-1:, drives], drive])
        positive = float(np.clip(np.diff(drive, axis=0), 0.0, None).sum())
        sums = {
            'squares': np.sum(np.square(error), axis=0), 'positive': positive,
            'max': piece.theta.max(axis=0), 'min': piece.theta.min(axis=0),
            'residual': float(np.max(piece.residual)),
        }
        if piece.walking:
            leg_of_joint = [next(i for i, leg in enumerate(piece.legs)
                                 if j.startswith(leg + '_link')) for j in piece.joints]
            stance = piece.stance[:, leg_of_joint]
            stance_slip = piece.slip[piece.stance]
            joints = range(len(piece.joints))
            sums.update({
                'stance': piece.stance.sum(axis=0), 'slip': float(stance_slip.sum()),
                'slip_n': stance_slip.size,
                'stance_squares': np.array([np.sum(np.square(error[stance[:, i], i]))
                                            for i in joints]),
                'stance_n': stance.sum(axis=0),
                'swing_squares': np.array([np.sum(np.square(error[~stance[:, i], i]))
                                           for i in joints]),
                'swing_n': (~stance).sum(axis=0)})
        if self._first is None:
            self._first, self._sums = _row(piece, 0), sums
        else:
            acc = self._sums
            for key, value in sums.items():
                if key == 'max':
                    acc[key] = np.maximum(acc[key], value)
                elif key == 'min':
                    acc[key] = np.minimum(acc[key], value)
                elif key == 'residual':
                    acc[key] = max(acc[key], value)
                else:
                    acc[key] = acc[key] + value
        self._last = _row(piece, -1)
        self.n += len(piece.t)

    def result(self, wall: float | None = None) -> dict[str, Any]:
        """Return the metrics (see :func:`compute_metrics`) of the samples added."""
        first, last = self._first, self._last
        if first is None or last is None:
            raise ValueError('no samples: a run needs at least one')
        acc = self._sums
        record = first
        duration = float(last.t[0] - first.t[0]) if self.n > 1 else 0.0

        def change(name: str) -> float:
            i = record.power_names.index(name)
            return float(last.energies[0, i] - first.energies[0, i])

        drives = [i for i, n in enumerate(record.power_names) if n.startswith('drive_')]
        net = float((last.energies[0, drives] - first.energies[0, drives]).sum())
        positive = acc['positive']
        dissipated = {n[len('dissipated_'):]: change(n) for n in record.power_names
                      if n.startswith('dissipated_')}
        external = {n[len('source_'):]: change(n) for n in record.power_names
                    if n.startswith('source_')}
        stored = float(last.stored[0] - first.stored[0])
        balance = net + sum(external.values()) - stored - sum(dissipated.values())
        throughput = max(abs(net), positive, abs(stored),
                         sum(abs(v) for v in dissipated.values()))
        out: dict[str, Any] = {
            'model': record.model,
            'gait': record.gait,
            'duration_s': duration,
            'wall_s': wall,
            'rtf': (duration / wall) if wall else None,
            'tracking_rms_rad': _per_joint(record, _rms(acc['squares'], self.n)),
            'max_angle_rad': _per_joint(record, acc['max']),
            'min_angle_rad': _per_joint(record, acc['min']),
            'energy_J': {'net': net, 'positive': positive},
            'mechanical_work_J': change('mechanical'),
            'dissipated_J': dissipated,
            'source_J': external,
            'stored_change_J': stored,
            'power_balance_max_rel': acc['residual'],
            'energy_balance_rel': abs(balance) / throughput if throughput > 0 else 0.0,
        }
        if record.walking:
            out.update(self._walking(first, last, duration, positive))
        return out

    def _walking(self, first: RunRecord, last: RunRecord, duration: float,
                 positive: float) -> dict[str, Any]:
        acc = self._sums
        distance = float(last.body[0, 0] - first.body[0, 0])
        mass, g = first.meta.get('body_mass_kg'), first.meta.get('gravity', 9.81)
        cot = positive / (mass * g * distance) if mass and distance > 0 else None
        return {
            'distance_x_m': distance,
            'drift_y_m': float(last.body[0, 1] - first.body[0, 1]),
            'heading_rad': float(last.body[0, 2] - first.body[0, 2]),
            'mean_speed_mps': distance / duration if duration > 0 else None,
            'cost_of_transport': cot,
            'stance_fraction': {leg: float(acc['stance'][i] / self.n)
                                for i, leg in enumerate(first.legs)},
            'slip_mean_mps': acc['slip'] / acc['slip_n'] if acc['slip_n'] else 0.0,
            'tracking_rms_stance_rad': _per_joint(
                first, _rms(acc['stance_squares'], acc['stance_n'])),
            'tracking_rms_swing_rad': _per_joint(
                first, _rms(acc['swing_squares'], acc['swing_n'])),
        }


def _row(record: RunRecord, k: int) -> RunRecord:
    # One sample of a record, as a record of one sample (a copy: the piece may be reused).
    k = k % len(record.t)
    return record.part(k, k + 1)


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
    acc = MetricsAccumulator()
    acc.add(record)
    return acc.result(record.meta.get('wall_s'))
