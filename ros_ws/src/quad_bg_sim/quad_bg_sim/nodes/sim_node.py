"""
Simulator node ``sim``: the plant stepped in real time (or lockstep) behind ROS 2 topics.

The loop is the offline runner's (quad_bg_sim/runner.py) with DDS between plant and servo: at
every publish tick the node applies the motor currents it holds, advances the plant by the
publish period (a whole number of physics steps) and publishes the new state, stamped with
simulation time. The gait node answers each ``joint_states``; with the answer in before the
next tick (or in lockstep, always) the run is the offline run.

Threads: physics, paced (quad_bg_sim/pacing.py, the ``Pacer``: the node asks it when to tick
and publishes) by absolute deadlines on ``time.monotonic()`` (no drift: deadline k is
anchor + k period / real_time_factor; more than 50 ms behind, the deadlines are re-anchored
with a warning rather than caught up in a burst); a TopicPump that waits on the two high-rate
subscriptions and takes every message as it arrives; an executor spinning continuously for the
services and the parameter services. Real-time modes: when the answer to the latest state is
late, a tick waits for it up to ``command_grace`` of the period (on time, only the slack the
tick does not need; behind its deadline, the whole grace, so that catching up stays closed
loop). Lockstep (``real_time_factor`` 0): every tick waits for the answer to the state
before it (up to ``LOCKSTEP_WALL_TIMEOUT`` of wall time; with the watchdog tripped it runs at
real time until commands resume). With ``wait_for_commands`` the clock holds at t = 0 until
the first valid command arrives (the state t = 0 is re-published at 10 Hz meanwhile, so a bag
may hold it more than once), so the gait starts at its t = 0 as offline.

Published topics (relative names; rate = ``publish_rate``, 500 Hz by default, unless noted):

- ``/clock`` (rosgraph_msgs/Clock, a global name even under a namespace; only with
  ``publish_clock``): simulation time, once per tick.
- ``joint_states`` (sensor_msgs/JointState): ``name`` = the model's joints in motor order,
  ``position`` = absolute link angle from the vertical [rad, positive forward], ``velocity``
  [rad/s], ``effort`` = motor torque at the gyrator [N m].
- ``odom`` (nav_msgs/Odometry): frame ``<prefix>odom``, child ``<prefix>base_link``; pose
  (planar models: x, y, yaw, with z = the constant hip height the markers and TF use; quad3d:
  full 3D) and the body-frame twist (planar: u, v, yaw rate); covariances: 1e-12 for the DOFs
  the model has (ground truth), 1e6 for those a planar model lacks (z, roll, pitch). The leg
  model has no body: its pose stays at the origin.
- ``/tf`` (tf2_msgs/TFMessage, global; ``publish_tf`` all/odom/none, ``tf_rate`` Hz of
  simulation time and with every ``robot_markers``): ``<prefix>odom`` → ``<prefix>base_link``
  (odom's pose) and every moving link frame of the URDF; ``/tf_static`` (transient local):
  the fixed frames (feet). ``frame_prefix`` (``auto``: ``robot1/`` under ``/robot1``).
- ``foot_contacts`` (std_msgs/Float64MultiArray, walking models only): per leg, labels
  ``<leg>/stance`` (1 stance, 0 swing), ``<leg>/F_t``, ``<leg>/F_n`` (traction on the foot,
  tangential and normal, N), ``<leg>/slip_t``, ``<leg>/slip_n`` (foot slip velocity, m/s);
  quad3d's axes are the world's: ``F_x``, ``F_y``, ``slip_x``, ``slip_y``.
- ``motor_power`` (std_msgs/Float64MultiArray): labels = joints; electrical power each motor
  drive delivers (V i at its source bond), W.
- ``energy`` (std_msgs/Float64MultiArray): cumulative energies since the start (or last
  reset), J, labelled by plant group (``drive_<joint>``, ``mechanical``,
  ``dissipated_<role>``, ``storage``), then ``stored_change`` (J) and
  ``power_balance_residual`` (relative, -).
- ``robot_markers`` (visualization_msgs/MarkerArray, ``marker_rate`` Hz of wall time, 30):
  body box, links, feet (green stance, orange swing) in ``<prefix>odom``: RViz or Foxglove
  show the robot with no TF tree.
- ``sim_info`` (std_msgs/String, transient local, once): JSON of the run's settings: model,
  parameter tables and values, physics step, control (publish) period, integration method, so a
  bag carries what ``compare`` needs to flag runs whose parameters differ; the link lengths and
  hip positions (m), from which the gait node's steering derives its envelope.
- ``robot_description`` (std_msgs/String, transient local, once): URDF of the model
  (quad_bg_sim/urdf.py).
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, about once a wall second; absolute, the
  ROS convention, status names prefixed with the node's namespace and name): ``sim: real
  time``, ``sim: commands``, ``sim: watchdog``, ``sim: energy`` (quad_bg_sim/diagnostics.py).

Labelled arrays: ``layout.dim[i].label`` names ``data[i]`` (size 1, stride 1), and a last,
empty dimension labelled ``stamp=<sec>.<nanosec>`` names the state they belong to (they have no
header); see quad_gait/protocol.py.

Subscribed: ``motor_currents`` (std_msgs/Float64MultiArray, A, joint order; labels = joints or
none; an optional last dimension labelled ``stamp=<sec>.<nanosec>`` names the joint_states
answered) and ``joint_references`` (sensor_msgs/JointState from the gait node, for the run
record's reference column; only when ``metrics_file`` or ``record_file`` is set, as the record
is kept only then). Services: ``reset`` (std_srvs/Trigger: back to t = 0 and the
initial pose, the run record restarts) and ``pause`` (std_srvs/SetBool: true pauses the clock
and all publishing, false resumes).

Parameters (``sim --help`` lists them): every one has a value and a description. The ones
marked ``runtime`` in :data:`SPECS` (real_time_factor, current_limit, watchdog_timeout,
command_grace, command_max_age, marker_rate) change while the node runs, validated by the
set-parameters callback (a refusal answers with a reason and logs one warning), and sim_info is
re-published with them; the others are read-only. A real_time_factor set switches between
paced and lockstep at the next tick, with new deadlines from the state then held.

Commands are held zero-order; the rules for bad ones (rejected or clamped, a throttled one-line
warning per kind) and the watchdog are quad_bg_sim.command_gate.CommandGate's. An integrator
failure resets to the initial state with an error (three in a row, each within 1 s of the
reset: the run ends, or without ``duration`` the node pauses). On shutdown (SIGINT, SIGTERM or
the end of ``duration``) the node writes ``metrics_file`` (the ``simulate --json`` object plus
a ``sim_node`` section of timing and command figures) and ``record_file``.
"""

