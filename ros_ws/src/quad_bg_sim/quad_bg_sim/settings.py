"""
Named run settings: how ``simulate --set NAME=VALUE`` and a sweep's study file set up a run.

One function, :func:`build_run_config`, turns a model, a gait, the step sizes and a flat
mapping of named values into the :class:`~quad_bg_sim.runner.RunConfig` of a run, so that
``simulate`` and every point of a sweep build the same configuration (bit-identical results).

The names (each a float):

- a table parameter of the model (``mu_f``, ``R_m``, ``mu_front_link1``; those of its own
  tables, config/table_*.yaml and *_contact.yaml), checked against its physical range;
- ``servo.natural_frequency`` (rad/s), ``servo.damping_ratio``, ``servo.current_limit`` (A):
  the joint-servo gains replacing quad_gait config/servo.yaml's, each > 0;
- ``gait.step_period`` (s, > 0): the duration of one gait step (the schedules are stretched to
  it; the knot table's is 1 s);
- ``cmd_vel.vx`` (m/s), ``cmd_vel.wz`` (rad/s): a constant velocity command from t = 0 that
  steers the gait (quad_gait.steering; the stride factor and step frequency follow from it),
  instead of a ``--cmd-vel`` profile file;
- ``motor.mu_scale`` (> 0): a factor on every motor constant (the gyrator moduli
  ``mu_*_link*`` of the model's tables, or of their overrides): one axis for "the motor
  constant". The servo keeps its own model of the motors (quad_gait config/servo.yaml).
"""

import difflib
from functools import lru_cache
import math
from typing import Iterable, Mapping

from .bondgraph.integrate import DEFAULT_METHOD
from .runner import RunConfig

SERVO_PREFIX = 'servo.'
GAIT_PREFIX = 'gait.'
CMD_VEL_PREFIX = 'cmd_vel.'
SERVO_GAINS = ('natural_frequency', 'damping_ratio', 'current_limit')
GAIT_SETTINGS = ('step_period',)
CMD_VEL_SETTINGS = ('vx', 'wz')
MU_SCALE = 'motor.mu_scale'
# The motor constants motor.mu_scale multiplies (fnmatch pattern of the table names).
MU_PATTERN = 'mu_*_link*'
# Every name that is not a table parameter (units for the help and the docs).
EXTRA_SETTINGS = {
    'servo.natural_frequency': 'rad/s', 'servo.damping_ratio': '-',
    'servo.current_limit': 'A', 'gait.step_period': 's', 'cmd_vel.vx': 'm/s',
    'cmd_vel.wz': 'rad/s', MU_SCALE: '-',
}


@lru_cache(maxsize=16)
def setting_names(model_id: str) -> frozenset[str]:
    """Return every name a run of ``model_id`` accepts: its table parameters and the extras."""
    from .models import model_parameter_names, MODELS
    if model_id not in MODELS:
        raise ValueError(f"unknown model '{model_id}' (valid: {', '.join(MODELS)})")
    return frozenset(model_parameter_names(model_id)) | frozenset(EXTRA_SETTINGS)


def suggest(name: str, valid: Iterable[str]) -> str:
    """Return ``did you mean 'x'?`` for the closest valid name, else the valid names."""
    valid = sorted(set(valid))
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else f"valid: {', '.join(valid)}"


def check_setting(model_id: str, name: str, value: float | None, source: str) -> None:
    """
    Check one named setting (and its value, unless None) for a run of ``model_id``.

    :param source: where the setting comes from (``--set``, a study file's key), for messages.
    :raises ValueError: one line: an unknown name (with a did-you-mean), a value outside the
        parameter's physical range, a gain or period that is not > 0, a non-finite value.
    """
    names = setting_names(model_id)
    if name not in names:
        raise ValueError(f"{source}: unknown parameter '{name}' of model '{model_id}'"
                         f' ({suggest(name, names)})')
    if value is None:
        return
    if not math.isfinite(value):
        raise ValueError(f'{source}: {name} = {value!r} is not a finite number')
    if name in EXTRA_SETTINGS:
        if not name.startswith(CMD_VEL_PREFIX) and value <= 0:
            raise ValueError(f'{source}: {name} = {value:g} must be > 0'
                             f' ({EXTRA_SETTINGS[name]})')
        return
    from .models.parameters import check_parameters
    check_parameters({name: float(value)}, source)


