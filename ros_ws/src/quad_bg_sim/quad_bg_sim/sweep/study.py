"""
Study files: what a sweep runs, and the design points they make.

A study names the model, gait and duration, the parameters to vary, the design, the metrics to
keep and an optional objective.

A study file is YAML (docs/studies.md, config/studies/*.yaml)::

    name: traction_trot            # optional; default the file's stem
    model: quad
    gait: trot                     # or a list, [trot, pace, bound]: the design runs per gait
    duration: 5.0                  # simulated seconds of each run
    physics_step: 0.001            # optional, as simulate --step (and --control-period, --method)
    fixed: {R_m: 0.2}              # optional: settings of every run
    parameters:                    # the axes, each a setting name (quad_bg_sim.settings)
      mu_f: [0.3, 0.5, 0.7]                               # a list of values
      servo.natural_frequency: {from: 90, to: 150, steps: 4}   # a range (num = steps)
      v_reg: {distribution: loguniform, low: 0.001, high: 0.1}
      R_m: {distribution: normal, mean: 0.1, sd: 0.01}
    design: grid                   # grid | random | lhs
    samples: 40                    # random and lhs: the number of points (per gait)
    seed: 1                        # random, lhs and the distributions
    metrics: [distance_x_m, slip_mean_mps, energy_J.positive]
    objective: {maximise: distance_x_m}   # optional, for optimise

Designs: ``grid`` is the product of the axes (lists and ranges only, a range being its
``steps`` values, ``scale: log`` spaced geometrically); ``random`` draws each axis
independently (a list: one of its values; a range: uniform on [from, to], log-uniform with
``scale: log``; a distribution: a draw) with ``numpy.random.default_rng(seed)``; ``lhs`` is a
Latin hypercube (``scipy.stats.qmc.LatinHypercube(seed=seed)``) mapped through each axis the
same way (a list: the stratum's value; normal: the inverse CDF). The same file and seed give the
same points on every machine.

Metrics are the numeric entries of ``simulate --json``, nested ones with a dot
(``energy_J.positive``, ``dissipated_J.armature_resistance``, ``stance_fraction.front_left``;
a nested name alone keeps all its entries), plus three derived ones:
``distance_per_joule_m_per_J`` (distance_x_m / energy_J.positive), ``i2r_J`` (the armature and
shunt resistances' dissipation) and ``i2r_share`` (i2r_J over all dissipation).

The objective (for ``optimise``): ``{maximise: METRIC}``, ``{minimise: METRIC}``, or a weighted
blend ``{maximise: {distance_x_m: 1.0, energy_J.positive: -1.0e-6}}`` (the sum of weight x
metric, maximised or minimised); :func:`objective_value` evaluates it on a result row.

Every problem is one line naming the file and the key (``ValueError``).
"""

from dataclasses import dataclass, field
import itertools
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ..settings import check_setting, CMD_VEL_PREFIX, setting_names, suggest

DESIGNS = ('grid', 'random', 'lhs')
DISTRIBUTIONS = ('uniform', 'normal', 'loguniform')
TOP_KEYS = ('name', 'model', 'gait', 'duration', 'physics_step', 'control_period', 'method',
            'cmd_vel', 'heading_hold', 'mirrored', 'fixed', 'parameters', 'design', 'samples',
            'seed', 'metrics', 'objective')
# Kept when the study names none (walking models; the leg keeps the last two and its tracking).
DEFAULT_METRICS = ('distance_x_m', 'mean_speed_mps', 'cost_of_transport', 'slip_mean_mps',
                   'energy_J.positive', 'energy_balance_rel')
DERIVED = ('distance_per_joule_m_per_J', 'i2r_J', 'i2r_share')
# The electrical resistances of the motors (their dissipation is the I²R loss).
I2R_ROLES = ('armature_resistance', 'shunt_resistance')
SENSES = {'maximise': 'maximise', 'maximize': 'maximise', 'minimise': 'minimise',
          'minimize': 'minimise'}
# Input columns of a result row besides the parameters.
GAIT_COLUMN = 'gait'