from collections import OrderedDict
from dataclasses import dataclass, replace
import gc
import json
import math
from pathlib import Path
import queue
import signal
import sys
import threading
import time
import traceback
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from quad_gait.config import config_path
from quad_gait.gaits import resolve_gait
from quad_gait.node_support import (check_runtime_value, declare_parameters, ExecutorThread,
                                    fail, init_ros, node_defaults, normalizer,
                                    ParameterSpec, PumpedCallbackGroup, TopicPump, usage,
                                    wants_help)
from quad_gait.protocol import ns_of_time, read_labelled, stamp_ns

from ..analysis.metrics import compute_metrics
from ..analysis.run_record import RunRecord, save_record
from ..bondgraph.integrate import METHODS
from ..cli.common import check_writable, parse_assignments, USER_ERRORS
from ..command_gate import CommandGate, Throttle
from ..diagnostics import sim_statuses, Snapshot
from ..frames import AUTO, check_publish_tf, resolve_frame_prefix
from ..geometry import hip_height
from ..messages import description_msg, MarkerBuilder, StateMessages, TransformMessages
from ..models import build_model, MODELS
from ..observation import advance, Observation, StateSampler
from ..pacing import FAILURE_WINDOW_NS, LOCKSTEP_WALL_TIMEOUT, Pacer
from ..plant import Plant
from ..runner import accuracy_warning, check_steps, control_period_problem, step_limits
from ..stats import Percentiles
from ..urdf import urdf_from_model

DEFAULTS_FILE = 'sim.yaml'
NODE_NAME = 'sim'
# s. Python hands the GIL to a waiting thread after this long (default 5 ms): the pump thread
# must not wait for the physics thread's tick to finish before it takes a command.
SWITCH_INTERVAL = 1e-3
# Throttle period of repeated warnings, s.
WARN_PERIOD = 5.0
# Wall seconds of state history each publisher keeps for its reliable readers (see __init__).
STATE_HISTORY_S = 5.0
# At the end, wall seconds the node waits for its reliable readers to acknowledge every sample.
ACK_TIMEOUT = 5.0
# Wall seconds between two diagnostics (DiagnosticArray on /diagnostics, the ROS convention).
DIAGNOSTICS_PERIOD = 1.0
DIAGNOSTICS_TOPIC = '/diagnostics'
# What sim_info reports of the parameters that may change at run time (re-published on a set).
RUNTIME_INFO = ('real_time_factor', 'current_limit', 'watchdog_timeout', 'command_grace',
                'command_max_age', 'marker_rate')

SPECS = (
    ParameterSpec('model', 'string', f'model id ({", ".join(MODELS)})'),
    ParameterSpec('params_files', 'string_array',
                  "parameter tables replacing the model's own; [] = the model's"),
    ParameterSpec('parameter_overrides', 'string_array',
                  'single parameter values, NAME=VALUE; [] = none'),
    ParameterSpec('method', 'string', f'integrator ({", ".join(METHODS)})'),
    ParameterSpec('physics_step', 'double', 'integrator step, s', 1e-5, 0.01),
    ParameterSpec('publish_rate', 'double',
                  'state topics per second, Hz; the period is a whole number of physics steps',
                  1.0, 5000.0),
    ParameterSpec('marker_rate', 'double', 'robot_markers per wall second, Hz; 0 = none',
                  0.0, 200.0, runtime=True),
    ParameterSpec('real_time_factor', 'double',
                  'simulated s per wall s; 0 = lockstep with the motor_currents', 0.0, 1000.0,
                  runtime=True),
    ParameterSpec('initial_gait', 'string',
                  "gait whose starting pose the joints start in; '' = the model's default"),
    ParameterSpec('initial_angles', 'double_array',
                  "initial link angles, rad, joint order (replaces initial_gait's pose); "
                  "[] = initial_gait's"),
    ParameterSpec('wait_for_commands', 'bool',
                  'hold the clock at t = 0 until the first valid motor_currents'),
    ParameterSpec('wait_for_subscribers', 'integer',
                  'and until joint_states has this many subscribers (gait node, recorder, ...)',
                  0, 100),
    ParameterSpec('wait_for_all_topics', 'bool',
                  'and until every state topic has a subscriber (a recorder records them all; '
                  'odom one more per gait node)'),
    ParameterSpec('watchdog_timeout', 'double',
                  'no valid command for this long (wall or sim time) -> zero currents, s',
                  1e-3, 60.0, runtime=True),
    ParameterSpec('current_limit', 'double', 'commands beyond this magnitude are clamped, A',
                  1e-6, 1e12, runtime=True),
    ParameterSpec('command_grace', 'double',
                  'fraction of a period a tick waits for the answer to the latest state',
                  0.0, 1.0, runtime=True),
    ParameterSpec('command_max_age', 'double',
                  'a command answering a state older than this (sim time) is stale, s',
                  0.0, 60.0, runtime=True),
    ParameterSpec('duration', 'double',
                  'simulated seconds to run, then write the files and exit; 0 = until stopped',
                  0.0, 1e7),
    ParameterSpec('metrics_file', 'string', "run metrics JSON written on shutdown; '' = none"),
    ParameterSpec('record_file', 'string', "run record .npz written on shutdown; '' = none"),
    ParameterSpec('record_duration', 'double', 'simulated seconds kept in the run record, s',
                  0.0, 1e7),
    # TF, frames and the clock of several robots (SimNode._setup_frames).
    ParameterSpec('publish_tf', 'string',
                  'tf/tf_static: all (odom, body and link frames), odom (odom -> base_link '
                  'only, links from robot_state_publisher) or none'),
    ParameterSpec('tf_rate', 'double',
                  'tf messages per simulated second, Hz (and with every robot_markers); '
                  '0 = with every state', 0.0, 5000.0),
    ParameterSpec('frame_prefix', 'string',
                  f"prepended to every TF frame and URDF link name; '{AUTO}' = the namespace "
                  "(/robot1 -> robot1/), '' = none"),
    ParameterSpec('publish_clock', 'bool',
                  'publish /clock (global); false for every simulator but one on a domain'),
)


