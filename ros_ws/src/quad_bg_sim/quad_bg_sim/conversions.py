"""
Pure helpers of the simulator node: observation, command gate, run record and messages.

Everything the node needs around the plant, with no node in it: observations, the motor
command gate (validation, clamping, staleness, watchdog), the run record and the messages.

This module imports message packages but never ``rclpy.node``: every rule the simulator and
gait nodes apply to a message is a plain function or class here, tested without DDS.

Labelled arrays (``std_msgs/Float64MultiArray``) follow one convention on every topic of the
project: ``layout.dim[i].label`` names ``data[i]`` and that dimension has ``size`` 1 and
``stride`` 1, so ``dict(zip((d.label for d in msg.layout.dim), msg.data))`` reads a message.
A command (``motor_currents``) may carry one more dimension after its data dimensions, with
the label ``stamp=<sec>.<nanosec>`` (nanoseconds as nine digits) and ``size`` 0: the stamp of
the ``joint_states`` message the command answers. That is how the simulator tells a stale
command from a fresh one and, in lockstep, the answer it waits for.
"""

from collections import deque
from dataclasses import dataclass, field, fields
import json
import math
from pathlib import Path
import threading
from typing import Iterable, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray, MultiArrayDimension, String
from visualization_msgs.msg import Marker, MarkerArray

from .analysis.run_record import RunRecord, SAMPLE_FIELDS
from .models import Model
from .plant import SimulationError

STAMP_PREFIX = 'stamp='
# Kinds of bad motor command the gate reports (each warned about once per throttle period).
COMMAND_PROBLEMS = ('wrong_length', 'wrong_labels', 'bad_stamp', 'non_finite', 'over_limit',
                    'stale', 'out_of_order', 'flood')


# -- stamps and labelled arrays ---------------------------------------------------------------
def ns_of_time(t: float) -> int:
    """Convert simulation time [s] to integer nanoseconds (the plant's t sums float steps)."""
    return int(round(t * 1e9))


def stamp(ns: int) -> Time:
    """Build a ``builtin_interfaces/Time`` from integer nanoseconds."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(time_msg: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def stamp_label(ns: int) -> str:
    """Return the layout label that says which state a command answers."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return f'{STAMP_PREFIX}{sec}.{nanosec:09d}'


def parse_stamp_label(label: str) -> int:
    """
    Read a ``stamp=<sec>.<nanosec>`` label.

    :return: the stamp in nanoseconds.
    :raises ValueError: the label is not of that form.
    """
    sec, dot, nanosec = label[len(STAMP_PREFIX):].partition('.')
    if (not label.startswith(STAMP_PREFIX) or not dot or not sec.isdigit()
            or not nanosec.isdigit() or len(nanosec) != 9):
        raise ValueError(f'layout label {label!r} is not stamp=<sec>.<nanosec, 9 digits>')
    return int(sec) * 1_000_000_000 + int(nanosec)


def labelled_layout_dims(labels: Iterable[str]) -> list[MultiArrayDimension]:
    """One size-1 dimension per element, labelled with the element's name."""
    return [MultiArrayDimension(label=str(name), size=1, stride=1) for name in labels]


def labelled_array(labels: Sequence[str] | list[MultiArrayDimension], values: Sequence[float],
                   answers_ns: int | None = None) -> Float64MultiArray:
    """
    Build a labelled ``Float64MultiArray`` (the module's convention).

    :param labels: element names, or dimensions made once by :func:`labelled_layout_dims`.
    :param values: the data, one value per label.
    :param answers_ns: stamp of the state this message answers or belongs to.
    """
    msg = Float64MultiArray()
    dims = labels if labels and isinstance(labels[0], MultiArrayDimension) else \
        labelled_layout_dims(labels)
    if answers_ns is not None:
        dims = list(dims) + [MultiArrayDimension(label=stamp_label(answers_ns), size=0,
                                                 stride=0)]
    msg.layout.dim = dims
    msg.data = [float(v) for v in values]
    return msg


def read_labelled(msg: Float64MultiArray) -> tuple[tuple[str, ...], np.ndarray, str | None]:
    """
    Split a labelled array into its data labels, its data and its stamp label (if any).

    :return: (labels, data, stamp label or None); labels is empty for an unlabelled array.
    """
    labels = [d.label for d in msg.layout.dim]
    stamp_text = None
    if labels and labels[-1].startswith(STAMP_PREFIX):
        stamp_text = labels.pop()
    return tuple(labels), np.asarray(msg.data, dtype=float), stamp_text