@dataclass(frozen=True)
class Axis:
    """
    One parameter to vary.

    :param kind: ``values`` (a list), ``range`` ({from, to, steps}) or ``distribution``.
    :param values: the list's values, or the range's ``steps`` values (for grid).
    :param low: the range's or the distribution's lower end (normal: mean - 3 sd).
    :param high: its upper end (normal: mean + 3 sd).
    :param distribution: ``uniform``, ``normal`` or ``loguniform`` (kind distribution).
    :param log: spaced or drawn on a log scale (loguniform, a range with ``scale: log``).
    """

    name: str
    kind: str
    values: tuple[float, ...] = ()
    low: float = math.nan
    high: float = math.nan
    distribution: str | None = None
    mean: float = math.nan
    sd: float = math.nan
    log: bool = False

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map values in [0, 1) onto the axis (random and lhs designs)."""
        u = np.asarray(u, dtype=float)
        if self.kind == 'values':
            k = len(self.values)
            return np.asarray(self.values)[np.minimum((u * k).astype(int), k - 1)]
        if self.distribution == 'normal':
            from scipy.special import ndtri
            return self.mean + self.sd * ndtri(np.clip(u, 1e-12, 1 - 1e-12))
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            return np.exp(lo + u * (hi - lo))
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class Objective:
    """
    What ``optimise`` looks for: the weighted sum of metrics, maximised or minimised.

    :param sense: ``maximise`` or ``minimise``.
    :param terms: (metric, weight) pairs.
    """

    sense: str
    terms: tuple[tuple[str, float], ...]

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(m for m, _ in self.terms)

    def describe(self) -> str:
        """Return ``maximise distance_x_m`` or ``minimise 1*a + 0.5*b``."""
        if len(self.terms) == 1 and self.terms[0][1] == 1.0:
            return f'{self.sense} {self.terms[0][0]}'
        return f"{self.sense} {' + '.join(f'{w:g}*{m}' for m, w in self.terms)}"


@dataclass(frozen=True)
class Study:
    """
    A parsed study file (see the module docstring).

    :param gaits: the gaits, in order (one or more); :attr:`gait` is the first.
    :param fixed: settings of every run (name, value) pairs.
    :param parameters: the axes, in file order.
    :param metrics: the kept metric columns, expanded (nested names to their entries).
    :param profile: the cmd_vel profile's segments (quad_gait Segments), or None.
    :param text: the file's text (copied next to the results, compared on ``--resume``).
    """

    name: str
    model: str
    gaits: tuple[str, ...]
    duration: float
    parameters: tuple[Axis, ...]
    design: str
    samples: int | None
    seed: int
    metrics: tuple[str, ...]
    objective: Objective | None = None
    physics_step: float = 1e-3
    control_period: float = 2e-3
    method: str | None = None
    fixed: tuple[tuple[str, float], ...] = ()
    cmd_vel_file: str | None = None
    profile: tuple | None = None
    heading_hold: str = 'auto'
    mirrored: bool = False
    path: str = ''
    text: str = field(default='', repr=False, compare=False)

    @property
    def gait(self) -> str:
        """The study's (first) gait."""
        return self.gaits[0]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.parameters)

    @property
    def input_columns(self) -> tuple[str, ...]:
        """The input columns of a result row: the gait, then every parameter."""
        return (GAIT_COLUMN,) + self.parameter_names


def _error(path: str, key: str, message: str) -> ValueError:
    return ValueError(f'{path}: {key}: {message}')


