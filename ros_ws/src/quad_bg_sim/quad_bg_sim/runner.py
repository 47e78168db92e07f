"""
Offline runner: plant, gait schedule and joint servo stepped together in one process, no DDS.

The loop is the one the node graph runs, without the transport: at each control instant the
servo reads the joint states, evaluates the gait at that time and sets the motor currents, which
the plant holds for one control period. Deterministic: the same configuration gives the same
record, bit for bit.
"""

from dataclasses import dataclass, field
from functools import lru_cache
import math
import os
import time
from typing import Any, Callable, Mapping

import numpy as np
import yaml

from quad_gait.config import config_path
from quad_gait.controller import GaitController, servo_builder
from quad_gait.gaits import resolve_gait
from quad_gait.steering import no_slip_speed
from quad_gait.velocity_profile import ProfilePlayer, Segment

from .analysis.metrics import MetricsAccumulator
from .analysis.run_record import RunRecord
from .bondgraph.integrate import DEFAULT_METHOD
from .models import build_model
from .observation import StateSampler
from .plant import Plant

STEP_LIMITS_FILE = 'step_limits.yaml'
# Samples the runner holds before it hands them to the metrics (and to the kept record).
CHUNK_SAMPLES = 5000
# The run record may take at most this fraction of the memory available at start-up.
MEMORY_FRACTION = 0.5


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
    :param record_duration: simulated seconds kept in the returned record (None: the whole
        run); the metrics of :func:`run_streamed` cover the whole run either way.
    :param cmd_vel: a velocity-command profile (quad_gait.velocity_profile) that steers the
        gait (closed loop, quad_gait.steering); None walks the open-loop schedule.
    :param heading_hold: close the heading loop (with the nominal stride when no profile).
    :param servo_gains: joint-servo gains replacing servo.yaml's (``natural_frequency``
        rad/s, ``damping_ratio``, ``current_limit`` A; quad_gait.controller.servo_builder).
    :param step_period: duration of one gait step, s (the schedules are stretched to it);
        None keeps the knot table's.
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
    record_duration: float | None = None
    cmd_vel: tuple[Segment, ...] | None = None
    heading_hold: bool = False
    servo_gains: dict[str, float] = field(default_factory=dict)
    step_period: float | None = None

    @property
    def steered(self) -> bool:
        """Whether the closed-loop steering drives the gait."""
        return bool(self.cmd_vel) or self.heading_hold

    def __post_init__(self) -> None:
        for name in ('duration', 'physics_step', 'control_period'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a positive number of seconds, got {value!r}')
        kept = self.record_duration
        if kept is not None and not (isinstance(kept, (int, float)) and np.isfinite(kept)
                                     and kept >= 0):
            raise ValueError(f'record_duration must be a number of seconds >= 0, got {kept!r}')
        ratio = self.control_period / self.physics_step
        period = self.step_period
        if period is not None and not (isinstance(period, (int, float)) and np.isfinite(period)
                                       and period > 0):
            raise ValueError(f'step_period must be a positive number of seconds, got {period!r}')
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f'control_period {self.control_period} s must be a whole number of'
                             f' physics steps ({self.physics_step} s)')


@dataclass(frozen=True)
class StepLimits:
    """
    A model's measured step limits (config/step_limits.yaml explains how they were measured).

    :param max_physics_step: largest stable physics step, s.
    :param max_control_period: largest stable control (publish) period, s.
    :param accurate_physics_step: largest step whose energy-balance error stays within
        ``energy_tolerance``, s.
    :param energy_tolerance: the accuracy tolerance of the energy balance (relative).
    :param min_physics_step: the smallest step accepted, s.
    """

    model: str
    max_physics_step: float
    max_control_period: float
    accurate_physics_step: float
    energy_tolerance: float
    min_physics_step: float