# -- warnings, throttled ----------------------------------------------------------------------
class Throttle:
    """
    Once per kind per ``period`` seconds: the rule for warnings about repeated bad input.

    Warnings held back are counted: :meth:`check` says how many of the kind were held back
    since the last one logged, :attr:`suppressed` keeps the totals per kind.

    :param period: seconds between two warnings of one kind.
    """

    def __init__(self, period: float = 5.0) -> None:
        self.period = float(period)
        self._last: dict[str, float] = {}
        self._since: dict[str, int] = {}
        self.suppressed: dict[str, int] = {}

    def check(self, kind: str, now: float) -> int | None:
        """
        Decide whether a warning of ``kind`` may be logged at ``now`` (and, if so, note it).

        :return: None (held back, counted), or how many of the kind were held back since the
            last one logged.
        """
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self.suppressed[kind] = self.suppressed.get(kind, 0) + 1
            self._since[kind] = self._since.get(kind, 0) + 1
            return None
        self._last[kind] = now
        return self._since.pop(kind, 0)

    def ready(self, kind: str, now: float) -> bool:
        """Whether a warning of ``kind`` may be logged at ``now`` (and, if so, note it)."""
        return self.check(kind, now) is not None

    def summary(self) -> str | None:
        """One line of the totals held back per kind (None: none held back)."""
        held = {k: n for k, n in self.suppressed.items() if n}
        if not held:
            return None
        return 'warnings not logged (throttled): ' + ', '.join(
            f'{n} {k}' for k, n in sorted(held.items()))


# -- the motor command gate -------------------------------------------------------------------
@dataclass(frozen=True)
class Verdict:
    """
    What the gate did with one command.

    :param accepted: the command is held from now on (possibly clamped).
    :param problem: one of :data:`COMMAND_PROBLEMS`, or None.
    :param message: one line naming the problem.
    """

    accepted: bool
    problem: str | None = None
    message: str = ''