def _number(value: Any, path: str, key: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise _error(path, key, f'expected a finite number, got {value!r}')
    if positive and value <= 0:
        raise _error(path, key, f'expected a number > 0, got {value!r}')
    return float(value)


def _integer(value: Any, path: str, key: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise _error(path, key, f'expected a whole number >= {minimum}, got {value!r}')
    return value


def _check_keys(entry: Mapping, allowed: Sequence[str], path: str, key: str) -> None:
    for k in entry:
        if k not in allowed:
            raise _error(path, f'{key}.{k}' if key else str(k),
                         f'unknown key ({suggest(str(k), allowed)})')


def _axis(name: str, spec: Any, model: str, path: str) -> Axis:
    key = f'parameters.{name}'
    check_setting(model, name, None, f'{path}: {key}')
    if isinstance(spec, list):
        if not spec:
            raise _error(path, key, 'empty list: give at least one value')
        values = tuple(_number(v, path, f'{key}[{i}]') for i, v in enumerate(spec))
        axis = Axis(name, 'values', values, min(values), max(values))
    elif isinstance(spec, Mapping) and 'distribution' in spec:
        dist = spec['distribution']
        if dist not in DISTRIBUTIONS:
            raise _error(path, f'{key}.distribution', f'unknown distribution {dist!r} '
                         f"(valid: {', '.join(DISTRIBUTIONS)})")
        if dist == 'normal':
            _check_keys(spec, ('distribution', 'mean', 'sd'), path, key)
            for k in ('mean', 'sd'):
                if k not in spec:
                    raise _error(path, key, f"a normal distribution needs '{k}'")
            mean = _number(spec['mean'], path, f'{key}.mean')
            sd = _number(spec['sd'], path, f'{key}.sd')
            if sd <= 0:
                raise _error(path, f'{key}.sd', f'empty range: sd {sd:g} must be > 0')
            axis = Axis(name, 'distribution', (), mean - 3 * sd, mean + 3 * sd, dist, mean, sd)
        else:
            _check_keys(spec, ('distribution', 'low', 'high'), path, key)
            for k in ('low', 'high'):
                if k not in spec:
                    raise _error(path, key, f"a {dist} distribution needs '{k}'")
            low = _number(spec['low'], path, f'{key}.low')
            high = _number(spec['high'], path, f'{key}.high')
            if not low < high:
                raise _error(path, key, f'empty range: low {low:g} must be below high {high:g}')
            if dist == 'loguniform' and low <= 0:
                raise _error(path, f'{key}.low', f'a loguniform low must be > 0, got {low:g}')
            axis = Axis(name, 'distribution', (), low, high, dist, log=dist == 'loguniform')
    elif isinstance(spec, Mapping) and ('from' in spec or 'to' in spec):
        _check_keys(spec, ('from', 'to', 'steps', 'num', 'scale'), path, key)
        for k in ('from', 'to'):
            if k not in spec:
                raise _error(path, key, f"a range needs 'from', 'to' and 'steps' (no '{k}')")
        if ('steps' in spec) == ('num' in spec):
            raise _error(path, key, "a range needs one of 'steps' or 'num' (the number of "
                         'values, both ends included)')
        count_key = 'steps' if 'steps' in spec else 'num'
        count = spec[count_key]
        if isinstance(count, int) and not isinstance(count, bool) and count < 1:
            raise _error(path, f'{key}.{count_key}', f'empty range: {count} values')
        count = _integer(count, path, f'{key}.{count_key}', 1)
        low = _number(spec['from'], path, f'{key}.from')
        high = _number(spec['to'], path, f'{key}.to')
        if count > 1 and low == high:
            raise _error(path, key, f'empty range: from = to = {low:g} with {count} values')
        scale = spec.get('scale', 'linear')
        if scale not in ('linear', 'log'):
            raise _error(path, f'{key}.scale', f"expected 'linear' or 'log', got {scale!r}")
        log = scale == 'log'
        if log and (low <= 0 or high <= 0):
            raise _error(path, key, 'a log range needs from and to > 0')
        grid = np.geomspace(low, high, count) if log else np.linspace(low, high, count)
        axis = Axis(name, 'range', tuple(float(v) for v in grid), min(low, high),
                    max(low, high), log=log)
    else:
        raise _error(path, key, 'expected a list of values, a range {from, to, steps} or a '
                     'distribution {distribution: uniform|normal|loguniform, ...}')
    for i, value in enumerate(axis.values):
        check_setting(model, name, value, f'{path}: {key}' + (f'[{i}]'
                                                              if axis.kind == 'values' else ''))
    if axis.distribution in ('uniform', 'loguniform'):
        for end in (axis.low, axis.high):
            check_setting(model, name, end, f'{path}: {key}')
    return axis


def metric_catalog(model_id: str, steered: bool = False) -> dict[str, tuple[str, ...]]:
    """
    Return the metric names of a run of ``model_id``: name -> its columns.

    A plain metric maps to itself; a nested one (``dissipated_J``) to its entries
    (``dissipated_J.armature_resistance``, ...).
    """
    from ..models import build_model
    model = build_model(model_id)
    joints, legs = model.joints, model.legs
    drives = {p.source for p in model.parts}
    g = model.graph
    dissipated = sorted({e.role for e in g.elements.values() if e.kind == 'R'})
    sources = sorted({e.role for e in g.elements.values()
                      if e.kind in ('Se', 'Sf') and e.name not in drives})

    def nested(top: str, subs: Sequence[str]) -> tuple[str, ...]:
        return tuple(f'{top}.{s}' for s in subs)

    out: dict[str, tuple[str, ...]] = {}
    for name in ('duration_s', 'rtf', 'mechanical_work_J', 'stored_change_J',
                 'power_balance_max_rel', 'energy_balance_rel', 'i2r_J', 'i2r_share'):
        out[name] = (name,)
    for top in ('tracking_rms_rad', 'max_angle_rad', 'min_angle_rad'):
        out[top] = nested(top, joints)
    out['energy_J'] = nested('energy_J', ('net', 'positive'))
    out['dissipated_J'] = nested('dissipated_J', dissipated)
    out['source_J'] = nested('source_J', sources)
    if model.walking:
        for name in ('distance_x_m', 'drift_y_m', 'heading_rad', 'mean_speed_mps',
                     'cost_of_transport', 'slip_mean_mps', 'distance_per_joule_m_per_J'):
            out[name] = (name,)
        out['stance_fraction'] = nested('stance_fraction', legs)
        for top in ('tracking_rms_stance_rad', 'tracking_rms_swing_rad'):
            out[top] = nested(top, joints)
        if steered:
            out['cmd_vel_tracking'] = nested('cmd_vel_tracking', (
                'vx_rms_mps', 'wz_rms_radps', 'vx_mean_ratio'))
    for columns in list(out.values()):
        for column in columns:
            out.setdefault(column, (column,))
    return out


def _metrics(spec: Any, catalog: Mapping[str, tuple[str, ...]], path: str,
             walking: bool) -> tuple[str, ...]:
    if spec is None:
        spec = list(DEFAULT_METRICS) if walking else [
            'energy_J.positive', 'energy_balance_rel', 'tracking_rms_rad']
    if isinstance(spec, str):
        spec = [spec]
    if not isinstance(spec, list) or not spec:
        raise _error(path, 'metrics', 'expected a non-empty list of metric names')
    out: list[str] = []
    for i, name in enumerate(spec):
        if not isinstance(name, str) or name not in catalog:
            raise _error(path, f'metrics[{i}]', f'unknown metric {name!r} '
                         f'({suggest(str(name), catalog)})')
        out.extend(c for c in catalog[name] if c not in out)
    return tuple(out)


def _objective(spec: Any, catalog: Mapping[str, tuple[str, ...]], path: str) -> Objective:
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise _error(path, 'objective', 'expected {maximise: METRIC}, {minimise: METRIC} or '
                     '{maximise: {METRIC: WEIGHT, ...}}')
    (sense, target), = spec.items()
    if sense not in SENSES:
        raise _error(path, f'objective.{sense}', f"expected 'maximise' or 'minimise' "
                     f'({suggest(str(sense), SENSES)})')
    terms = target.items() if isinstance(target, Mapping) else [(target, 1.0)]
    out = []
    for metric, weight in terms:
        key = f'objective.{sense}' + (f'.{metric}' if isinstance(target, Mapping) else '')
        if not isinstance(metric, str) or metric not in catalog \
                or catalog[metric] != (metric,):
            raise _error(path, key, f'unknown metric {metric!r} ({suggest(str(metric), catalog)};'
                         ' a single column)')
        out.append((metric, _number(weight, path, key)))
    if not out:
        raise _error(path, f'objective.{sense}', 'no metric')
    return Objective(SENSES[sense], tuple(out))


def parse_study(doc: Any, path: str, text: str = '', base: Path | None = None) -> Study:
    """
    Check a study's YAML document and return the :class:`Study`.

    :param path: the file, for the messages; ``base`` the folder relative paths start from.
    :raises ValueError: one line naming the file and the key.
    """
    from quad_gait.gaits import resolve_gait
    from ..bondgraph.integrate import DEFAULT_METHOD, METHODS
    from ..models import MODELS
    if not isinstance(doc, Mapping):
        raise ValueError(f'{path}: expected a mapping with model, parameters, design, ...')
    _check_keys(doc, TOP_KEYS, path, '')
    for key in ('model', 'parameters'):
        if key not in doc:
            raise _error(path, key, 'missing')
    model = doc['model']
    if model not in MODELS:
        raise _error(path, 'model', f'unknown model {model!r} ({suggest(str(model), MODELS)})')
    gaits_spec = doc.get('gait')
    gaits_list = gaits_spec if isinstance(gaits_spec, list) else [gaits_spec]
    if not gaits_list:
        raise _error(path, 'gait', 'empty list')
    gaits = []
    for i, name in enumerate(gaits_list):
        key = 'gait' + (f'[{i}]' if isinstance(gaits_spec, list) else '')
        if name is not None and not isinstance(name, str):
            raise _error(path, key, f'expected a gait name, got {name!r}')
        try:
            gait, _ = resolve_gait(name, model)
        except ValueError as exc:
            raise _error(path, key, str(exc)) from None
        if gait.name in gaits:
            raise _error(path, key, f"gait '{gait.name}' listed twice")
        gaits.append(gait.name)
    duration = _number(doc.get('duration', 10.0), path, 'duration', positive=True)
    physics_step = _number(doc.get('physics_step', 1e-3), path, 'physics_step', positive=True)
    control_period = _number(doc.get('control_period', 2e-3), path, 'control_period',
                             positive=True)
    method = doc.get('method', DEFAULT_METHOD)
    if method not in METHODS:
        raise _error(path, 'method',
                     f'unknown method {method!r} ({suggest(str(method), METHODS)})')
    mirrored = doc.get('mirrored', False)
    if not isinstance(mirrored, bool):
        raise _error(path, 'mirrored', f'expected true or false, got {mirrored!r}')
    heading_hold = doc.get('heading_hold', 'auto')
    if heading_hold is True or heading_hold is False:
        heading_hold = 'on' if heading_hold else 'off'
    if heading_hold not in ('auto', 'on', 'off'):
        raise _error(path, 'heading_hold', f'expected auto, on or off, got {heading_hold!r}')
    fixed_spec = doc.get('fixed') or {}
    if not isinstance(fixed_spec, Mapping):
        raise _error(path, 'fixed', 'expected a mapping NAME: VALUE')
    fixed = []
    for name, value in fixed_spec.items():
        key = f'fixed.{name}'
        value = _number(value, path, key)
        check_setting(model, str(name), value, f'{path}: {key}')
        fixed.append((str(name), value))
    params = doc['parameters']
    if not isinstance(params, Mapping) or not params:
        raise _error(path, 'parameters', 'expected a mapping of at least one NAME: axis')
    axes = tuple(_axis(str(name), spec, model, path) for name, spec in params.items())
    for name, _ in fixed:
        if name in params:
            raise _error(path, f'fixed.{name}', 'also a parameter axis: give it one way')
    profile, cmd_vel_file = None, doc.get('cmd_vel')
    steered = any(n.startswith(CMD_VEL_PREFIX) for n in list(params) + [n for n, _ in fixed])
    if cmd_vel_file is not None:
        from quad_gait.velocity_profile import load_profile
        if not isinstance(cmd_vel_file, str):
            raise _error(path, 'cmd_vel', f'expected a profile file, got {cmd_vel_file!r}')
        p = Path(cmd_vel_file)
        if not p.is_absolute() and base is not None and (base / p).exists():
            p = base / p
        if steered:
            raise _error(path, 'cmd_vel', 'a profile file and cmd_vel.* settings together')
        try:
            profile = load_profile(p)
        except (OSError, ValueError) as exc:
            raise _error(path, 'cmd_vel', str(exc)) from None
        cmd_vel_file, steered = str(p), True
    steered = steered or heading_hold == 'on'
    design = doc.get('design', 'grid')
    if design not in DESIGNS:
        raise _error(path, 'design', f"unknown design {design!r} (valid: {', '.join(DESIGNS)})")
    samples = doc.get('samples')
    if design == 'grid':
        if samples is not None:
            raise _error(path, 'samples', 'only for the random and lhs designs (a grid runs '
                         'every combination)')
        bad = next((a for a in axes if a.kind == 'distribution'), None)
        if bad is not None:
            raise _error(path, f'parameters.{bad.name}', 'a distribution in a grid design: '
                         'use design random or lhs, or a list or range')
    else:
        if samples is None:
            raise _error(path, 'samples', f'the {design} design needs the number of samples')
        samples = _integer(samples, path, 'samples', 1)
    seed = _integer(doc.get('seed', 0), path, 'seed', 0)
    catalog = metric_catalog(model, steered)
    walking = 'distance_x_m' in catalog
    metrics = list(_metrics(doc.get('metrics'), catalog, path, walking))
    objective = None
    if doc.get('objective') is not None:
        objective = _objective(doc['objective'], catalog, path)
        metrics.extend(m for m in objective.metrics if m not in metrics)
    name = doc.get('name', Path(path).stem)
    if not isinstance(name, str) or not name:
        raise _error(path, 'name', f'expected a non-empty string, got {name!r}')
    study = Study(name=name, model=model, gaits=tuple(gaits), duration=duration,
                  parameters=axes, design=design, samples=samples, seed=seed,
                  metrics=tuple(metrics), objective=objective, physics_step=physics_step,
                  control_period=control_period, method=method, fixed=tuple(fixed),
                  cmd_vel_file=cmd_vel_file, profile=profile, heading_hold=heading_hold,
                  mirrored=mirrored, path=str(path), text=text)
    from ..runner import check_steps
    try:
        check_steps(model, physics_step, control_period, 'physics_step', 'control_period')
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None
    return study


def load_study(path: str | Path) -> Study:
    """
    Read and check a study file.

    :raises ValueError: one line naming the file and the key (unreadable, malformed YAML,
        unknown key, parameter or metric (with a did-you-mean), empty range, bad design, ...).
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f'{p}: cannot read ({exc.strerror or exc})') from None
    except UnicodeDecodeError:
        raise ValueError(f'{p}: not UTF-8 text') from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark is not None else ''
        raise ValueError(f'{p}: not valid YAML{where}') from None
    return parse_study(doc, str(p), text, p.parent)


def design_points(study: Study) -> list[dict[str, float]]:
    """
    Return the study's points in order (the index of a point is its position).

    Each point maps every parameter name to its value; with several gaits each point also has
    ``gait`` (a gait name, the only non-float value), the design repeated per gait.
    """
    axes = study.parameters
    if study.design == 'grid':
        base = [dict(zip(study.parameter_names, combo))
                for combo in itertools.product(*(a.values for a in axes))]
    else:
        n = int(study.samples or 0)
        if study.design == 'random':
            rng = np.random.default_rng(study.seed)
            columns = [a.from_unit(rng.random(n)) for a in axes]
        else:
            from scipy.stats import qmc
            u = qmc.LatinHypercube(d=len(axes), seed=study.seed).random(n)
            columns = [a.from_unit(u[:, i]) for i, a in enumerate(axes)]
        base = [{a.name: float(col[k]) for a, col in zip(axes, columns)} for k in range(n)]
    base = [{k: float(v) for k, v in p.items()} for p in base]
    if len(study.gaits) == 1:
        return base
    return [{GAIT_COLUMN: g, **p} for g in study.gaits for p in base]


def parameter_bounds(study: Study) -> dict[str, tuple[float, float]]:
    """
    Return each parameter's (low, high), for an optimiser's search space.

    A list's or range's ends, a distribution's support (normal: mean +- 3 sd);
    :attr:`Axis.log` says whether the axis is searched on a log scale.
    """
    return {a.name: (a.low, a.high) for a in study.parameters}


def objective_value(study: Study, row: Mapping[str, Any]) -> float | None:
    """
    Return the objective's value on a result row.

    None: no objective, a failed row, or a metric that is missing or not finite. The sense
    (``study.objective.sense``) is not applied: a minimised objective's value is not negated.
    """
    if study.objective is None or row.get('error'):
        return None
    total = 0.0
    for metric, weight in study.objective.terms:
        value = row.get(metric)
        if value is None or not math.isfinite(float(value)):
            return None
        total += weight * float(value)
    return total


def point_settings(study: Study, point: Mapping[str, Any]) -> dict[str, float]:
    """Return the named settings of one point: the study's fixed ones, then the point's."""
    settings = dict(study.fixed)
    settings.update({k: float(v) for k, v in point.items() if k != GAIT_COLUMN})
    return settings


def known_names(study: Study) -> frozenset[str]:
    """Return every setting name the study's model accepts."""
    return setting_names(study.model)