@lru_cache(maxsize=8)
def step_limits(model_id: str, path: str | None = None) -> StepLimits:
    """
    Return the step limits of ``model_id`` from config/step_limits.yaml (or ``path``).

    :raises ValueError: the file is unreadable or has no valid entry for the model.
    """
    p = path or str(config_path(STEP_LIMITS_FILE, 'quad_bg_sim'))
    try:
        with open(p) as stream:
            doc = yaml.safe_load(stream)
        entry = doc['models'][model_id]
        return StepLimits(model_id, float(entry['max_physics_step']),
                          float(entry['max_control_period']),
                          float(entry['accurate_physics_step']),
                          float(doc['energy_tolerance']), float(doc['min_physics_step']))
    except OSError as exc:
        raise ValueError(f'{p}: cannot read ({exc.strerror})') from None
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        raise ValueError(f'{p}: no valid step limits for model {model_id!r}') from None


def check_steps(model_id: str, physics_step: float, control_period: float,
                step_name: str = 'physics_step', period_name: str = 'control_period') -> None:
    """
    Refuse a physics step or control period outside the model's stable range.

    :param step_name: how the user names the step (``--step``), for the message.
    :param period_name: how the user names the control period, for the message.
    :raises ValueError: one line naming the option, the value and the limit.
    """
    lim = step_limits(model_id)
    where = f'config/{STEP_LIMITS_FILE}'
    if physics_step > lim.max_physics_step * (1 + 1e-9):
        raise ValueError(f'{step_name}: physics step {physics_step:g} s is above the largest '
                         f"stable step of model '{model_id}', {lim.max_physics_step:g} s"
                         f' ({where})')
    if physics_step < lim.min_physics_step * (1 - 1e-9):
        raise ValueError(f'{step_name}: physics step {physics_step:g} s is below the smallest'
                         f' step, {lim.min_physics_step:g} s ({where})')
    problem = control_period_problem(model_id, control_period, period_name)
    if problem:
        raise ValueError(problem)


def control_period_problem(model_id: str, control_period: float,
                           period_name: str = 'control_period') -> str | None:
    """
    Say why a control period is beyond the model's stable one with the project's servo (or None).

    The limit is the servo's: the simulator node, whose commands come from another node, warns
    with this line instead of refusing the period.
    """
    lim = step_limits(model_id)
    if control_period <= lim.max_control_period * (1 + 1e-9):
        return None
    return (f'{period_name}: control period {control_period:g} s is above the largest stable '
            f"control period of model '{model_id}' with the project's servo, "
            f'{lim.max_control_period:g} s (config/{STEP_LIMITS_FILE})')


def accuracy_warning(model_id: str, physics_step: float,
                     energy_balance_rel: float | None) -> str | None:
    """
    Return a warning when a run's accuracy is poor (else None).

    Poor: the step is above the model's accurate step, or the measured energy-balance error
    is above the tolerance. The text starts with ``warning:`` and gives the measured error
    (``energy_balance_rel`` None: not measured yet, a warning on the step alone).
    """
    lim = step_limits(model_id)
    over_step = physics_step > lim.accurate_physics_step * (1 + 1e-9)
    step_text = (f'the physics step {physics_step:g} s is above the accurate step of model '
                 f"'{model_id}', {lim.accurate_physics_step:g} s (config/{STEP_LIMITS_FILE})")
    error = energy_balance_rel
    if error is None:
        return (f'warning: {step_text}: expect an energy-balance error above '
                f'{lim.energy_tolerance:g} (measured when the run ends)') if over_step else None
    if not math.isfinite(error):
        return f'warning: energy-balance error {error}: the results are not accurate'
    if not over_step and error <= lim.energy_tolerance:
        return None
    why = step_text if over_step else f'physics step {physics_step:g} s'
    return (f'warning: energy-balance error {error:.2g} (tolerance {lim.energy_tolerance:g});'
            f' {why}: the results are not accurate, use a smaller step')


def memory_available() -> int | None:
    """Return the memory available now, bytes (MemAvailable of /proc/meminfo), or None."""
    try:
        with open('/proc/meminfo') as stream:
            for line in stream:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf('SC_AVPHYS_PAGES') * os.sysconf('SC_PAGE_SIZE')
    except (ValueError, OSError, AttributeError):
        return None