class CommandGate:
    """
    Motor currents held zero-order between commands, with every rule a command must pass.

    A command is rejected when its length or labels do not match the joints, its stamp label
    is malformed or names a state never published, a value is not finite, or it answers a state
    more than ``max_age`` seconds of simulation time older than the latest one published
    (stale), or a stamped command answers an older state than the held command does (out of
    order: it would replace newer information). A repeated answer to the held command's own
    state is accepted and replaces it (it is not older, and a controller may correct its
    answer); unstamped commands carry no order and are always taken. Values beyond
    ``current_limit`` are clamped and the command is held. The held command expires (the
    watchdog: currents zero) when ``watchdog_timeout`` has passed since it arrived, in wall time
    or in simulation time, whichever comes first.

    Flood: :meth:`admit`, asked before a command is even read, lets through at most
    ``flood_per_state`` commands per state published, plus ``flood_rate`` per wall second (so
    that a steady source is no flood at a low publish rate), with bursts of up to
    ``flood_burst`` (a backlog after a stall); the excess is counted as ``flood`` and dropped
    unread, so that no publisher can make the simulator spend its time reading commands.

    Thread-safe: the executor thread offers commands, the physics thread reads them.

    :param joints: joint names in motor order.
    :param current_limit: largest magnitude of a held current, A.
    :param watchdog_timeout: seconds a command stays valid, s.
    :param max_age: seconds of simulation time after which a stamped command is stale, s.
    :param flood_per_state: commands admitted per state published (one answers it).
    :param flood_rate: commands admitted per wall second besides, 1/s.
    :param flood_burst: most commands admitted in a row after a quiet time.
    """

    def __init__(self, joints: Sequence[str], current_limit: float, watchdog_timeout: float,
                 max_age: float, wall_timeout: float | None = None, flood_per_state: int = 2,
                 flood_rate: float = 100.0, flood_burst: int = 50) -> None:
        self.joints = tuple(joints)
        self.current_limit = float(current_limit)
        self.watchdog_timeout = float(watchdog_timeout)
        # Wall seconds without a command before the watchdog trips (default: the same
        # timeout). In lockstep simulation time stops while the simulator waits, so a longer
        # wall timeout keeps a merely slow (loaded) gait node from tripping it.
        self.wall_timeout = self.watchdog_timeout if wall_timeout is None else float(wall_timeout)
        self.max_age_ns = ns_of_time(max_age)
        self._lock = threading.Condition()
        self._zero = np.zeros(len(self.joints))
        self.counts = dict.fromkeys(COMMAND_PROBLEMS, 0)
        self.accepted = 0
        self.trips = 0
        self.flood_per_state = int(flood_per_state)
        self.flood_rate = float(flood_rate)
        self.flood_burst = float(flood_burst)
        self._budget = self.flood_burst
        self._budget_wall: float | None = None
        self.reset(0.0, 0)

    def reset(self, wall: float, latest_ns: int, grace: float = 0.0) -> None:
        """
        Forget the held command (after a reset of the simulation to ``latest_ns``).

        :param grace: for this many wall seconds, commands that answer states later than the
            latest one (sent before the reset) are dropped without a warning.
        """
        with self._lock:
            self._held = self._zero
            self._arrival_wall = -math.inf
            self._arrival_ns = 0
            self._answered_ns: int | None = None
            self._latest_ns = int(latest_ns)
            self._grace_until = wall + grace
            self._tripped = False
            self._ever = False

    def published(self, ns: int) -> None:
        """Note that the state stamped ``ns`` has been published."""
        with self._lock:
            self._latest_ns = int(ns)
            self._budget = min(self.flood_burst, self._budget + self.flood_per_state)

    def admit(self, wall: float) -> bool:
        """
        Decide, before reading it, whether the next command is read or dropped as a flood.

        :param wall: arrival time, monotonic seconds.
        :return: False: dropped, counted as ``flood``.
        """
        with self._lock:
            if self._budget_wall is not None and wall > self._budget_wall:
                self._budget = min(self.flood_burst,
                                   self._budget + (wall - self._budget_wall) * self.flood_rate)
            if self._budget_wall is None or wall > self._budget_wall:
                self._budget_wall = wall
            if self._budget >= 1.0:
                self._budget -= 1.0
                return True
            self.counts['flood'] += 1
            return False

    @property
    def latest_ns(self) -> int:
        """Stamp of the latest state published."""
        return self._latest_ns

    @property
    def has_command(self) -> bool:
        """Whether a command has been accepted since the last reset."""
        return self._ever

    @property
    def tripped(self) -> bool:
        """Whether the watchdog holds the currents at zero."""
        return self._tripped

    def offer(self, labels: Sequence[str], values: np.ndarray, stamp_text: str | None,
              wall: float) -> Verdict:
        """
        Check a command and hold it if it passes.

        :param labels: its data labels (empty: unlabelled, taken in joint order).
        :param values: its data, A.
        :param stamp_text: its stamp label, or None for an unstamped command.
        :param wall: arrival time, monotonic seconds.
        """
        n = len(self.joints)
        values = np.asarray(values, dtype=float)
        if values.shape != (n,):
            return self._reject('wrong_length', f'motor_currents: {values.size} values for '
                                f'{n} joints ({", ".join(self.joints)}): rejected')
        if labels and tuple(labels) != self.joints:
            return self._reject('wrong_labels', f'motor_currents: layout labels '
                                f'{list(labels)} are not the joints {list(self.joints)} in '
                                'motor order: rejected')
        answered = None
        if stamp_text is not None:
            try:
                answered = parse_stamp_label(stamp_text)
            except ValueError as exc:
                return self._reject('bad_stamp', f'motor_currents: {exc}: rejected')
        bad = ~np.isfinite(values)
        if bad.any():
            names = [j for j, b in zip(self.joints, bad) if b]
            return self._reject('non_finite', f'motor_currents: non-finite value for '
                                f'{", ".join(names)}: rejected')
        with self._lock:
            latest = self._latest_ns
            if answered is not None and answered > latest:
                if wall < self._grace_until:
                    return Verdict(False)
                return self._reject('bad_stamp', f'motor_currents: answers a state at '
                                    f'{answered * 1e-9:.6f} s that was never published (latest '
                                    f'{latest * 1e-9:.6f} s): rejected', locked=True)
            if answered is not None and latest - answered > self.max_age_ns:
                return self._reject('stale', f'motor_currents: answers the state at '
                                    f'{answered * 1e-9:.6f} s, {(latest - answered) * 1e-9:.3f}'
                                    f' s older than the latest ({latest * 1e-9:.6f} s): stale, '
                                    'rejected', locked=True)
            held = self._answered_ns
            if answered is not None and held is not None and answered < held:
                if wall < self._grace_until:
                    # Most likely an answer sent before the reset, overtaken by a newer one.
                    return Verdict(False)
                return self._reject('out_of_order', f'motor_currents: answers the state at '
                                    f'{answered * 1e-9:.6f} s, older than the one the held '
                                    f'command answers ({held * 1e-9:.6f} s): out of order, '
                                    'rejected', locked=True)
            verdict = Verdict(True)
            over = np.abs(values) > self.current_limit
            if over.any():
                worst = int(np.argmax(np.abs(values)))
                verdict = Verdict(True, 'over_limit', f'motor_currents: {self.joints[worst]} = '
                                  f'{values[worst]:g} A beyond the current limit '
                                  f'{self.current_limit:g} A ({int(over.sum())} joint(s)): '
                                  'clamped')
                values = np.clip(values, -self.current_limit, self.current_limit)
                self.counts['over_limit'] += 1
            self._held = values
            self._arrival_wall = wall
            self._arrival_ns = latest
            self._answered_ns = answered
            self._ever = True
            self.accepted += 1
            self._lock.notify_all()
        return verdict

    def _reject(self, kind: str, message: str, locked: bool = False) -> Verdict:
        # Counts are only read for reports; the lock keeps them exact when called unlocked.
        if locked:
            self.counts[kind] += 1
        else:
            with self._lock:
                self.counts[kind] += 1
        return Verdict(False, kind, message)

    def wait_answer(self, ns: int, timeout: float) -> bool:
        """
        Wait until a command answering the state ``ns`` (or any unstamped one) is held.

        :param timeout: wall seconds to wait at most.
        :return: whether it arrived in time.
        """
        with self._lock:
            return self._lock.wait_for(lambda: self._answers(ns), timeout)

    def _answers(self, ns: int) -> bool:
        if not self._ever:
            return False
        return self._answered_ns == ns if self._answered_ns is not None else (
            self._arrival_ns >= ns)

    def held(self, wall: float, sim_ns: int) -> tuple[np.ndarray, str | None]:
        """
        Return the currents to apply now, and a watchdog event to log.

        :param wall: monotonic seconds now.
        :param sim_ns: simulation time now, ns.
        :return: (currents, shape (n,); ``'tripped'``, ``'recovered'`` or None).
        """
        with self._lock:
            expired = (wall - self._arrival_wall > self.wall_timeout
                       or (sim_ns - self._arrival_ns) * 1e-9 > self.watchdog_timeout)
            event = None
            if expired and not self._tripped and self._ever:
                self._tripped, event = True, 'tripped'
                self.trips += 1
            elif not expired and self._tripped:
                self._tripped, event = False, 'recovered'
            return (self._zero if expired else self._held), event

    @property
    def arrival_wall(self) -> float:
        """Monotonic arrival time of the held command (-inf: none)."""
        return self._arrival_wall

    def answered_ns(self) -> int | None:
        """Stamp the held command answers (None: unstamped or none held)."""
        return self._answered_ns

    def shift_wall(self, dt: float) -> None:
        """Move the held command's arrival time by ``dt`` (time spent paused does not count)."""
        with self._lock:
            self._arrival_wall += dt
            self._grace_until += dt


