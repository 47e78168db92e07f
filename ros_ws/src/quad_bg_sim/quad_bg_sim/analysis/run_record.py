"""
A run as time series.

What the metrics and plots read, whether it came from the offline runner or from a recorded bag
(which carries the same quantities on its topics).

Energies are cumulative (J since the start) per group, as the plant integrates them: the
electrical energy of each motor drive (``drive_<joint>``), the motors' mechanical work
(``mechanical``), the energy each dissipative class took (``dissipated_<role>``) and the rate of
stored energy's integral (``storage``).
"""

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

# The per-sample arrays of a RunRecord, in field order.
SAMPLE_FIELDS = ('t', 'theta', 'omega', 'reference', 'currents', 'body', 'stance', 'slip',
                 'energies', 'stored', 'residual')


@dataclass
class RunRecord:
    """
    Sampled run.

    Arrays have one row per sample: ``t`` (n,), ``theta``/``omega``/``reference``/``currents``
    (n, joints), ``body`` (n, 6: x, y, ψ, u, v, ω), ``stance`` (n, legs), ``slip`` (n, legs),
    ``energies`` (n, groups), ``stored`` (n,), ``residual`` (n,): the relative power-balance
    residual at each sample.
    """

    model: str
    gait: str | None
    joints: tuple[str, ...]
    legs: tuple[str, ...]
    walking: bool
    power_names: tuple[str, ...]
    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    reference: np.ndarray
    currents: np.ndarray
    body: np.ndarray
    stance: np.ndarray
    slip: np.ndarray
    energies: np.ndarray
    stored: np.ndarray
    residual: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def bytes_per_sample(model, power_names: tuple[str, ...]) -> int:
        """Memory one sample takes, bytes (float64 arrays, a bool per leg)."""
        nj, nl = len(model.joints), len(model.legs) if model.walking else 0
        return 8 * (1 + 4 * nj + 6 + nl + len(power_names) + 2) + nl

    @classmethod
    def empty(cls, model, gait: str | None, n: int, power_names: tuple[str, ...]) -> 'RunRecord':
        """Preallocate ``n`` samples for a :class:`~quad_bg_sim.models.Model`."""
        nj, nl = len(model.joints), len(model.legs) if model.walking else 0
        names = tuple(power_names)
        return cls(
            model=model.name, gait=gait, joints=model.joints,
            legs=model.legs if model.walking else (), walking=model.walking, power_names=names,
            t=np.zeros(n), theta=np.zeros((n, nj)), omega=np.zeros((n, nj)),
            reference=np.zeros((n, nj)), currents=np.zeros((n, nj)), body=np.zeros((n, 6)),
            stance=np.zeros((n, nl), dtype=bool), slip=np.zeros((n, nl)),
            energies=np.zeros((n, len(names))), stored=np.zeros(n), residual=np.zeros(n),
            meta={'body_mass_kg': model.parameters.get('M_b'), 'gravity': model.parameters.get(
                'g', 9.81), 'parameters': dict(model.parameters), 'tables': list(model.tables)})

    def sample(self, k: int, plant, reference: np.ndarray, currents: np.ndarray,
               t: float | None = None) -> None:
        """Store the plant's state as sample ``k`` (at ``t``, default the plant's time)."""
        self.t[k] = plant.t if t is None else t
        self.theta[k] = plant.joint_positions()
        self.omega[k] = plant.joint_velocities()
        self.reference[k] = reference
        self.currents[k] = currents
        self.energies[k] = plant.energies
        self.stored[k] = plant.stored_energy() - plant.initial_energy
        self.residual[k] = plant.power_balance_residual()
        if self.walking:
            self.body[k] = plant.body_state()
            self.stance[k] = [plant.contacts[leg].stance for leg in self.legs]
            traction = plant.traction()
            self.slip[k] = [np.hypot(traction[leg][2], traction[leg][3]) for leg in self.legs]

    def part(self, start: int, stop: int) -> 'RunRecord':
        """Return samples ``start:stop`` as a record of their own (copies; meta shared)."""
        return replace(self, **{name: getattr(self, name)[start:stop].copy()
                                for name in SAMPLE_FIELDS})

    def resized(self, n: int) -> 'RunRecord':
        """Return a copy with ``n`` samples (truncated, or padded with zeros)."""
        out = {}
        for name in SAMPLE_FIELDS:
            a = getattr(self, name)
            b = np.zeros((n,) + a.shape[1:], dtype=a.dtype)
            m = min(n, len(a))
            b[:m] = a[:m]
            out[name] = b
        return replace(self, meta=dict(self.meta), **out)

    def copy_into(self, k: int, piece: 'RunRecord', n: int) -> None:
        """Store the first ``n`` samples of ``piece`` as samples ``k`` .. ``k + n - 1``."""
        for name in SAMPLE_FIELDS:
            getattr(self, name)[k:k + n] = getattr(piece, name)[:n]

    def energy(self, group: str) -> np.ndarray:
        """Cumulative energy [J] of one group over the samples."""
        return self.energies[:, self.power_names.index(group)]
