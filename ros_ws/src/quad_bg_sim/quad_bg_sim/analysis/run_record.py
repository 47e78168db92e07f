"""
A run as time series.

What the metrics and plots read, whether it came from the offline runner or from a recorded bag
(which carries the same quantities on its topics).

Energies are cumulative (J since the start) per group, as the plant integrates them: the
electrical energy of each motor drive (``drive_<joint>``), the motors' mechanical work
(``mechanical``), the energy each dissipative class took (``dissipated_<role>``) and the rate of
stored energy's integral (``storage``).
"""

from dataclasses import dataclass, field, fields, replace
import json
from pathlib import Path
from typing import Any
import zipfile

import numpy as np

from ..stats import jsonable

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

    def store(self, k: int, obs, reference: np.ndarray, currents: np.ndarray,
              t: float | None = None) -> None:
        """
        Store an observation as sample ``k``.

        :param obs: the plant's state, an :class:`~quad_bg_sim.observation.Observation`.
        :param reference: the joints' reference angles, rad.
        :param currents: the motor currents applied from this sample on, A.
        :param t: the sample's time, s (default the observation's stamp).
        """
        self.t[k] = obs.ns * 1e-9 if t is None else t
        self.theta[k] = obs.theta
        self.omega[k] = obs.omega
        self.reference[k] = reference
        self.currents[k] = currents
        self.energies[k] = obs.energies
        self.stored[k] = obs.stored_change
        self.residual[k] = obs.residual
        if self.walking:
            self.body[k] = obs.body
            self.stance[k] = obs.stance
            self.slip[k] = np.hypot(obs.traction[2], obs.traction[3])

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


def save_record(record: RunRecord, path: str | Path) -> Path:
    """Write a record to an ``.npz`` file (arrays, and the rest as JSON)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {f.name: getattr(record, f.name) for f in fields(record)
              if f.name not in SAMPLE_FIELDS}
    arrays = {name: getattr(record, name) for name in SAMPLE_FIELDS}
    with open(path, 'wb') as stream:
        np.savez_compressed(stream, header=np.array(json.dumps(header, default=jsonable)),
                            **arrays)
    return path


def load_record(path: str | Path) -> RunRecord:
    """
    Read a record written by :func:`save_record`.

    :raises ValueError: the file is not such a record (one line naming it and what is wrong).
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data['header']))
            arrays = {name: data[name] for name in SAMPLE_FIELDS}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f'{path}: not a run record: {exc}') from None
    problem = _header_problem(header) or _shape_problem(header, arrays)
    if problem:
        raise ValueError(f'{path}: not a run record: {problem}')
    for key in ('joints', 'legs', 'power_names'):
        header[key] = tuple(header[key])
    return RunRecord(**header, **arrays)


_HEADER_FIELDS = ('model', 'gait', 'joints', 'legs', 'walking', 'power_names', 'meta')


def _header_problem(header: Any) -> str | None:
    if not isinstance(header, dict):
        return f'the header is a JSON {type(header).__name__}, not an object'
    missing = [k for k in _HEADER_FIELDS if k not in header]
    unknown = sorted(set(header) - set(_HEADER_FIELDS))
    if missing or unknown:
        return '; '.join(filter(None, [missing and f"the header lacks {', '.join(missing)}",
                                       unknown and f"unknown header keys {', '.join(unknown)}"]))
    names = ('joints', 'legs', 'power_names')
    bad = [k for k in names if not (isinstance(header[k], list)
                                    and all(isinstance(v, str) for v in header[k]))]
    if not isinstance(header['model'], str):
        bad.append('model')
    if not (header['gait'] is None or isinstance(header['gait'], str)):
        bad.append('gait')
    if not isinstance(header['walking'], bool):
        bad.append('walking')
    if not isinstance(header['meta'], dict):
        bad.append('meta')
    return f"header values of the wrong type: {', '.join(bad)}" if bad else None


def _shape_problem(header: dict, arrays: dict[str, np.ndarray]) -> str | None:
    if arrays['t'].ndim != 1:
        return f"t has shape {arrays['t'].shape}, not one time per sample"
    n = len(arrays['t'])
    nj, nl, ng = len(header['joints']), len(header['legs']), len(header['power_names'])
    expected = {'t': (n,), 'theta': (n, nj), 'omega': (n, nj), 'reference': (n, nj),
                'currents': (n, nj), 'body': (n, 6), 'stance': (n, nl), 'slip': (n, nl),
                'energies': (n, ng), 'stored': (n,), 'residual': (n,)}
    bad = [f'{name} {arrays[name].shape} (expected {shape})'
           for name, shape in expected.items() if arrays[name].shape != shape]
    return f"arrays of the wrong shape: {', '.join(bad)}" if bad else None