# -- observation of the plant -----------------------------------------------------------------
@dataclass
class Observation:
    """
    Everything published about one plant state.

    Arrays are in joint order (theta, omega, torque, drive_power), leg order (stance; traction,
    shape (4, legs): rows F_1, F_2, slip_1, slip_2 along the model's traction axes) and
    power-group order (energies). ``pose`` is x, y, z and the quaternion w, x, y, z in
    ``odom``; ``twist`` the body-frame linear and angular velocity; ``body`` the planar summary
    the run record keeps (x, y, ψ, u, v, ω).
    """

    ns: int
    theta: np.ndarray
    omega: np.ndarray
    torque: np.ndarray
    drive_power: np.ndarray
    energies: np.ndarray
    stored_change: float
    residual: float
    body: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    stance: np.ndarray
    traction: np.ndarray

    def is_finite(self) -> bool:
        """Whether every number of the observation is finite (safe to publish)."""
        return bool(np.isfinite(np.concatenate([
            self.theta, self.omega, self.torque, self.drive_power, self.energies, self.body,
            self.pose, self.twist, self.traction.ravel(),
            [self.stored_change, self.residual]])).all())


class Observer:
    """
    Reads a :class:`~quad_bg_sim.plant.Plant` into an :class:`Observation`.

    The bond values are evaluated once per observation and every quantity is taken from them
    as the plant's own methods take it (``motor_torques``, ``traction``, ``powers``,
    ``power_balance_residual``, which each evaluate them again): at 1 kHz that saves a tenth
    of the period.

    :param plant: the plant observed (its model fixes the joints, legs and power groups).
    """

    def __init__(self, plant) -> None:
        model = plant.model
        self.model = model
        self.walking = bool(model.walking)
        self.legs = tuple(model.legs) if self.walking else ()
        self.traction_axes = tuple(model.traction_axes)
        graph = model.graph
        self._n_bonds = len(graph.bonds)
        self._torque_bonds = np.array([graph.ports(p.motor)[1].index for p in model.parts])
        self._traction_bonds = np.array(
            [[graph.bonds_of(f'{leg}_traction_{axis}')[0].index for axis in self.traction_axes]
             for leg in self.legs], dtype=int).reshape(len(self.legs), 2)
        names = plant.power_names
        self._drive = np.array([names.index(f'drive_{j}') for j in model.joints])
        self._sources = np.array([i for i, n in enumerate(names)
                                  if n.startswith(('drive_', 'source_'))], dtype=int)
        self._dissipated = np.array([i for i, n in enumerate(names)
                                     if n.startswith('dissipated_')], dtype=int)
        self._storage = names.index('storage')

    def observe(self, plant) -> Observation:
        """Observe the plant's current state."""
        efforts, flows = plant.bond_values()
        with np.errstate(over='ignore', invalid='ignore'):
            # A diverging state shows as non-finite values (Observation.is_finite), not warnings.
            powers = plant.derived.power_matrix @ (efforts * flows)
        traction = np.zeros((4, len(self.legs)))
        if self.walking:
            b = self._traction_bonds
            # The resistor's effort opposes the slip; the force on the foot is its negative.
            traction[0], traction[1] = -efforts[b[:, 0]], -efforts[b[:, 1]]
            traction[2], traction[3] = flows[b[:, 0]], flows[b[:, 1]]
        return Observation(
            ns=ns_of_time(plant.t), theta=plant.joint_positions(),
            omega=plant.joint_velocities(), torque=efforts[self._torque_bonds],
            drive_power=powers[self._drive], energies=plant.energies.copy(),
            stored_change=plant.stored_energy() - plant.initial_energy,
            residual=self._residual(powers), body=plant.body_state(),
            pose=plant.pose(), twist=plant.twist(),
            stance=np.array([plant.contacts[leg].stance for leg in self.legs], dtype=bool),
            traction=traction)

    def _residual(self, powers: np.ndarray) -> float:
        # Plant.power_balance_residual, from the powers already at hand.
        source = float(sum(powers[self._sources].tolist()))
        dissipated = float(sum(powers[self._dissipated].tolist()))
        storage = float(powers[self._storage])
        scale = max(abs(source), abs(storage), abs(dissipated), 1e-12)
        return abs(source - storage - dissipated) / scale


