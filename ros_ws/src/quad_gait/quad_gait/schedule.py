"""
Joint-angle schedules: quartic polynomials through five knots, repeated every step.

The thesis (section 3.3) fits, for each link and step pattern, a quartic
theta(t) = a1 t^4 + a2 t^3 + a3 t^2 + a4 t + a5 through five knots of Table 3.1 by solving the
5x5 Vandermonde system (Eq. 3.1-3.8), and repeats it every step (Eq. 3.13-3.17).
"""

from dataclasses import dataclass
import math
import pathlib

import numpy as np

from quad_gait.config import as_float, check_keys, config_path, data_error, load_yaml

KNOT_TABLE = 'knots_table_3_1.yaml'
N_KNOTS = 5
LINKS = ('link1', 'link2')


def fit_quartic(knot_times, knot_values) -> np.ndarray:
    """
    Fit the quartic through five knots (thesis Eq. 3.1-3.8).

    :param knot_times: the five knot times, shape (5,), distinct.
    :param knot_values: the angles at those times, shape (5,).
    :return: coefficients, shape (5,), highest power first: a1 t^4 + a2 t^3 + ... + a5.
    :raises ValueError: wrong counts, repeated times or non-finite numbers.
    """
    times = np.asarray(knot_times, dtype=float)
    values = np.asarray(knot_values, dtype=float)
    if times.shape != (N_KNOTS,):
        raise ValueError(f'knot_times: expected {N_KNOTS} knot times, got shape {times.shape}')
    if values.shape != (N_KNOTS,):
        raise ValueError(f'knot_values: expected {N_KNOTS} values, got shape {values.shape}')
    if not np.all(np.isfinite(times)):
        raise ValueError(f'knot_times: not all finite: {times.tolist()}')
    if not np.all(np.isfinite(values)):
        raise ValueError(f'knot_values: not all finite: {values.tolist()}')
    if np.unique(times).size != N_KNOTS:
        raise ValueError(f'knot_times: repeated time in {times.tolist()}')
    return np.linalg.solve(np.vander(times, N_KNOTS), values)


