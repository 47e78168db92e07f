"""
Gaits: which step pattern every leg follows in every slot of the gait cycle.

A gait cycle has N slots of one step period T each. In each slot a leg follows a pattern: a
pair of schedules for its two links (``first_step``, ``second_step``) or ``hold``, which keeps
the angles the leg's most recent non-hold slot ended at. Gaits are data (config/gaits.yaml),
and so is the table of the model ids they run on: each model's legs and default gait.

Joint naming used by the whole project: ``<leg>_link1`` and ``<leg>_link2`` for a two-link leg;
``<leg>_link`` for a single-link leg, driven by the pattern's link2 schedule (MODEL.md 6).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
import pathlib

import numpy as np

from quad_gait.config import check_keys, config_path, data_error, load_yaml
from quad_gait.schedule import load_knot_table, N_KNOTS, Schedule

GAITS_FILE = 'gaits.yaml'
HOLD = 'hold'
# A gait's mirror image (left and right legs exchanged) is named <gait>_mirrored.
MIRRORED_SUFFIX = '_mirrored'

# Thesis numbering of the quadruped's legs (section 4.2.1), for start-up logs.
LEG_NUMBERS = {'front_left': 1, 'front_right': 2, 'rear_left': 3, 'rear_right': 4}

# Joint name suffix -> which link schedule of the pattern drives it.
_JOINT_SUFFIXES = (('_link1', 'link1'), ('_link2', 'link2'), ('_link', 'link2'))


@dataclass(frozen=True)
class Pattern:
    """
    A step pattern: one schedule per link, or both ``None`` for hold.

    :param name: the pattern's name, e.g. ``'first_step'``.
    :param link1: the schedule of the upper link.
    :param link2: the schedule of the lower link (and of a single-link leg's one link).
    """

    name: str
    link1: Schedule | None = None
    link2: Schedule | None = None

    def __post_init__(self) -> None:
        if (self.link1 is None) != (self.link2 is None):
            raise ValueError(f'pattern {self.name!r}: give both link1 and link2 schedules, '
                             'or neither for hold')

    @property
    def is_hold(self) -> bool:
        """Whether the pattern keeps the leg still."""
        return self.link1 is None

    def schedule(self, link: str) -> Schedule | None:
        """
        Return the schedule of ``link`` ('link1' or 'link2'), None for hold.

        :param link: 'link1' or 'link2'.
        :return: the schedule.
        """
        return self.link1 if link == 'link1' else self.link2


def split_joint(joint: str) -> tuple[str, str]:
    """
    Split a joint name into its leg and the link schedule that drives it.

    :param joint: e.g. ``'front_left_link1'``, ``'rear_link'``.
    :return: (leg, 'link1' or 'link2').
    :raises ValueError: the name does not follow the project's joint naming.
    """
    for suffix, link in _JOINT_SUFFIXES:
        if joint.endswith(suffix) and len(joint) > len(suffix):
            return joint[:-len(suffix)], link
    raise ValueError(f'joint {joint!r}: expected <leg>_link1, <leg>_link2 or <leg>_link')


def mirror_name(name: str) -> str:
    """
    Return the name of the mirror image of the gait ``name``.

    :param name: a gait name, e.g. ``'pace'`` or ``'pace_mirrored'``.
    :return: ``<name>_mirrored``, or the name without the suffix if it has it.
    """
    if name.endswith(MIRRORED_SUFFIX):
        return name[:-len(MIRRORED_SUFFIX)]
    return name + MIRRORED_SUFFIX


def mirror_leg(leg: str) -> str:
    """
    Return the leg on the other side (``front_left`` <-> ``front_right``).

    :param leg: a leg name.
    :return: its mirror image; legs on the centre line are their own mirror image.
    """
    for side, other in (('_left', '_right'), ('_right', '_left')):
        if leg.endswith(side):
            return leg[:-len(side)] + other
    return leg


@dataclass(frozen=True)
class Gait:
    """
    A gait: per leg, one pattern per slot of the cycle.

    :param name: the gait's name.
    :param slots: leg name -> pattern of each slot; every leg has the same number of slots.
    :param models: the model ids the gait applies to.
    :param note: where it comes from (thesis section, label differences).
    """

    name: str
    slots: dict[str, tuple[Pattern, ...]]
    models: tuple[str, ...] = ()
    note: str = ''
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.slots:
            raise _gait_error(self.name, 'legs', 'no legs')
        counts = set()
        periods = set()
        for leg, patterns in self.slots.items():
            if not patterns:
                raise _gait_error(self.name, f'legs.{leg}', 'no slots')
            counts.add(len(patterns))
            if all(p.is_hold for p in patterns):
                raise _gait_error(self.name, f'legs.{leg}',
                                  'every slot is hold, so there is no angle to hold')
            for p in patterns:
                if not p.is_hold:
                    periods.update((p.link1.period, p.link2.period))
        if len(counts) != 1:
            lengths = ', '.join(f'{leg} {len(p)}' for leg, p in self.slots.items())
            raise _gait_error(self.name, 'legs',
                              f'legs list unequal numbers of slots ({lengths})')
        if len(periods) != 1:
            raise ValueError(f'gait {self.name!r}: schedules of unequal periods {sorted(periods)}')
        object.__setattr__(self, 'slots', {leg: tuple(p) for leg, p in self.slots.items()})
        object.__setattr__(self, 'models', tuple(self.models))
        # Fixed by the fields; kept as plain floats for the 1 kHz path.
        object.__setattr__(self, '_period', float(periods.pop()))
        object.__setattr__(self, '_n_slots', counts.pop())

    @property
    def legs(self) -> tuple[str, ...]:
        """The legs the gait defines."""
        return tuple(self.slots)

    @property
    def n_slots(self) -> int:
        """Number of slots N in the cycle."""
        return self._n_slots

    @property
    def period(self) -> float:
        """Step period T (duration of one slot), s."""
        return self._period

    @property
    def cycle_duration(self) -> float:
        """Duration of the whole cycle, N T, s."""
        return self._n_slots * self._period

    def pattern_names(self, leg: str) -> tuple[str, ...]:
        """
        Return the names of the patterns of ``leg``, one per slot.

        :param leg: a leg of the gait.
        :return: pattern names.
        """
        return tuple(p.name for p in self.slots[leg])

    def hold_angle(self, leg: str, slot: int, link: str) -> float:
        """
        Angle a held link keeps in ``slot``: where the leg's most recent non-hold slot ended.

        :param leg: a leg of the gait.
        :param slot: the slot index, 0 <= slot < N.
        :param link: 'link1' or 'link2'.
        :return: the angle, rad.
        """
        patterns = self.slots[leg]
        n = len(patterns)
        for back in range(1, n + 1):
            previous = patterns[(slot - back) % n]
            if not previous.is_hold:
                return previous.schedule(link).end_angle
        raise AssertionError('unreachable: __post_init__ rejects all-hold legs')

    def reference(self, t: float, joint_names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Joint-angle reference of the gait at time ``t`` since the gait start.

        Before the start (t < 0) every joint holds its starting angle at rest.

        :param t: time since the gait start, s.
        :param joint_names: the joints, in the order wanted, e.g. ``['front_left_link1', ...]``.
        :return: (theta, rate, accel), each an ndarray of shape (n_joints,), in rad, rad/s and
            rad/s^2.
        :raises ValueError: a joint name is malformed or its leg is not in the gait, or ``t``
            is not finite.
        """
        if not math.isfinite(t):
            raise ValueError(f'gait {self.name!r}: reference time must be finite, got {t!r}')
        key = tuple(joint_names)
        table = self._tables.get(key)
        if table is None:
            table = self._tables[key] = self._table(key)
        coefficients, start = table
        if t < 0.0:
            zeros = np.zeros(start.shape)
            return start.copy(), zeros, zeros.copy()
        period = self._period
        cycle = math.fmod(t, self._n_slots * period)
        # min(): fmod can leave the cycle time a rounding error short of N T.
        slot = min(int(cycle // period), self._n_slots - 1)
        tau = cycle - slot * period
        # The quartic a1 tau^4 + ... + a5 and its two derivatives for every joint at once: one
        # (3, 5) @ (5, n) product (the 1 kHz path; a dozen small-array operations cost more).
        t2 = tau * tau
        powers = np.array([[t2 * t2, t2 * tau, t2, tau, 1.0],
                           [4.0 * t2 * tau, 3.0 * t2, 2.0 * tau, 1.0, 0.0],
                           [12.0 * t2, 6.0 * tau, 2.0, 0.0, 0.0]])
        theta, rate, accel = powers @ coefficients[slot]
        return theta, rate, accel

    def _table(self, joints: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        # One quartic per slot and joint; hold is the constant quartic at the hold angle, so
        # the 1 kHz path is one Horner evaluation over all joints.
        coefficients = np.zeros((self.n_slots, N_KNOTS, len(joints)))
        for j, joint in enumerate(joints):
            leg, link = split_joint(joint)
            if leg not in self.slots:
                raise ValueError(f'gait {self.name!r}: joint {joint!r}: leg {leg!r} is not in '
                                 f'the gait (legs: {", ".join(self.legs)})')
            for k, p in enumerate(self.slots[leg]):
                if p.is_hold:
                    coefficients[k, -1, j] = self.hold_angle(leg, k, link)
                else:
                    coefficients[k, :, j] = p.schedule(link).coefficients
        coefficients.flags.writeable = False
        start = coefficients[0, -1, :].copy()
        return coefficients, start

    def describe(self) -> str:
        """
        Describe the gait for a start-up log: one line per leg, the pattern of every slot.

        :return: the lines joined by newlines.
        """
        lines = []
        for leg, patterns in self.slots.items():
            number = f' (Leg {LEG_NUMBERS[leg]})' if leg in LEG_NUMBERS else ''
            parts = []
            for k, p in enumerate(patterns):
                what = p.name if p.is_hold else f'{p.name} ({p.link1.name}, {p.link2.name})'
                parts.append(f'slot {k + 1} {what}')
            lines.append(f'{self.name}: {leg}{number}: {", ".join(parts)}')
        return '\n'.join(lines)

    def mirrored(self) -> 'Gait':
        """
        Return the gait with left and right legs exchanged.

        :return: a new gait named ``<name>_mirrored``.
        """
        name = mirror_name(self.name)
        swapped = {mirror_leg(leg): p for leg, p in self.slots.items()}
        if set(swapped) == set(self.slots):
            # Keep the leg order, so describe() lists the legs as before.
            swapped = {leg: swapped[leg] for leg in self.slots}
        return Gait(name=name, slots=swapped, models=self.models,
                    note=f'{self.note} (left and right legs exchanged)')


def _gait_error(gait: str, key: str, message: str) -> ValueError:
    return ValueError(f'gait {gait!r}: key {key!r}: {message}')


@dataclass(frozen=True)
class ModelEntry:
    """
    A model id of the gaits file's model table.

    :param name: the model id, e.g. ``'quad'``.
    :param legs: its leg names, in the model's order.
    :param default_gait: the gait it runs when none is named (None: the first gait listing
        the model).
    """

    name: str
    legs: tuple[str, ...]
    default_gait: str | None = None


def load_gaits(path: str | pathlib.Path | None = None,
               schedules: dict[str, Schedule] | None = None) -> dict[str, Gait]:
    """
    Load the gait definitions.

    Layout (see config/gaits.yaml): ``knot_table`` (file next to this one), ``models``
    (model id -> ``{legs: [leg, ...], default_gait: name}``, or just the list of legs),
    ``patterns`` (name -> ``{link1: id, link2: id}`` or ``hold``), ``gaits`` (name ->
    ``{models, note, legs: {leg: [pattern, ...]}}``).

    :param path: the YAML file; default the package's config/gaits.yaml.
    :param schedules: schedules by id; default those of the file's ``knot_table``.
    :return: gaits by name, in file order.
    :raises ValueError: a bad file; the message names the file, the gait and the bad key.
    """
    return _load(path, schedules)[0]


def load_models(path: str | pathlib.Path | None = None) -> dict[str, ModelEntry]:
    """
    Load the model table: every model id the gaits run on, its legs and default gait.

    The table is the ``models`` mapping of the gaits file; the whole file is checked.

    :param path: the YAML file; default the package's config/gaits.yaml.
    :return: model id -> entry, in file order.
    :raises ValueError: a bad file; the message names the file and the bad key.
    """
    return _load(path)[1]


def resolve_gait(name: str | None, model: str | None = None,
                 legs: Sequence[str] | None = None, gait_file: str | pathlib.Path | None = None,
                 mirrored: bool = False) -> tuple[Gait, str]:
    """
    Return the gait a run or a node uses and the model id it runs on, checked.

    :param name: the gait name; None takes the model's default gait.
    :param model: the model id; None or '' takes the gait's first model.
    :param legs: the legs of the model as built (the simulator's); if given, the gait must
        define each of them.
    :param gait_file: the gaits YAML file; default the package's.
    :param mirrored: return the gait's mirror image (see :func:`mirror_name`).
    :return: (gait, model id).
    :raises ValueError: an unknown gait, a gait that lacks a leg of the model, or a gait that
        does not list the model (one line each).
    """
    gaits, models = _load(gait_file)
    if name is None and model:
        entry = models.get(model)
        name = entry.default_gait if entry is not None else None
        if name is None:
            name = next((g for g, v in gaits.items() if model in v.models), None)
    if name not in gaits:
        raise ValueError(f"unknown gait '{name}' (valid: {', '.join(sorted(gaits))})")
    gait = gaits[name]
    model = model or gait.models[0]
    if legs is not None:
        missing = [leg for leg in legs if leg not in gait.legs]
        if missing:
            usable = sorted(g for g, v in gaits.items() if all(leg in v.legs for leg in legs))
            raise ValueError(f"gait '{name}' does not define leg '{missing[0]}' of model"
                             f" '{model}' (gaits for it: {', '.join(usable)})")
    if model not in gait.models:
        usable = [g for g, v in gaits.items() if model in v.models]
        raise ValueError(f"gait '{name}' does not apply to model '{model}' (gaits for it: "
                         f"{', '.join(usable) or 'none'}; the gait's models: "
                         f"{', '.join(gait.models)})")
    return (gait.mirrored() if mirrored else gait), model


def _load(path: str | pathlib.Path | None = None, schedules: dict[str, Schedule] | None = None
          ) -> tuple[dict[str, Gait], dict[str, ModelEntry]]:
    path = pathlib.Path(path) if path is not None else config_path(GAITS_FILE)
    data = check_keys(load_yaml(path), path, '', ('models', 'patterns', 'gaits'),
                      ('knot_table',))
    if schedules is None:
        knots = data.get('knot_table')
        if not isinstance(knots, str) or not knots:
            raise data_error(path, 'knot_table', 'expected the knot table file name')
        schedules = load_knot_table(path.parent / knots)
    table = _model_table(data['models'], path)
    model_legs = {model: entry.legs for model, entry in table.items()}
    patterns = _patterns(data['patterns'], schedules, path)
    entries = data['gaits']
    if not isinstance(entries, dict) or not entries:
        raise data_error(path, 'gaits', 'expected a non-empty mapping of gait names')
    gaits = {}
    for name, entry in entries.items():
        key = f'gaits.{name}'
        entry = check_keys(entry, path, key, ('models', 'legs'), ('note',))
        models = entry['models']
        if not isinstance(models, list) or not models:
            raise data_error(path, f'{key}.models', 'expected a non-empty list of model ids')
        for model in models:
            if not isinstance(model, str) or model not in model_legs:
                raise data_error(path, f'{key}.models', f'unknown model {model!r} (known: '
                                 f'{", ".join(model_legs)})')
        note = entry.get('note', '')
        if not isinstance(note, str):
            raise data_error(path, f'{key}.note', 'expected a string')
        legs = entry['legs']
        if not isinstance(legs, dict) or not legs:
            raise data_error(path, f'{key}.legs', 'expected a mapping leg -> list of patterns')
        for model in models:
            for leg in legs:
                if leg not in model_legs[model]:
                    raise data_error(path, f'{key}.legs.{leg}', f'unknown leg for model '
                                     f'{model!r} (its legs: {", ".join(model_legs[model])})')
            for leg in model_legs[model]:
                if leg not in legs:
                    raise data_error(path, f'{key}.legs.{leg}', f'missing: model {model!r} '
                                     'has this leg')
        slots = {}
        # Legs in the model's order, whatever order the file lists them in.
        for leg in model_legs[models[0]]:
            names = legs[leg]
            if not isinstance(names, list) or not names:
                raise data_error(path, f'{key}.legs.{leg}', 'expected a non-empty list of '
                                 'patterns, one per slot')
            for k, pname in enumerate(names):
                if not isinstance(pname, str) or pname not in patterns:
                    raise data_error(path, f'{key}.legs.{leg}[{k}]', f'unknown pattern '
                                     f'{pname!r} (known: {", ".join(patterns)})')
            slots[leg] = tuple(patterns[p] for p in names)
        try:
            gaits[name] = Gait(name=str(name), slots=slots, models=tuple(models), note=note)
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None
    for model, entry in table.items():
        default = entry.default_gait
        if default is not None and (default not in gaits or model not in gaits[default].models):
            raise data_error(path, f'models.{model}.default_gait', f'{default!r} is not a gait '
                             f'for model {model!r} (gaits for it: '
                             f'{", ".join(g for g, v in gaits.items() if model in v.models)})')
    return gaits, table


def _model_table(entry: object, path: pathlib.Path) -> dict[str, ModelEntry]:
    if not isinstance(entry, dict) or not entry:
        raise data_error(path, 'models', 'expected a mapping model id -> legs and default gait')
    table = {}
    for model, row in entry.items():
        key = f'models.{model}'
        default = None
        # A row is {legs: [...], default_gait: name}, or (no default) just the list of legs.
        if isinstance(row, dict):
            row = check_keys(row, path, key, ('legs',), ('default_gait',))
            default = row.get('default_gait')
            if default is not None and (not isinstance(default, str) or not default):
                raise data_error(path, f'{key}.default_gait', f'expected a gait name, '
                                 f'got {default!r}')
            legs, key = row['legs'], f'{key}.legs'
        else:
            legs = row
        if (not isinstance(legs, list) or not legs
                or not all(isinstance(leg, str) and leg for leg in legs)
                or len(set(legs)) != len(legs)):
            raise data_error(path, key, f'expected a list of distinct leg names, got {legs!r}')
        table[model] = ModelEntry(name=str(model), legs=tuple(legs), default_gait=default)
    return table


def _patterns(entry: object, schedules: dict[str, Schedule],
              path: pathlib.Path) -> dict[str, Pattern]:
    if not isinstance(entry, dict) or not entry:
        raise data_error(path, 'patterns', 'expected a mapping pattern name -> schedules')
    patterns = {}
    for name, spec in entry.items():
        key = f'patterns.{name}'
        if spec == HOLD:
            patterns[name] = Pattern(name=str(name))
            continue
        spec = check_keys(spec, path, key, ('link1', 'link2'))
        links = {}
        for link in ('link1', 'link2'):
            sid = spec[link]
            if not isinstance(sid, str) or sid not in schedules:
                raise data_error(path, f'{key}.{link}', f'unknown schedule {sid!r} (known: '
                                 f'{", ".join(schedules)})')
            schedule = schedules[sid]
            if schedule.link and schedule.link != link:
                raise data_error(path, f'{key}.{link}', f'schedule {sid!r} is declared for '
                                 f'{schedule.link}')
            links[link] = schedule
        patterns[name] = Pattern(name=str(name), **links)
    return patterns