def advance(plant, n: int) -> str | None:
    """
    Step the plant ``n`` physics steps.

    :return: None, or why the integrator failed (it raised, or the state is not finite).
    """
    try:
        plant.step(n)
    except (SimulationError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return f'{type(exc).__name__}: {exc}'
    if not np.all(np.isfinite(plant.y)):
        return 'the state is not finite'
    return None


# -- the run record ---------------------------------------------------------------------------
def store_sample(record: RunRecord, k: int, obs: Observation, reference: np.ndarray,
                 currents: np.ndarray) -> None:
    """Store ``obs`` as sample ``k``: the same row :meth:`RunRecord.sample` writes."""
    record.t[k] = obs.ns * 1e-9
    record.theta[k] = obs.theta
    record.omega[k] = obs.omega
    record.reference[k] = reference
    record.currents[k] = currents
    record.energies[k] = obs.energies
    record.stored[k] = obs.stored_change
    record.residual[k] = obs.residual
    if record.walking:
        record.body[k] = obs.body
        record.stance[k] = obs.stance
        record.slip[k] = np.hypot(obs.traction[2], obs.traction[3])


def save_record(record: RunRecord, path: str | Path) -> Path:
    """Write a record to an ``.npz`` file (arrays, and the rest as JSON)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = {f.name: getattr(record, f.name) for f in fields(record)
              if f.name not in SAMPLE_FIELDS}
    arrays = {name: getattr(record, name) for name in SAMPLE_FIELDS}
    with open(path, 'wb') as stream:
        np.savez_compressed(stream, header=np.array(json.dumps(header, default=_jsonable)),
                            **arrays)
    return path


def load_record(path: str | Path) -> RunRecord:
    """
    Read a record written by :func:`save_record`.

    :raises ValueError: the file is not such a record.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data['header']))
            arrays = {name: data[name] for name in SAMPLE_FIELDS}
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f'{path}: not a run record: {exc}') from None
    for key in ('joints', 'legs', 'power_names'):
        header[key] = tuple(header[key])
    return RunRecord(**header, **arrays)


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (tuple, set)):
        return list(value)
    return str(value)


# -- geometry ---------------------------------------------------------------------------------
def leg_chains(model: Model) -> dict[str, tuple[int, ...]]:
    """Each leg's joint indices from the hip down."""
    chains: dict[str, list[int]] = {}
    for i, joint in enumerate(model.joints):
        chains.setdefault(model.leg_of(joint), []).append(i)
    return {leg: tuple(idx) for leg, idx in chains.items()}