@dataclass(frozen=True, eq=False)
class Schedule:
    """
    One link's periodic angle reference: a quartic repeated every ``period``.

    ``name`` is the schedule's id (``'SF1'``); ``label`` says what it is
    (``'Link1, first step'``); ``link`` and ``pattern`` are the link and step pattern the
    knot table declares it for (empty when not declared).
    """

    name: str
    coefficients: np.ndarray
    period: float = 1.0
    label: str = ''
    link: str = ''
    pattern: str = ''

    def __post_init__(self) -> None:
        coefficients = np.array(self.coefficients, dtype=float)
        if coefficients.shape != (N_KNOTS,) or not np.all(np.isfinite(coefficients)):
            raise ValueError(f'schedule {self.name!r}: coefficients must be 5 finite numbers, '
                             f'got {self.coefficients!r}')
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f'schedule {self.name!r}: period must be positive, '
                             f'got {self.period!r}')
        coefficients.flags.writeable = False
        object.__setattr__(self, 'coefficients', coefficients)
        # Plain floats for the scalar path: Horner on floats beats np.polyval at 1 kHz.
        object.__setattr__(self, '_c', tuple(float(c) for c in coefficients))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Schedule):
            return NotImplemented
        return (self.name, self.period, self.label, self.link, self.pattern) == (
            other.name, other.period, other.label, other.link, other.pattern) and bool(
            np.array_equal(self.coefficients, other.coefficients))

    def __hash__(self) -> int:
        return hash((self.name, self.period, self._c))

    def polynomial(self, tau: float) -> tuple[float, float, float]:
        """
        Evaluate the quartic itself (no wrapping) at time ``tau`` into the step.

        :param tau: time since the start of the step, s.
        :return: (angle, rate, acceleration) in rad, rad/s, rad/s^2.
        """
        a1, a2, a3, a4, a5 = self._c
        angle = (((a1 * tau + a2) * tau + a3) * tau + a4) * tau + a5
        rate = ((4.0 * a1 * tau + 3.0 * a2) * tau + 2.0 * a3) * tau + a4
        accel = (12.0 * a1 * tau + 6.0 * a2) * tau + 2.0 * a3
        return angle, rate, accel

    @property
    def start_angle(self) -> float:
        """Angle at the start of a step, rad."""
        return self._c[4]

    @property
    def end_angle(self) -> float:
        """Angle the step ends at (the quartic at t = period, before it wraps), rad."""
        return self.polynomial(self.period)[0]

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """
        Evaluate the periodic schedule at time ``t`` since the gait start.

        The quartic is evaluated at ``t mod period`` (thesis Eq. 3.13-3.17). Before the start
        (t < 0) the schedule holds its t = 0 angle at rest.

        :param t: time since the gait start, s.
        :return: (angle, rate, acceleration) in rad, rad/s, rad/s^2.
        :raises ValueError: ``t`` is not finite.
        """
        if not math.isfinite(t):
            raise ValueError(f'schedule {self.name!r}: time must be finite, got {t!r}')
        if t < 0.0:
            return self._c[4], 0.0, 0.0
        return self.polynomial(math.fmod(t, self.period))

    def evaluate_array(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Vectorised :meth:`evaluate`.

        :param t: times since the gait start, s, any shape.
        :return: (angle, rate, acceleration), each of the shape of ``t``.
        :raises ValueError: a time is not finite.
        """
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError(f'schedule {self.name!r}: times must be finite')
        before = t < 0.0
        tau = np.where(before, 0.0, np.fmod(np.where(before, 0.0, t), self.period))
        a1, a2, a3, a4, a5 = self._c
        angle = (((a1 * tau + a2) * tau + a3) * tau + a4) * tau + a5
        rate = np.where(before, 0.0, ((4.0 * a1 * tau + 3.0 * a2) * tau + 2.0 * a3) * tau + a4)
        accel = np.where(before, 0.0, (12.0 * a1 * tau + 6.0 * a2) * tau + 2.0 * a3)
        return angle, rate, accel


def load_knot_table(path: str | pathlib.Path | None = None) -> dict[str, Schedule]:
    """
    Load a knot table and fit its schedules.

    Layout (see config/knots_table_3_1.yaml): ``step_period`` (s), ``knot_times`` (five
    times within [0, step_period]) and ``schedules``, a mapping from schedule id to
    ``{name, link, pattern, values}`` with five knot values each; an optional ``source``.

    :param path: the YAML file; default the package's thesis Table 3.1.
    :return: schedules by id, in file order.
    :raises ValueError: a bad file; the message names the file and the bad key.
    """
    path = pathlib.Path(path) if path is not None else config_path(KNOT_TABLE)
    data = check_keys(load_yaml(path), path, '', ('step_period', 'knot_times', 'schedules'),
                      ('source',))
    period = as_float(data['step_period'], path, 'step_period', positive=True)
    times = _knot_numbers(data['knot_times'], path, 'knot_times')
    if np.any(np.diff(times) <= 0.0):
        raise data_error(path, 'knot_times', f'must be strictly increasing, got {times.tolist()}')
    if times[0] < 0.0 or times[-1] > period:
        raise data_error(path, 'knot_times',
                         f'must lie within [0, step_period = {period:g}], got {times.tolist()}')
    entries = data['schedules']
    if not isinstance(entries, dict) or not entries:
        raise data_error(path, 'schedules', 'expected a non-empty mapping of schedule ids')
    schedules = {}
    for sid, entry in entries.items():
        key = f'schedules.{sid}'
        if not isinstance(sid, str) or not sid:
            raise data_error(path, key, 'schedule ids must be non-empty strings')
        entry = check_keys(entry, path, key, ('name', 'link', 'pattern', 'values'))
        for field in ('name', 'pattern'):
            if not isinstance(entry[field], str) or not entry[field]:
                raise data_error(path, f'{key}.{field}', 'expected a non-empty string')
        if entry['link'] not in LINKS:
            raise data_error(path, f'{key}.link',
                             f'expected one of {", ".join(LINKS)}, got {entry["link"]!r}')
        values = _knot_numbers(entry['values'], path, f'{key}.values')
        schedules[sid] = Schedule(name=sid, coefficients=fit_quartic(times, values),
                                  period=period, label=entry['name'], link=entry['link'],
                                  pattern=entry['pattern'])
    return schedules


def _knot_numbers(value: object, path: pathlib.Path, key: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != N_KNOTS:
        raise data_error(path, key, f'expected a list of {N_KNOTS} numbers, got {value!r}')
    return np.array([as_float(v, path, f'{key}[{i}]') for i, v in enumerate(value)])