@dataclass(frozen=True)
class SimSettings:
    """The simulator's parameters, read once (see :data:`SPECS` for their meaning)."""

    model: str
    params_files: tuple[str, ...] | None
    overrides: dict[str, float]
    method: str
    physics_step: float
    publish_rate: float
    marker_rate: float
    real_time_factor: float
    initial_gait: str
    initial_angles: tuple[float, ...] | None
    wait_for_commands: bool
    wait_for_subscribers: int
    wait_for_all_topics: bool
    watchdog_timeout: float
    current_limit: float
    command_grace: float
    command_max_age: float
    duration: float
    metrics_file: str
    record_file: str
    record_duration: float

    @property
    def substeps(self) -> int:
        """Physics steps per publish period."""
        return int(round(1.0 / (self.publish_rate * self.physics_step)))

    @property
    def period_ns(self) -> int:
        """Publish period in ns of simulation time."""
        return ns_of_time(self.substeps * self.physics_step)

    @property
    def lockstep(self) -> bool:
        """Whether every step waits for the answer to the state before it."""
        return self.real_time_factor == 0.0


def settings_from(values: dict[str, Any]) -> SimSettings:
    """
    Check the declared parameter values together and build the settings.

    :raises ValueError: one line naming the parameter.
    """
    if values['model'] not in MODELS:
        raise ValueError(f"parameter model: unknown model '{values['model']}' (valid: "
                         f"{', '.join(MODELS)})")
    if values['method'] not in METHODS:
        raise ValueError(f"parameter method: unknown integrator '{values['method']}' (valid: "
                         f"{', '.join(METHODS)})")
    step, rate = values['physics_step'], values['publish_rate']
    ratio = 1.0 / (rate * step)
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ValueError(f'parameter publish_rate: {rate:g} Hz is not a whole number of physics'
                         f' steps ({step:g} s) per period (period {1.0 / rate:g} s)')
    # The period only bounds the rate of the commands, which another node computes: the sim
    # warns about it at start-up (SimNode) rather than refusing it.
    check_steps(values['model'], step, step, 'parameter physics_step')
    files = tuple(f for f in (values['params_files'] or ()) if f) or None
    try:
        overrides = parse_assignments([a for a in (values['parameter_overrides'] or ()) if a])
    except ValueError as exc:
        raise ValueError(f'parameter parameter_overrides: {exc}'.replace('--set ', '')) from None
    angles = values['initial_angles']
    angles = tuple(float(a) for a in angles) if angles else None
    if angles is not None and not all(math.isfinite(a) for a in angles):
        raise ValueError(f'parameter initial_angles: not all finite: {list(angles)}')
    return SimSettings(
        model=values['model'], params_files=files, overrides=overrides,
        method=values['method'], physics_step=step, publish_rate=rate,
        marker_rate=values['marker_rate'], real_time_factor=values['real_time_factor'],
        initial_gait=values['initial_gait'], initial_angles=angles,
        wait_for_commands=values['wait_for_commands'],
        wait_for_subscribers=values['wait_for_subscribers'],
        wait_for_all_topics=values['wait_for_all_topics'],
        watchdog_timeout=values['watchdog_timeout'], current_limit=values['current_limit'],
        command_grace=values['command_grace'], command_max_age=values['command_max_age'],
        duration=values['duration'],
        metrics_file=values['metrics_file'], record_file=values['record_file'],
        record_duration=values['record_duration'])


def energy_balance_error(node: 'SimNode') -> float | None:
    """
    Return the run's relative energy-balance error (the metrics' ``energy_balance_rel``).

    From the run record when one is kept; otherwise from the plant's cumulative energies
    (the drives' positive work, which needs the samples, left out of the throughput).
    """
    if node.recording and node.samples > 1:
        return compute_metrics(node.run_record())['energy_balance_rel']
    plant = node.plant
    energies = dict(zip(plant.power_names, plant.energies))
    net = sum(v for k, v in energies.items() if k.startswith('drive_'))
    external = sum(v for k, v in energies.items() if k.startswith('source_'))
    dissipated = [v for k, v in energies.items() if k.startswith('dissipated_')]
    stored = plant.stored_energy() - plant.initial_energy
    throughput = max(abs(net), abs(stored), sum(abs(v) for v in dissipated))
    balance = net + external - stored - sum(dissipated)
    return abs(balance) / throughput if throughput > 0 else 0.0


def warn_accuracy(node: 'SimNode') -> None:
    """Log a warning, when the run ends, if its measured energy-balance error is poor."""
    try:
        warning = accuracy_warning(node.model.name, node.settings.physics_step,
                                   energy_balance_error(node))
    except (ArithmeticError, ValueError) as exc:
        warning = f'warning: energy balance not measured ({exc})'
    if warning:
        node.get_logger().warning(warning)