def leg_points(model: Model, theta: np.ndarray) -> dict[str, np.ndarray]:
    """
    Knee and foot positions relative to each hip, in the leg's sagittal plane.

    Every link adds L_k (sin θ_k, −cos θ_k) (absolute angles from the vertical, positive
    forward), so the foot is at x = L1 sin θ1 + L2 sin θ2, z = −(L1 cos θ1 + L2 cos θ2).

    :return: per leg an array of shape (links + 1, 2): (x, z) of the hip, knee(s), foot.
    """
    out = {}
    for leg, idx in leg_chains(model).items():
        points = np.zeros((len(idx) + 1, 2))
        for k, i in enumerate(idx):
            length = model.link_lengths[model.joints[i]]
            points[k + 1] = points[k] + length * np.array([math.sin(theta[i]),
                                                           -math.cos(theta[i])])
        out[leg] = points
    return out


def hip_height(model: Model, theta: np.ndarray) -> float:
    """
    Return the height at which the markers draw the hips.

    The planar models have no vertical freedom, so the body is drawn where the deepest foot of
    the pose ``theta`` touches the ground z = 0.
    """
    return float(max(-p[-1, 1] for p in leg_points(model, theta).values()))


# -- messages ---------------------------------------------------------------------------------
def clock_msg(ns: int) -> Clock:
    """``rosgraph_msgs/Clock`` at ``ns``."""
    return Clock(clock=stamp(ns))


def joint_state_msg(ns: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float], effort: Sequence[float] = ()) -> JointState:
    """``sensor_msgs/JointState`` stamped ``ns``."""
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def read_joint_state(msg: JointState, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """
    Positions and velocities of ``names`` from a JointState, in that order.

    :raises ValueError: a joint is missing, a field has the wrong length or is not finite.
    """
    n = len(msg.name)
    if len(msg.position) != n or len(msg.velocity) != n:
        raise ValueError(f'joint_states: {n} names but {len(msg.position)} positions and '
                         f'{len(msg.velocity)} velocities')
    if tuple(msg.name) == tuple(names):
        theta, omega = np.array(msg.position), np.array(msg.velocity)
    else:
        where = {name: i for i, name in enumerate(msg.name)}
        missing = [j for j in names if j not in where]
        if missing:
            raise ValueError(f'joint_states: no joint {missing[0]!r} (names: '
                             f'{", ".join(msg.name)})')
        idx = [where[j] for j in names]
        theta, omega = np.array(msg.position)[idx], np.array(msg.velocity)[idx]
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(omega))):
        raise ValueError('joint_states: a position or velocity is not finite')
    return theta, omega


def odometry_msg(ns: int, pose: np.ndarray, twist: np.ndarray) -> Odometry:
    """
    Build the ``nav_msgs/Odometry`` of the body: pose in ``odom``, twist in ``base_link``.

    :param pose: x, y, z [m] and the orientation quaternion w, x, y, z; shape (7,).
    :param twist: body-frame linear [m/s] and angular [rad/s] velocity; shape (6,).
    """
    msg = Odometry()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in pose[:3])
    q = p.orientation
    q.w, q.x, q.y, q.z = (float(v) for v in pose[3:7])
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in twist[:3])
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in twist[3:6])
    return msg


def yaw_of(msg: Odometry) -> float:
    """Return the yaw angle of an odometry pose."""
    q = msg.pose.pose.orientation
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def contact_fields(axes: Sequence[str] = ('t', 'n')) -> tuple[str, ...]:
    """
    Return the quantities of ``foot_contacts`` per leg, in order.

    :param axes: the model's traction axes: ``('t', 'n')`` (leg plane, tangential and normal)
        for the planar models, ``('x', 'y')`` (world) for the 3D one.
    :return: stance, then the traction force and the slip along each axis.
    """
    a, b = axes
    return ('stance', f'F_{a}', f'F_{b}', f'slip_{a}', f'slip_{b}')


def contact_labels(legs: Sequence[str], axes: Sequence[str] = ('t', 'n')) -> list[str]:
    """Return the labels of ``foot_contacts``: ``<leg>/<quantity>`` per leg and quantity."""
    return [f'{leg}/{q}' for leg in legs for q in contact_fields(axes)]


def contact_values(obs: Observation) -> np.ndarray:
    """Return ``foot_contacts`` data: per leg stance (1/0), 2 forces [N], 2 slips [m/s]."""
    table = np.vstack([obs.stance.astype(float), obs.traction])
    return table.T.reshape(-1)