def check_record_fits(kept_samples: int, bytes_per_sample: int, what: str,
                      available: int | None = None) -> None:
    """
    Refuse a run whose record would not fit in memory.

    :param what: the option or setting that decides the record's length, for the message.
    :raises ValueError: one line with the memory needed and available.
    """
    needed = kept_samples * bytes_per_sample
    available = memory_available() if available is None else available
    if available is not None and needed > MEMORY_FRACTION * available:
        raise ValueError(f'{what}: the run record would take {needed / 1e9:.3g} GB '
                         f'({kept_samples} samples), more than half of the '
                         f'{available / 1e9:.3g} GB of memory available: keep fewer seconds '
                         'in the record')


def run(config: RunConfig, progress: Callable[[float], None] | None = None) -> RunRecord:
    """
    Simulate ``config`` and return the sampled record (one sample per control period).

    The record holds ``config.record_duration`` seconds (None: the whole run).

    :param progress: called with the fraction done, about every simulated second.
    """
    return run_streamed(config, progress)[0]


def run_streamed(config: RunConfig, progress: Callable[[float], None] | None = None,
                 step_names: tuple[str, str] = ('physics_step', 'control_period'),
                 record_name: str = 'record_duration') -> tuple[RunRecord, dict[str, Any]]:
    """
    Simulate ``config``; return the record (up to ``record_duration``) and the run metrics.

    The samples are handed to the metrics in chunks, so the metrics cover the whole run
    whatever the record keeps; a record cut short says so in ``meta['record_truncated']``.
    Before anything runs, the step and control period are checked against the model's stable
    range and the record against the memory available.

    :param step_names: how the user names the step and the control period, for messages.
    :param record_name: how the user names the record's length, for messages.
    :raises ValueError: a step or period outside the model's stable range, a record that does
        not fit in memory (one line each).
    """
    check_steps(config.model, config.physics_step, config.control_period, *step_names)
    model = build_model(config.model, config.tables, config.overrides)
    gait, _ = resolve_gait(config.gait or None, model.name, model.legs, config.gait_file,
                           config.mirrored)
    controller = GaitController(gait, servo_builder(model.name, config.servo_file,
                                                    **config.servo_gains),
                                step_period=config.step_period, joints=model.joints)
    tracking = _Tracking(controller, model, config) if config.steered else None
    n_sub = int(round(config.control_period / config.physics_step))
    n_control = int(round(config.duration / config.control_period))
    n_total = n_control + 1
    if config.record_duration is None:
        n_kept, what = n_total, f'duration {config.duration:g} s'
    else:
        n_kept = min(n_total, int(round(config.record_duration / config.control_period)) + 1)
        what = f'{record_name} {config.record_duration:g} s'
    start = controller.gait.reference(0.0, model.joints)[0]
    plant = Plant(model, physics_step=config.physics_step, method=config.method,
                  initial_angles=start, solver_options=config.solver_options, native=config.native)
    per_sample = RunRecord.bytes_per_sample(model, plant.power_names)
    check_record_fits(n_kept + min(n_total, CHUNK_SAMPLES), per_sample, what)
    gait_name = gait.name if model.walking else None
    chunk = RunRecord.empty(model, gait_name, min(n_total, CHUNK_SAMPLES), plant.power_names)
    # The kept record grows as it fills (a pre-allocated one could not be refused in time).
    record = RunRecord.empty(model, gait_name, min(n_kept, CHUNK_SAMPLES), plant.power_names)
    record.meta.update({'duration_s': config.duration, 'physics_step_s': config.physics_step,
                        'control_period_s': config.control_period, 'method': config.method,
                        'mirrored': config.mirrored, 'gait_description': gait.describe()})
    metrics = MetricsAccumulator()
    sampler = StateSampler(plant, plant_powers=True)
    kept = 0

    def flush(n: int) -> None:
        nonlocal record, kept
        piece = chunk if n == len(chunk.t) else chunk.part(0, n)
        metrics.add(piece)
        take = min(n, n_kept - kept)
        if take > 0:
            if kept + take > len(record.t):
                record = record.resized(min(n_kept, max(2 * len(record.t), kept + take)))
            record.copy_into(kept, chunk, take)
            kept += take

    wall = time.perf_counter()
    every = max(1, int(round(1.0 / config.control_period)))
    filled = 0
    for k in range(n_total):
        # The control instants are exact multiples of the period, as the nodes' nanosecond
        # stamps are: the plant's own t is a float sum of steps, and a schedule evaluated a
        # rounding error before a step boundary would take the previous step's end (the
        # schedules have a kink there).
        t = round(k * config.control_period, 9)
        theta, omega = plant.joint_positions(), plant.joint_velocities()
        if tracking is None:
            ref, _, currents = controller.command(t, theta, omega)
            obs = sampler.observe(plant)
        else:
            obs = sampler.observe(plant)
            tracking.command(t)
            ref, _, currents = controller.command(t, theta, omega, obs.body[:3])
            tracking.add(obs.body)
        chunk.store(filled, obs, ref, currents, t)
        filled += 1
        if filled == len(chunk.t):
            flush(filled)
            filled = 0
        if k == n_control:
            break
        plant.set_currents(currents)
        plant.step(n_sub)
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n_control)
    if filled:
        flush(filled)
    if kept < len(record.t):
        record = record.resized(kept)
    record.meta['wall_s'] = time.perf_counter() - wall
    record.meta['record_truncated'] = kept < n_total
    result = metrics.result(record.meta['wall_s'])
    if tracking is not None:
        result['cmd_vel_tracking'] = tracking.result(plant.body_state())
    if kept < n_total:
        result['record_truncated'] = {
            'record_duration_s': config.record_duration, 'samples_kept': kept,
            'samples_run': n_total}
    return record, result