def split_settings(values: Mapping[str, float], model: str | None = None,
                   tables: tuple[str, ...] | None = None
                   ) -> tuple[dict[str, float], dict[str, float], float | None, dict[str, float]]:
    """
    Split named settings into (table overrides, servo gains, step period, cmd_vel values).

    ``motor.mu_scale`` becomes overrides of the motor constants (from ``model``'s tables, or
    ``tables``). Names are not checked here (the model checks its overrides; see
    :func:`check_setting`).
    """
    overrides: dict[str, float] = {}
    servo: dict[str, float] = {}
    cmd_vel: dict[str, float] = {}
    step_period = None
    scale = None
    for name, value in values.items():
        value = float(value)
        if name.startswith(SERVO_PREFIX) and name[len(SERVO_PREFIX):] in SERVO_GAINS:
            servo[name[len(SERVO_PREFIX):]] = value
        elif name == GAIT_PREFIX + 'step_period':
            step_period = value
        elif name.startswith(CMD_VEL_PREFIX) and name[len(CMD_VEL_PREFIX):] in CMD_VEL_SETTINGS:
            cmd_vel[name[len(CMD_VEL_PREFIX):]] = value
        elif name == MU_SCALE:
            scale = value
        else:
            overrides[name] = value
    if scale is not None:
        from fnmatch import fnmatchcase
        from .models import MODELS
        from .models.parameters import load_table
        base: dict[str, float] = {}
        for table in tables or (MODELS[model][1] if model in MODELS else ()):
            base.update(load_table(table))
        for name in sorted(n for n in base if fnmatchcase(n, MU_PATTERN)):
            overrides[name] = overrides.get(name, base[name]) * scale
    return overrides, servo, step_period, cmd_vel


def build_run_config(model: str = 'leg', gait: str | None = None, duration: float = 10.0,
                     physics_step: float = 1e-3, control_period: float = 2e-3,
                     method: str = DEFAULT_METHOD, tables: tuple[str, ...] | None = None,
                     settings: Mapping[str, float] | None = None, mirrored: bool = False,
                     record_duration: float | None = None, profile=None,
                     heading_hold: str = 'auto', source: str = '--set',
                     profile_name: str = '--cmd-vel') -> RunConfig:
    """
    Return the RunConfig of a run: the one construction of ``simulate`` and of ``sweep``.

    :param settings: named values (module docstring): table overrides, servo gains, the gait
        step period, a constant cmd_vel.
    :param profile: a velocity-command profile (tuple of quad_gait Segments) or None.
    :param heading_hold: ``auto`` (on when the run is steered), ``on`` or ``off``.
    :param source: how the user names the settings, for the messages.
    :param profile_name: how the user names the profile, for the messages.
    :raises ValueError: a bad servo gain or step period, a constant cmd_vel together with a
        profile (one line each); the model checks the table overrides when it is built.
    """
    settings = dict(settings or {})
    if MU_SCALE in settings:
        check_setting(model, MU_SCALE, float(settings[MU_SCALE]), source)
    overrides, servo, step_period, cmd_vel = split_settings(settings, model, tables)
    for name, value in servo.items():
        check_setting(model, SERVO_PREFIX + name, value, source)
    if step_period is not None:
        check_setting(model, GAIT_PREFIX + 'step_period', step_period, source)
    if cmd_vel:
        if profile:
            raise ValueError(f'{source}: cmd_vel.{next(iter(cmd_vel))} and {profile_name}'
                             ' together: give the command one way')
        from quad_gait.velocity_profile import Segment
        for name, value in cmd_vel.items():
            if not math.isfinite(value):
                raise ValueError(f'{source}: cmd_vel.{name} = {value!r} is not a finite number')
        profile = (Segment(0.0, cmd_vel.get('vx', 0.0), cmd_vel.get('wz', 0.0)),)
    return RunConfig(model=model, gait=gait, duration=duration, physics_step=physics_step,
                     control_period=control_period, method=method, tables=tables,
                     overrides=overrides, mirrored=mirrored, record_duration=record_duration,
                     cmd_vel=profile,
                     heading_hold=heading_hold == 'on'
                     or heading_hold == 'auto' and bool(profile),
                     servo_gains=servo, step_period=step_period)