def energy_labels(power_names: Sequence[str]) -> list[str]:
    """Labels of ``energy``: every plant group, then the stored change and the residual."""
    return list(power_names) + ['stored_change', 'power_balance_residual']


def energy_values(obs: Observation) -> np.ndarray:
    """``energy`` data: cumulative J per group, stored energy change J, relative residual."""
    return np.concatenate([obs.energies, [obs.stored_change, obs.residual]])


class StateMessages:
    """
    The per-tick messages, built once and refilled at every tick.

    Constructing an Odometry (two 36-element covariances) and five other messages at every tick
    costs as much as publishing them.

    rclpy serializes a message when it is published, so refilling it afterwards is safe.

    :param joints: joint names (``joint_states``, ``motor_power`` labels).
    :param legs: leg names of ``foot_contacts`` (empty: no such topic).
    :param axes: the model's traction axes.
    :param power_names: the plant's power groups (``energy`` labels).
    """

    def __init__(self, joints: Sequence[str], legs: Sequence[str], axes: Sequence[str],
                 power_names: Sequence[str]) -> None:
        self.clock = Clock()
        self.joint_states = JointState(name=list(joints))
        self.odom = Odometry()
        self.odom.header.frame_id = 'odom'
        self.odom.child_frame_id = 'base_link'
        self.foot_contacts = labelled_array(contact_labels(legs, axes),
                                            [0.0] * 5 * len(legs)) if legs else None
        self.motor_power = labelled_array(joints, [0.0] * len(joints))
        self.energy = labelled_array(energy_labels(power_names), [0.0] * (len(power_names) + 2))
        self._arrays = [m for m in (self.foot_contacts, self.motor_power, self.energy) if m]
        self._labels = [list(m.layout.dim) for m in self._arrays]

    def fill(self, obs: Observation) -> 'StateMessages':
        """Write ``obs`` into every message and return self."""
        t = stamp(obs.ns)
        self.clock.clock = t
        js = self.joint_states
        js.header.stamp = t
        js.position = obs.theta.tolist()
        js.velocity = obs.omega.tolist()
        js.effort = obs.torque.tolist()
        od = self.odom
        od.header.stamp = t
        p, q, tw = od.pose.pose.position, od.pose.pose.orientation, od.twist.twist
        p.x, p.y, p.z, q.w, q.x, q.y, q.z = obs.pose.tolist()
        (tw.linear.x, tw.linear.y, tw.linear.z,
         tw.angular.x, tw.angular.y, tw.angular.z) = obs.twist.tolist()
        if self.foot_contacts is not None:
            self.foot_contacts.data = contact_values(obs).tolist()
        self.motor_power.data = obs.drive_power.tolist()
        self.energy.data = energy_values(obs).tolist()
        # The arrays have no header: a last, empty dimension names the state they belong to
        # (the convention of motor_currents), so a bag reader can match them exactly.
        time_dim = MultiArrayDimension(label=stamp_label(obs.ns), size=0, stride=0)
        for msg, labels in zip(self._arrays, self._labels):
            msg.layout.dim = labels + [time_dim]
        return self


def description_msg(urdf: str) -> String:
    """``std_msgs/String`` with the URDF."""
    return String(data=urdf)


_GREY = ColorRGBA(r=0.6, g=0.6, b=0.65, a=1.0)
_LINK = ColorRGBA(r=0.2, g=0.4, b=0.8, a=1.0)
_STANCE = ColorRGBA(r=0.1, g=0.7, b=0.2, a=1.0)
_SWING = ColorRGBA(r=0.95, g=0.55, b=0.1, a=1.0)


def rotation(q: Sequence[float]) -> np.ndarray:
    """Return the rotation matrix of a unit quaternion (w, x, y, z); shape (3, 3)."""
    w, x, y, z = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def hips_3d(model: Model) -> dict[str, np.ndarray]:
    """Return each leg's hip in the body frame (x, y, z); the planar models' hips have z = 0."""
    out = {}
    for leg in leg_chains(model):
        h = tuple(model.hips.get(leg, (0.0, 0.0)))
        out[leg] = np.array((h + (0.0, 0.0, 0.0))[:3], dtype=float)
    return out