def run_many(configs: Mapping[str, RunConfig],
             progress: Callable[[str, float], None] | None = None) -> dict[str, RunRecord]:
    """Run several configurations in turn, reporting progress per run."""
    out = {}
    for key, config in configs.items():
        out[key] = run(config, None if progress is None else (lambda f, k=key: progress(k, f)))
    return out


class _Tracking:
    """The steering of a run from its profile, and how well the body followed the command."""

    def __init__(self, controller: GaitController, model, config: RunConfig) -> None:
        if not model.walking:
            raise ValueError(f'model {model.name!r} does not walk: it takes no velocity command')
        gait = controller.gait
        half_track = max((abs(h[1]) for h in model.hips.values()), default=0.0)
        self.steering = controller.steer(no_slip_speed(gait, model.joints, model.link_lengths),
                                         half_track)
        if config.heading_hold:
            self.steering.hold_heading()
        self.player = ProfilePlayer(config.cmd_vel or ())
        self.clamped: list[str] = []
        # The command in force from each time on, after clamping: [t, vx, wz].
        self.commands: list[list[float]] = []
        self._sq = np.zeros(2)
        self._n = 0
        self._moving = np.zeros(2)      # sum of achieved and commanded vx while vx > 0

    def command(self, t: float) -> None:
        segment = self.player.due(t)
        if segment is not None:
            for phrase in self.steering.set_command(segment.vx, segment.wz):
                self.clamped.append(f'segment at {segment.t:g} s: {phrase}')
            self.commands.append([t, *self.steering.command])

    def add(self, body: np.ndarray) -> None:
        if not self.steering.active:
            return
        # Heading hold alone commands no speed (the thesis stride): only the yaw rate counts.
        vx, wz = self.steering.command if not self.steering.nominal else (body[3], 0.0)
        self._sq += ((body[3] - vx) ** 2, (body[5] - wz) ** 2)
        self._n += 1
        if vx > 0.0 and not self.steering.nominal:
            self._moving += (body[3], vx)

    def result(self, final_body: np.ndarray) -> dict[str, Any]:
        n = max(self._n, 1)
        ratio = self._moving[0] / self._moving[1] if self._moving[1] > 0 else None
        x, y, psi = (float(v) for v in final_body[:3])
        env = self.steering.envelope
        return {'vx_rms_mps': None if self.steering.nominal else math.sqrt(self._sq[0] / n),
                'wz_rms_radps': math.sqrt(self._sq[1] / n),
                'vx_mean_ratio': ratio, 'final_pose': {'x_m': x, 'y_m': y, 'heading_rad': psi},
                'heading_hold': self.steering.heading_hold, 'clamped': self.clamped,
                'commands': self.commands,
                'envelope': {'no_slip_speed_mps': env.nominal_speed, 'vx_max_mps': env.vx_max,
                             'wz_max_radps': env.wz_max}}