class SimNode(Node):
    """The simulator node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        defaults = node_defaults(config_path(DEFAULTS_FILE, 'quad_bg_sim'), NODE_NAME)
        values = declare_parameters(self, SPECS, defaults)
        s = self.settings = settings_from(values)
        prefix = self._check_frames(values)
        for name in ('metrics_file', 'record_file'):
            if getattr(s, name):
                check_writable(getattr(s, name), f'parameter {name}')
        model = self.model = build_model(s.model, s.params_files, s.overrides,
                                         'parameter parameter_overrides')
        for early in (accuracy_warning(model.name, s.physics_step, None),
                      control_period_problem(model.name, s.substeps * s.physics_step,
                                             'parameter publish_rate')):
            if early:
                self.get_logger().warning(early)
        gait, _ = resolve_gait(s.initial_gait or None, model.name, model.legs)
        if s.initial_angles is not None:
            if len(s.initial_angles) != len(model.joints):
                raise ValueError(f'parameter initial_angles: {len(s.initial_angles)} angles for '
                                 f'{len(model.joints)} joints ({", ".join(model.joints)})')
            self.initial_angles = np.array(s.initial_angles)
        else:
            self.initial_angles = gait.reference(0.0, model.joints)[0]
        self.gait = gait
        self.get_logger().info(f"deriving the equations of model '{model.name}'...")
        wall = time.perf_counter()
        self.plant = Plant(model, physics_step=s.physics_step, method=s.method,
                           initial_angles=self.initial_angles)
        self.get_logger().info(f'ready in {time.perf_counter() - wall:.1f} s: {s.publish_rate:g}'
                               f' Hz, {s.substeps} physics step(s) of {s.physics_step:g} s per '
                               'period, ' + ('lockstep' if s.lockstep else
                                             f'real-time factor {s.real_time_factor:g}'))
        self.observer = StateSampler(self.plant)
        self.gate = CommandGate(model.joints, s.current_limit, s.watchdog_timeout,
                                s.command_max_age,
                                LOCKSTEP_WALL_TIMEOUT if s.lockstep else None)
        self.throttle = Throttle(WARN_PERIOD)
        # The planar models have no height: draw them standing on their deepest foot.
        lift = 0.0 if model.spatial else hip_height(model, self.initial_angles)
        self._setup_frames(values, lift, prefix)
        self.markers = MarkerBuilder(model, lift, prefix)
        self.messages = StateMessages(model.joints, self.observer.legs,
                                      self.observer.traction_axes, self.plant.power_names,
                                      lift, prefix, model.spatial)

        # STATE_HISTORY_S of history: a reliable subscriber (the recorder) that falls behind
        # by up to that much still gets every state; a reliable keep-last writer overwrites
        # samples its readers have not acknowledged once its history is full.
        state_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                               depth=max(10, int(math.ceil(s.publish_rate * STATE_HISTORY_S))),
                               reliability=ReliabilityPolicy.RELIABLE)
        # Per topic: [publications, distinct states, first stamp, last stamp] (report()).
        self.published: dict[str, list[int]] = {}
        self.acked: bool | None = None
        command_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                                 reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # /clock is global (absolute): use_sim_time nodes in any namespace read it.
        self.pub_clock = (self.create_publisher(Clock, '/clock', state_qos)
                          if self.publish_clock else None)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', state_qos)
        self.pub_odom = self.create_publisher(Odometry, 'odom', state_qos)
        self.pub_contacts = (self.create_publisher(Float64MultiArray, 'foot_contacts', state_qos)
                             if model.walking else None)
        self.pub_power = self.create_publisher(Float64MultiArray, 'motor_power', state_qos)
        self.pub_energy = self.create_publisher(Float64MultiArray, 'energy', state_qos)
        self.pub_markers = self.create_publisher(MarkerArray, 'robot_markers', 10)
        self.pub_description = self.create_publisher(String, 'robot_description', latched)
        self.pub_info = self.create_publisher(String, 'sim_info', latched)
        # 500-1000 messages/s each: served by a TopicPump thread, not by the executor. The
        # references only feed the run record, kept only when a file is to be written.
        self.recording = bool(s.metrics_file or s.record_file)
        pumped = PumpedCallbackGroup()
        subscriptions = [self.create_subscription(
            Float64MultiArray, 'motor_currents', self._on_command, command_qos,
            callback_group=pumped)]
        if self.recording:
            subscriptions.append(self.create_subscription(
                JointState, 'joint_references', self._on_reference, command_qos,
                callback_group=pumped))
        self.sub_commands = subscriptions[0]
        self.pump = TopicPump(self, subscriptions, admit={subscriptions[0]: self._admit_command})
        self.create_service(Trigger, 'reset', self._on_reset)
        self.create_service(SetBool, 'pause', self._on_pause)
        self.pub_description.publish(description_msg(urdf_from_model(model, prefix)))
        self._create_tf_publishers(latched)
        self._publish_info()
        self._state_publishers = [p for p in (self.pub_clock, self.pub_joints, self.pub_odom,
                                              self.pub_contacts, self.pub_power,
                                              self.pub_energy) if p is not None]
        # Resolved once: a publisher's topic_name asks rcl at every access (1.5 us), per tick.
        self._state_topics = [p.topic_name for p in self._state_publishers]
        self._markers_topic = self.pub_markers.topic_name

        self._requests: queue.Queue = queue.Queue()
        self.stop_event = threading.Event()
        self.finished = False
        # Bounded, oldest first (stamps restart at 0 after a reset: prune by arrival, not value).
        self._references: OrderedDict[int, np.ndarray] = OrderedDict()
        self._latest_reference: np.ndarray | None = None
        self._sent: OrderedDict[int, float] = OrderedDict()
        self._last_markers = -math.inf
        self.stats = {
            'ticks': 0, 'overruns': 0, 'late_commands': 0, 'resets': 0,
            'integrator_failures': 0, 'record_truncated': False,
        }
        self.wake_error = Percentiles()
        self.round_trip = Percentiles()
        self.command_to_state = Percentiles()
        self.tick_time = Percentiles()
        self._last_arrival = -math.inf
        self.pacer = Pacer(s.period_ns, s.publish_rate, s.real_time_factor, s.command_grace,
                           self.gate)
        self._new_record()
        self._thread = threading.Thread(target=self._run, name='physics', daemon=True)
        # Health, about once a wall second (the executor's timer), and the runtime parameters.
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._energy_tolerance = step_limits(model.name).energy_tolerance
        self._snapshot: Snapshot | None = None
        self._waiting = self._waits()
        self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics)
        self.add_pre_set_parameters_callback(normalizer(SPECS))
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # -- runtime parameters, sim_info, diagnostics (executor thread) --------------------------
    def _publish_info(self) -> None:
        s, model = self.settings, self.model
        self.pub_info.publish(String(data=json.dumps({
            'model': model.name, 'tables': list(model.tables),
            'parameters': dict(model.parameters), 'physics_step_s': s.physics_step,
            'control_period_s': s.substeps * s.physics_step, 'method': s.method,
            'body_mass_kg': model.parameters.get('M_b'),
            'gravity': model.parameters.get('g', 9.81),
            'link_lengths': dict(model.link_lengths),
            'hips': {leg: list(h) for leg, h in model.hips.items()},
            'publish_rate_hz': s.publish_rate,
            'runtime': {name: getattr(s, name) for name in RUNTIME_INFO}})))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Validate and apply a set of runtime parameters (rclpy refuses the read-only ones)."""
        specs = {spec.name: spec for spec in SPECS}
        changes = {}
        for param in parameters:
            spec = specs.get(param.name)
            if spec is None:
                continue            # rclpy's own (use_sim_time, ...)
            problem = check_runtime_value(spec, param.value)
            if problem:
                self.get_logger().warning(f'parameter set refused: {problem}')
                return SetParametersResult(successful=False, reason=problem)
            changes[param.name] = param.value
        if changes:
            self.apply_runtime(changes)
        return SetParametersResult(successful=True)

    def apply_runtime(self, changes: dict[str, Any]) -> None:
        """Make validated runtime parameter values take effect, and report them."""
        old = self.settings
        s = self.settings = replace(old, **changes)
        gate = self.gate
        gate.current_limit = float(s.current_limit)
        gate.watchdog_timeout = float(s.watchdog_timeout)
        gate.max_age_ns = ns_of_time(s.command_max_age)
        self.pacer.command_grace = s.command_grace
        if s.real_time_factor != old.real_time_factor or \
                s.watchdog_timeout != old.watchdog_timeout:
            # The pace changes between ticks, in the physics thread.
            self._requests.put(('retime', s.real_time_factor, threading.Event(), {}))
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{k} = {v:g}' for k, v in sorted(changes.items())))
        self._publish_info()

    def _retime(self, rtf: float) -> None:
        # Paced <-> lockstep, or another pace: new deadlines from the state held now.
        pacer, lockstep = self.pacer, rtf == 0.0
        pacer.lockstep = lockstep
        pacer.rate = rtf if not lockstep else 1.0
        self.gate.wall_timeout = LOCKSTEP_WALL_TIMEOUT if lockstep else \
            self.settings.watchdog_timeout
        self._anchor()
        self._run_start, self._run_wall0 = time.monotonic(), self._run_wall
        self.get_logger().info('now ' + ('lockstep' if lockstep else
                                         f'real-time factor {rtf:g}'))

    def snapshot(self) -> Snapshot:
        """Take the counters the diagnostics are judged on (any thread)."""
        s, gate, obs = self.settings, self.gate, self._obs
        state = 'paused' if self.pacer.paused else ('waiting' if self._waiting else 'running')
        return Snapshot(
            wall=time.monotonic(), sim_s=obs.ns * 1e-9, state=state,
            real_time_factor=s.real_time_factor, ticks=self.stats['ticks'],
            overruns=self.stats['overruns'], late_commands=self.stats['late_commands'],
            accepted=gate.accepted, rejected=dict(gate.counts),
            current_limit=gate.current_limit, has_command=gate.has_command,
            tripped=gate.tripped, trips=gate.trips, watchdog_timeout=gate.watchdog_timeout,
            residual=float(obs.residual),
            energies=dict(zip(self.plant.power_names, map(float, obs.energies))),
            stored_change=float(obs.stored_change), energy_tolerance=self._energy_tolerance,
            integrator_failures=self.stats['integrator_failures'])

    def publish_diagnostics(self) -> None:
        """Publish the statuses of quad_bg_sim.diagnostics on ``/diagnostics``."""
        if getattr(self, '_obs', None) is None:
            return                  # no state yet
        now = self.snapshot()
        before, self._snapshot = self._snapshot, now
        if before is not None and (before.state != 'running' or now.sim_s < before.sim_s):
            before = None           # no pace across a wait, a pause or a reset
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        hardware = self.get_fully_qualified_name()
        prefix = hardware.lstrip('/')
        for status in sim_statuses(prefix, now, before):
            msg.status.append(DiagnosticStatus(
                level=bytes([status.level]), name=status.name, message=status.message,
                hardware_id=hardware,
                values=[KeyValue(key=k, value=v) for k, v in status.values]))
        self.pub_diagnostics.publish(msg)

    # -- record ---------------------------------------------------------------------------
    def _new_record(self) -> None:
        s = self.settings
        per_second = 1.0 / (s.substeps * s.physics_step)
        self._record_limit = int(round(s.record_duration * per_second)) + 1
        n = min(self._record_limit, int(60 * per_second) + 1)
        self.record = RunRecord.empty(self.model, self.gait.name if self.model.walking else None,
                                      n, self.plant.power_names)
        self.record.meta.update({
            'physics_step_s': s.physics_step, 'control_period_s': s.substeps * s.physics_step,
            'method': s.method, 'gait_description': self.gait.describe(),
            'real_time_factor_requested': s.real_time_factor, 'source': 'sim node'})
        self.samples = 0
        self._run_wall = 0.0
        self._run_start: float | None = None
        self._run_wall0 = 0.0

    def _store(self, obs: Observation, currents: np.ndarray) -> None:
        if not self.recording:
            return
        k = self.samples
        if k >= len(self.record.t):
            if k >= self._record_limit:
                if not self.stats['record_truncated']:
                    self.stats['record_truncated'] = True
                    self.get_logger().warning(
                        f'run record full ({self.settings.record_duration:g} s, parameter '
                        'record_duration): later samples are not recorded')
                return
            self.record = self.record.resized(min(2 * k, self._record_limit))
        reference = self._references.get(obs.ns)
        if reference is None:
            # Before any reference arrives, the record holds the measured angles (error 0).
            reference = self._latest_reference if self._latest_reference is not None \
                else obs.theta
        self.record.store(k, obs, reference, currents)
        self.samples = k + 1

    def run_record(self) -> RunRecord:
        """Return the samples recorded since the start (or the last reset)."""
        record = self.record.resized(self.samples)
        if self.samples > 1:
            record.meta['duration_s'] = float(record.t[-1] - record.t[0])
        record.meta['wall_s'] = self._run_wall or None
        return record

    # -- callbacks (commands and references: pump thread; services: executor thread) -----
    def _warn(self, kind: str, message: str) -> None:
        held_back = self.throttle.check(kind, time.monotonic())
        if held_back is not None:
            since = f'{held_back} more since the last; ' if held_back else ''
            self.get_logger().warning(f'{message} ({since}repeats of this kind are not logged '
                                      f'for {WARN_PERIOD:g} s)')

    def log_suppressed(self) -> None:
        """Log the totals of the throttled warnings not logged, if any (at shutdown)."""
        line = self.throttle.summary()
        if line is not None:
            self.get_logger().info(line)

    def _admit_command(self) -> bool:
        # Asked by the pump before a motor_currents message is read: a flood is dropped unread.
        if self.gate.admit(time.monotonic()):
            return True
        self._warn('flood', f'motor_currents: more than {self.gate.flood_per_state} commands '
                   'per published state (a flood): the excess is dropped unread')
        return False

    def _on_command(self, msg: Float64MultiArray) -> None:
        wall = time.monotonic()
        labels, data, stamp_text = read_labelled(msg)
        verdict = self.gate.offer(labels, data, stamp_text, wall)
        if verdict.problem:
            self._warn(verdict.problem, verdict.message)
        if verdict.accepted:
            answered = self.gate.answered_ns()
            sent = self._sent.get(answered) if answered is not None else None
            if sent is not None:
                self.round_trip.add(wall - sent)

    def _on_reference(self, msg: JointState) -> None:
        if tuple(msg.name) != self.model.joints or len(msg.position) != len(msg.name):
            self._warn('reference', 'joint_references: names or positions do not match the '
                       f'joints {list(self.model.joints)}: ignored')
            return
        ns = stamp_ns(msg.header.stamp)
        self._latest_reference = np.array(msg.position)
        self._references[ns] = self._latest_reference
        while len(self._references) > 64:
            self._references.popitem(last=False)

    def _request(self, kind: str, value: Any = None, timeout: float = 2.0) -> str | None:
        done = threading.Event()
        box: dict[str, str] = {}
        self._requests.put((kind, value, done, box))
        if not done.wait(timeout):
            return None
        return box.get('message', '')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        message = self._request('reset')
        response.success = message is not None
        response.message = message if message is not None else 'reset not done in time'
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response):
        message = self._request('pause', bool(request.data))
        response.success = message is not None
        response.message = message if message is not None else 'pause not done in time'
        return response

    # -- physics thread -------------------------------------------------------------------
    def start(self) -> None:
        """Start the physics thread."""
        self._thread.start()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the physics thread to end."""
        self._thread.join(timeout)

    @property
    def running(self) -> bool:
        """Whether the physics thread is alive."""
        return self._thread.is_alive()

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # noqa: B902 (the thread reports any failure, then stops)
            self.get_logger().error(f'physics thread failed: {type(exc).__name__}: {exc}')
            traceback.print_exc()
            self.stats['physics_error'] = f'{type(exc).__name__}: {exc}'
        finally:
            self.stop_event.set()

    def _publish(self) -> Observation:
        obs = self.observer.observe(self.plant)
        if not obs.is_finite():
            raise FloatingPointError('a quantity of the new state is not finite')
        ns = obs.ns
        self.gate.published(ns)
        wall = time.monotonic()
        self._sent[ns] = wall
        while len(self._sent) > 256:
            self._sent.popitem(last=False)
        m = self.messages.fill(obs)
        if self.pub_clock is not None:
            self.pub_clock.publish(m.clock)
        self.pub_joints.publish(m.joint_states)
        self.pub_odom.publish(m.odom)
        if self.pub_contacts is not None:
            self.pub_contacts.publish(m.foot_contacts)
        self.pub_power.publish(m.motor_power)
        self.pub_energy.publish(m.energy)
        for topic in self._state_topics:
            self._count(topic, ns)
        rate = self.settings.marker_rate
        if rate > 0 and wall - self._last_markers >= 1.0 / rate:
            self._last_markers = wall
            self.pub_markers.publish(self.markers.build(ns, obs))
            self._count(self._markers_topic, ns)
            self._publish_tf(obs, force=True)
        else:
            self._publish_tf(obs)
        self._obs = obs
        return obs

    # -- TF and frames ------------------------------------------------------------------------
    def _check_frames(self, values: dict[str, Any]) -> str:
        """
        Check publish_tf and frame_prefix before the run; return the frame prefix.

        :raises ValueError: one line naming the parameter.
        """
        self.publish_tf = check_publish_tf(values['publish_tf'])
        return resolve_frame_prefix(values['frame_prefix'], self.get_namespace())

    def _setup_frames(self, values: dict[str, Any], lift: float, prefix: str) -> None:
        """Read tf_rate and publish_clock; build the TF messages."""
        self.publish_clock = bool(values['publish_clock'])
        rate = float(values['tf_rate'])
        self._tf_period_ns = int(round(1e9 / rate)) if rate > 0 else 0
        self._last_tf_ns: int | None = None
        self.transforms = (TransformMessages(self.model, lift, prefix,
                                             links=self.publish_tf == 'all')
                           if self.publish_tf != 'none' else None)

    def _create_tf_publishers(self, latched: QoSProfile) -> None:
        """
        Create /tf and /tf_static, global names (frames prefixed), and latch the static frames.

        One RViz shows every robot of the domain; robot_state_publisher publishes there too.
        """
        self.pub_tf = self.pub_tf_static = None
        if self.transforms is None:
            return
        self.pub_tf = self.create_publisher(TFMessage, '/tf', 100)
        static = self.transforms.static()
        if static is not None:
            self.pub_tf_static = self.create_publisher(TFMessage, '/tf_static', latched)
            self.pub_tf_static.publish(static)

    def _publish_tf(self, obs: Observation, force: bool = False) -> None:
        if self.pub_tf is None:
            return
        ns, last = obs.ns, self._last_tf_ns
        if not (force or last is None or ns < last or ns - last >= self._tf_period_ns):
            return
        self._last_tf_ns = ns
        self.pub_tf.publish(self.transforms.fill(obs))

    def _count(self, topic: str, ns: int) -> None:
        entry = self.published.get(topic)
        if entry is None:
            self.published[topic] = [1, 1, ns, ns]
            return
        entry[0] += 1
        if ns != entry[3]:
            entry[1] += 1
            entry[3] = ns

    def _serve_requests(self) -> None:
        while True:
            try:
                kind, value, done, box = self._requests.get_nowait()
            except queue.Empty:
                return
            if kind == 'reset':
                self._reset()
                box['message'] = 'reset to t = 0 and the initial pose'
            elif kind == 'retime':
                self._retime(value)
            elif kind == 'pause':
                if value and not self.pacer.paused:
                    self.pacer.pause()
                    self._run_start = None
                    self.get_logger().info(f'paused at t = {self._obs.ns * 1e-9:.3f} s')
                elif not value and self.pacer.paused:
                    self.gate.shift_wall(self.pacer.resume(self._obs.ns))
                    self.get_logger().info('resumed')
                box['message'] = 'paused' if self.pacer.paused else 'running'
            done.set()

    def _reset(self, reason: str | None = None) -> None:
        self.plant.reset(self.initial_angles)
        self.stats['resets'] += 1
        self._new_record()
        self._references.clear()
        self._sent.clear()
        self._latest_reference = None
        self.gate.reset(time.monotonic(), 0, grace=max(1.0, self.settings.watchdog_timeout))
        self._waiting = self._waits()
        self._publish()
        self.pacer.note_published()
        self._anchor()
        self.get_logger().info(f'reset to t = 0{"" if reason is None else " (" + reason + ")"}')

    def _anchor(self) -> None:
        self.pacer.anchor(self._obs.ns)

    def _finish_run(self) -> None:
        # The last sample, with the command that answers it if it comes within one period.
        self.gate.wait_answer(self._obs.ns, min(self.settings.watchdog_timeout,
                                                2.0 / self.settings.publish_rate))
        currents, _ = self.gate.held(time.monotonic(), self._obs.ns)
        self._store(self._obs, currents)
        self.finished = True
        self.get_logger().info(f'duration {self.settings.duration:g} s reached')

    def _loop(self) -> None:
        s = self.settings
        pacer = self.pacer
        period_ns = s.period_ns
        duration_ns = ns_of_time(s.duration) if s.duration > 0 else None
        self._waiting = self._waits()
        self._publish()
        pacer.note_published()
        self._anchor()
        if self._waiting:
            self.get_logger().info(
                'waiting for ' + ' and '.join(
                    (['motor_currents'] if s.wait_for_commands else [])
                    + ([f'{s.wait_for_subscribers} subscriber(s) of joint_states']
                       if s.wait_for_subscribers else [])
                    + (['a subscriber of every state topic'] if s.wait_for_all_topics else []))
                + ' to start the clock')
        else:
            self.get_logger().info('clock running')
        while not self.stop_event.is_set():
            self._serve_requests()
            if pacer.paused:
                pacer.idle()
                continue
            if self._waiting:
                if not self._ready_to_run():
                    if pacer.republish_due():
                        self._publish()
                        pacer.note_published()
                    pacer.hold(self._obs.ns)
                    continue
                self._waiting = False
                # Once more, for the subscribers that have just matched (a recorder).
                self._publish()
                self._anchor()
                self._run_start = None
                self.get_logger().info('clock running')
            if self._run_start is None:
                # Wall time of the run counts from here (not while waiting or paused).
                self._run_start, self._run_wall0 = time.monotonic(), self._run_wall
            ns = self._obs.ns
            wake = pacer.wake(ns, self._interrupted)
            if wake.lag is not None:
                self.wake_error.add(wake.lag)
            if wake.reanchored:
                self.stats['overruns'] += 1
                self._warn('lag', f'{wake.lag * 1e3:.0f} ms behind real time at t = '
                           f'{ns * 1e-9:.3f} s: deadlines re-anchored')
            if not self._requests.empty():
                continue
            self._tick(ns)
            if self._run_start is not None:
                self._run_wall = self._run_wall0 + time.monotonic() - self._run_start
            if duration_ns is not None and self._obs.ns >= duration_ns - period_ns // 2:
                self._finish_run()
                self._run_wall = self._run_wall0 + time.monotonic() - self._run_start
                return

    def _interrupted(self) -> bool:
        # Ends a lockstep wait for the answer: the node stops, or a request is to be served.
        return self.stop_event.is_set() or not self._requests.empty()

    def _waits(self) -> bool:
        s = self.settings
        return s.wait_for_commands or s.wait_for_subscribers > 0 or s.wait_for_all_topics

    def _ready_to_run(self) -> bool:
        s = self.settings
        return ((self.gate.has_command or not s.wait_for_commands)
                and self.pub_joints.get_subscription_count() >= s.wait_for_subscribers
                and (not s.wait_for_all_topics or self._every_topic_recorded()))

    def _every_topic_recorded(self) -> bool:
        # Every state topic has a subscriber (the recorder's); odom one more per gait node
        # (a publisher of motor_currents), which reads it for its steering.
        gait_nodes = self.sub_commands.get_publisher_count()
        return all(p.get_subscription_count() > (gait_nodes if p is self.pub_odom else 0)
                   for p in self._state_publishers)

    def _integrator_failed(self, ns: int, failure: str) -> None:
        self.stats['integrator_failures'] += 1
        give_up = self.pacer.failed()
        self.get_logger().error(f'integrator failed stepping from t = {ns * 1e-9:.6f} s '
                                f'({failure}): reset to the initial state')
        self._reset('integrator failure')
        if not give_up:
            return
        self.stats['gave_up'] = True
        what = f'{self.pacer.failures_in_a_row} times in a row, each within ' \
            f'{FAILURE_WINDOW_NS * 1e-9:g} s of the start'
        if self.settings.duration > 0:
            self.get_logger().error(f'integrator failed {what}: ending the run')
            self.stop_event.set()
        else:
            self.get_logger().error(f'integrator failed {what}: paused in the initial state '
                                    '(the pause service resumes, reset starts again)')
            self.pacer.pause()
            self._run_start = None

    def _tick(self, ns: int) -> None:
        wall = time.monotonic()
        self._tick_once(ns, wall)
        spent = time.monotonic() - wall
        self.tick_time.add(spent)
        # The tick's cost, for the command grace.
        self.pacer.tick_cost(spent)

    def _tick_once(self, ns: int, wall: float) -> None:
        currents, event = self.gate.held(wall, ns)
        if event == 'tripped':
            self.get_logger().warning(
                f'no valid motor_currents for {self.settings.watchdog_timeout:g} s: currents '
                f'set to zero at t = {ns * 1e-9:.3f} s (watchdog)')
        elif event == 'recovered':
            self.get_logger().info(f'motor_currents resumed at t = {ns * 1e-9:.3f} s')
        answered = self.gate.answered_ns()
        if answered is not None and answered != ns and not self.gate.tripped:
            self.stats['late_commands'] += 1
        arrival = self.gate.arrival_wall
        self._store(self._obs, currents)
        self.plant.set_currents(currents)
        failure = advance(self.plant, self.settings.substeps)
        if failure is None:
            try:
                self._publish()
            except (ArithmeticError, ValueError) as exc:
                failure = f'{type(exc).__name__}: {exc}, observing the new state'
        if failure is not None:
            self._integrator_failed(ns, failure)
            return
        self.stats['ticks'] += 1
        self.pacer.stepped(self._obs.ns)
        sent = self._sent.get(self._obs.ns)
        if arrival > self._last_arrival and sent is not None:
            self.command_to_state.add(sent - arrival)
            self._last_arrival = arrival

    # -- shutdown -------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        """Report the run's timing and command figures (the metrics' ``sim_node`` section)."""
        s = self.settings
        simulated = self._obs.ns * 1e-9
        out = dict(self.stats)
        out.update({
            'finished': self.finished, 'simulated_s': simulated, 'run_wall_s': self._run_wall,
            'achieved_rtf': simulated / self._run_wall if self._run_wall > 0 else None,
            'publish_rate_hz': s.publish_rate, 'real_time_factor': s.real_time_factor,
            'commands_accepted': self.gate.accepted,
            'commands_rejected': dict(self.gate.counts), 'watchdog_trips': self.gate.trips,
            'warnings_suppressed': dict(self.throttle.suppressed),
            'wake_error_ms': self.wake_error.summary(1e3),
            'tick_ms': self.tick_time.summary(1e3),
            'round_trip_ms': self.round_trip.summary(1e3),
            'command_to_state_ms': self.command_to_state.summary(1e3),
            # What went out per topic: publications, distinct states (a state re-published
            # while waiting counts once), stamps of the first and last; the markers are
            # paced by wall time and carry no stamp of their own.
            'published': {topic: {'count': c, 'states': n, 'first_stamp_ns': first,
                                  'last_stamp_ns': last}
                          for topic, (c, n, first, last) in sorted(self.published.items())},
            'acked': self.acked,
        })
        return out

    def wait_for_acks(self, timeout: float = ACK_TIMEOUT) -> bool:
        """
        Wait until every reliable reader has acknowledged every sample (bounded).

        Exiting earlier would lose the last states of a reader that lags (the recorder).

        :param timeout: wall seconds in all.
        :return: whether all were acknowledged; :attr:`acked` keeps it for the report.
        """
        end = time.monotonic() + timeout
        late = []
        for pub in self._state_publishers + [self.pub_markers]:
            left = max(0.0, end - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(pub.topic_name)
        self.acked = not late
        if late:
            self.get_logger().warning(
                f'not every reader acknowledged the last samples of {", ".join(late)} within '
                f'{timeout:g} s: exiting anyway (a reader lags or is stopped)')
        return self.acked

    def write_files(self) -> None:
        """Write ``metrics_file`` and ``record_file`` (whichever are set)."""
        s = self.settings
        record = self.run_record()
        if s.record_file:
            save_record(record, s.record_file)
            self.get_logger().info(f'run record written to {s.record_file}')
        if s.metrics_file:
            metrics = compute_metrics(record) if self.samples > 1 else {
                'model': record.model, 'gait': record.gait, 'error': 'fewer than 2 samples'}
            metrics['sim_node'] = self.report()
            path = Path(s.metrics_file)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(metrics) + '\n')
            self.get_logger().info(f'metrics written to {s.metrics_file}')


TOPICS_HELP = """Topics (relative names move with a namespace or remapping; /names are global):
  publishes  joint_states, odom, foot_contacts, motor_power, energy (publish_rate), /clock
             (publish_clock), /tf and /tf_static (publish_tf, tf_rate; frames prefixed by
             frame_prefix), robot_markers (marker_rate), sim_info and robot_description
             (transient local), /diagnostics (diagnostic_msgs/DiagnosticArray, about 1 Hz)
  subscribes motor_currents, joint_references (only with metrics_file or record_file)
  services   reset (std_srvs/Trigger), pause (std_srvs/SetBool)"""


def help_text(prog: str = 'sim') -> str:
    """Return the usage of the ``sim`` executable (``sim --help``)."""
    defaults = node_defaults(config_path(DEFAULTS_FILE, 'quad_bg_sim'), NODE_NAME)
    return usage(prog, 'The bond-graph plant stepped in real time (or lockstep) behind ROS 2 '
                 'topics; the defaults are config/sim.yaml of quad_bg_sim.', SPECS, defaults,
                 TOPICS_HELP, NODE_NAME).replace('<package>', 'quad_bg_sim')


def main(argv: list[str] | None = None) -> int:
    """Run the simulator node until SIGINT/SIGTERM or the end of ``duration``."""
    if wants_help(argv):
        print(help_text(), end='')
        return 0
    sys.setswitchinterval(SWITCH_INTERVAL)
    init_ros('sim', argv, NODE_NAME, SPECS, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    pump = None
    spinner = None
    code = 0
    try:
        try:
            node = SimNode()
        except USER_ERRORS as exc:
            fail('sim', str(exc))
        # Deriving the equations leaves a large heap of sympy objects behind: a full garbage
        # collection then scans it for about 50 ms, a hiccup of 25 periods. Freeze what exists
        # now into the permanent generation, which the collector no longer scans.
        gc.collect()
        gc.freeze()
        stop = node.stop_event
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        spinner = ExecutorThread(node)
        pump = threading.Thread(target=node.pump.run, name='pump', daemon=True)
        pump.start()
        node.start()
        while not stop.wait(0.1):
            pass
        node.join(5.0)
        code = 1 if 'physics_error' in node.stats or node.stats.get('gave_up') else 0
        node.wait_for_acks()
        node.write_files()
        warn_accuracy(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None:
            node.stop_event.set()
            node.join(5.0)
            node.wait_for_acks()
            node.write_files()
            warn_accuracy(node)
    finally:
        if node is not None:
            node.pump.stop()
            if pump is not None:
                pump.join(1.0)
            node.log_suppressed()
        if spinner is not None:
            spinner.stop()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