def robot_points(model: Model, pose: np.ndarray, theta: np.ndarray,
                 lift: float = 0.0) -> dict[str, np.ndarray]:
    """
    Return hip, knee(s) and foot of every leg in ``odom``, from the body pose and link angles.

    Links swing in the body's x-z plane through the hip (the legs' sagittal planes).

    :param pose: x, y, z and quaternion w, x, y, z; shape (7,).
    :param lift: height added to the body (the planar models' hip height, see
        :func:`hip_height`).
    :return: per leg an array of shape (links + 1, 3).
    """
    r = rotation(pose[3:7])
    origin = np.asarray(pose[:3], dtype=float) + np.array([0.0, 0.0, lift])
    hips = hips_3d(model)
    out = {}
    for leg, points in leg_points(model, theta).items():
        body = np.column_stack([hips[leg][0] + points[:, 0],
                                np.full(len(points), hips[leg][1]),
                                hips[leg][2] + points[:, 1]])
        out[leg] = origin + body @ r.T
    return out


class MarkerBuilder:
    """
    ``visualization_msgs/MarkerArray`` of the robot in ``odom``: body, links, feet.

    RViz or Foxglove show the robot from this alone, with no TF tree. Feet are green in stance
    and orange in swing.

    :param model: the model drawn.
    :param lift: height added to the body pose, m: the planar models' hip height (see
        :func:`hip_height`), 0 for the 3D model, whose pose has its own height.
    """

    def __init__(self, model: Model, lift: float) -> None:
        self.model = model
        self.lift = float(lift)
        hips = hips_3d(model)
        xs = [h[0] for h in hips.values()]
        ys = [h[1] for h in hips.values()]
        self.size = (max(max(xs) - min(xs), 0.1), max(max(ys) - min(ys), 0.1), 0.08)
        self.centre = np.array([sum(xs) / len(xs), sum(ys) / len(ys),
                                sum(h[2] for h in hips.values()) / len(hips)])

    def build(self, ns: int, obs: Observation) -> MarkerArray:
        """Build the markers of one state."""
        pose = obs.pose
        r = rotation(pose[3:7])
        centre = np.asarray(pose[:3]) + np.array([0.0, 0.0, self.lift]) + r @ self.centre
        body = self._marker(ns, 'body', Marker.CUBE)
        body.pose.position.x, body.pose.position.y, body.pose.position.z = (
            float(v) for v in centre)
        q = body.pose.orientation
        q.w, q.x, q.y, q.z = (float(v) for v in pose[3:7])
        body.scale.x, body.scale.y, body.scale.z = self.size
        body.color = _GREY
        links = self._marker(ns, 'links', Marker.LINE_LIST)
        links.scale.x = 0.03
        links.color = _LINK
        feet = self._marker(ns, 'feet', Marker.SPHERE_LIST)
        feet.scale.x = feet.scale.y = feet.scale.z = 0.07
        feet.color = _STANCE
        stance = dict(zip(self.model.legs, obs.stance)) if len(obs.stance) else {}
        for leg, points in robot_points(self.model, pose, obs.theta, self.lift).items():
            world = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
            for a, b in zip(world[:-1], world[1:]):
                links.points += [a, b]
            feet.points.append(world[-1])
            feet.colors.append(_STANCE if stance.get(leg, False) else _SWING)
        return MarkerArray(markers=[body, links, feet])

    @staticmethod
    def _marker(ns: int, name: str, kind: int) -> Marker:
        m = Marker()
        m.header.stamp = stamp(ns)
        m.header.frame_id = 'odom'
        m.ns = name
        m.id = 0
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        return m


# -- latency statistics -----------------------------------------------------------------------
@dataclass
class Percentiles:
    """A bounded window of samples and its percentiles (for the node's run report)."""

    size: int = 20000
    values: deque = field(default_factory=deque)

    def add(self, value: float) -> None:
        """Add one sample, dropping the oldest beyond ``size``."""
        self.values.append(float(value))
        if len(self.values) > self.size:
            self.values.popleft()

    def summary(self, scale: float = 1.0) -> dict[str, float | int | None]:
        """n, p50, p99 and max of the window, times ``scale``."""
        if not self.values:
            return {'n': 0, 'p50': None, 'p99': None, 'max': None}
        a = np.asarray(self.values) * scale
        return {'n': int(a.size), 'p50': float(np.percentile(a, 50)),
                'p99': float(np.percentile(a, 99)), 'max': float(a.max())}


def stats_json(stats: dict) -> str:
    """Dump the node's run statistics as JSON."""
    return json.dumps(stats, default=_jsonable)


__all__ = ['advance', 'CommandGate', 'Observation', 'Observer', 'MarkerBuilder', 'Throttle',
           'Verdict', 'labelled_array', 'read_labelled', 'store_sample', 'save_record',
           'load_record', 'leg_points', 'hip_height', 'joint_state_msg',
           'read_joint_state', 'odometry_msg', 'clock_msg', 'stamp', 'stamp_ns', 'ns_of_time',
           'stamp_label', 'parse_stamp_label']
