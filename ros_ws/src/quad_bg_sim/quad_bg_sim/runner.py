"""
Offline runner: plant, gait schedule and joint servo stepped together in one process, no DDS.

The loop is the one the node graph runs, without the transport: at each control instant the
servo reads the joint states, evaluates the gait at that time and sets the motor currents, which
the plant holds for one control period. Deterministic: the same configuration gives the same
record, bit for bit.
"""

from dataclasses import dataclass, field
import time
from typing import Callable, Mapping

import numpy as np

from quad_gait.gaits import Gait, load_gaits
from quad_gait.servo import JointServo, load_servo

from .bondgraph.integrate import DEFAULT_METHOD
from .models import build_model, Model
from .plant import Plant
from .record import RunRecord

# quad3d: the thesis ran its 3D model with the pace only (MODEL.md §9).
DEFAULT_GAIT = {'leg': 'swing', 'biped_single': 'walk', 'biped': 'walk', 'quad': 'trot',
                'quad3d': 'pace', 'quad3d_held': 'pace'}


@dataclass
class RunConfig:
    """
    One offline run.

    :param model: model id.
    :param gait: gait name; None takes the model's default (``swing`` for the leg).
    :param duration: simulated time [s].
    :param physics_step: integrator step [s].
    :param control_period: servo period [s], a whole number of physics steps.
    :param overrides: parameter values replacing table values.
    :param mirrored: run the gait with left and right legs exchanged.
    :param native: step on the model's C kernel where there is one (False: the Python
        programs; the results agree to rounding).
    """

    model: str = 'leg'
    gait: str | None = None
    duration: float = 10.0
    physics_step: float = 1e-3
    control_period: float = 2e-3
    method: str = DEFAULT_METHOD
    tables: tuple[str, ...] | None = None
    overrides: dict[str, float] = field(default_factory=dict)
    mirrored: bool = False
    gait_file: str | None = None
    servo_file: str | None = None
    # Integrator options (``rtol``/``atol`` of the reference methods, ``autonomous``, ...).
    solver_options: dict[str, object] = field(default_factory=dict)
    native: bool = True

    def __post_init__(self) -> None:
        for name in ('duration', 'physics_step', 'control_period'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a positive number of seconds, got {value!r}')
        ratio = self.control_period / self.physics_step
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f'control_period {self.control_period} s must be a whole number of'
                             f' physics steps ({self.physics_step} s)')


def resolve_gait(model: Model, name: str | None, gait_file: str | None = None,
                 mirrored: bool = False) -> Gait:
    """Return the gait ``name`` (or the model's default), checked against the model's legs."""
    gaits = load_gaits(gait_file)
    name = name or DEFAULT_GAIT.get(model.name)
    if name not in gaits:
        raise ValueError(f"unknown gait '{name}' (valid: {', '.join(sorted(gaits))})")
    gait = gaits[name]
    missing = [leg for leg in model.legs if leg not in gait.legs]
    if missing:
        usable = sorted(g for g, v in gaits.items() if all(leg in v.legs for leg in model.legs))
        raise ValueError(f"gait '{name}' does not define leg '{missing[0]}' of model"
                         f" '{model.name}' (gaits for it: {', '.join(usable)})")
    return gait.mirrored() if mirrored else gait


@dataclass
class Controller:
    """The gait node's job, without the node: schedule reference then servo currents."""

    gait: Gait
    servo: JointServo
    joints: tuple[str, ...]

    def command(self, t: float, theta: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, ...]:
        """Return the reference angles at ``t`` and the currents that track the reference."""
        ref = self.gait.reference(t, self.joints)
        return ref[0], self.servo.currents(theta, omega, *ref)


def make_controller(model: Model, gait: Gait, servo_file: str | None = None) -> Controller:
    """Build the servo and gait controller for ``model``'s joints."""
    return Controller(gait, load_servo(model.name, model.joints, servo_file), model.joints)


def run(config: RunConfig, progress: Callable[[float], None] | None = None) -> RunRecord:
    """
    Simulate ``config`` and return the sampled record (one sample per control period).

    :param progress: called with the fraction done, about every simulated second.
    """
    model = build_model(config.model, config.tables, config.overrides)
    gait = resolve_gait(model, config.gait, config.gait_file, config.mirrored)
    controller = make_controller(model, gait, config.servo_file)
    start = controller.gait.reference(0.0, model.joints)[0]
    plant = Plant(model, step=config.physics_step, method=config.method, initial_angles=start,
                  solver_options=config.solver_options, native=config.native)
    n_sub = int(round(config.control_period / config.physics_step))
    n_control = int(round(config.duration / config.control_period))
    record = RunRecord.empty(model, gait.name if model.walking else None, n_control + 1,
                             plant.power_names)
    record.meta.update({'duration_s': config.duration, 'physics_step_s': config.physics_step,
                        'control_period_s': config.control_period, 'method': config.method,
                        'mirrored': config.mirrored, 'gait_description': gait.describe()})
    wall = time.perf_counter()
    every = max(1, int(round(1.0 / config.control_period)))
    for k in range(n_control + 1):
        # The control instants are exact multiples of the period, as the nodes' nanosecond
        # stamps are: the plant's own t is a float sum of steps, and a schedule evaluated a
        # rounding error before a step boundary would take the previous step's end (the
        # schedules have a kink there).
        t = round(k * config.control_period, 9)
        theta, omega = plant.joint_positions(), plant.joint_velocities()
        ref, currents = controller.command(t, theta, omega)
        record.sample(k, plant, ref, currents, t)
        if k == n_control:
            break
        plant.set_currents(currents)
        plant.step(n_sub)
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n_control)
    record.meta['wall_s'] = time.perf_counter() - wall
    return record


def run_many(configs: Mapping[str, RunConfig],
             progress: Callable[[str, float], None] | None = None) -> dict[str, RunRecord]:
    """Run several configurations in turn, reporting progress per run."""
    out = {}
    for key, config in configs.items():
        out[key] = run(config, None if progress is None else (lambda f, k=key: progress(k, f)))
    return out
