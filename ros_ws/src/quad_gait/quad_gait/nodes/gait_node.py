"""
Gait node: answers every ``joint_states`` with the motor currents of the gait's joint servo.

Executables: ``gait`` (the gait is the ``gait`` parameter) and ``trot``, ``pace``, ``bound``,
``amble``, ``walk`` (each its own gait). Node name ``gait``.

Topics (names relative, so namespaces and remapping work):

- subscribes ``joint_states`` (sensor_msgs/JointState): measured link angles and rates; the
  joint order of the answer is the order of its ``name`` field.
- publishes ``motor_currents`` (std_msgs/Float64MultiArray), one per state received: the
  servo's currents in A, ``layout.dim[i].label`` = joint name (size 1, stride 1), plus a last
  dimension labelled ``stamp=<sec>.<nanosec>`` (size 0) with the stamp of the state answered.
- publishes ``joint_references`` (sensor_msgs/JointState), one per state received, stamped
  like the state: the schedule's reference angle (``position``, rad) and rate (``velocity``,
  rad/s); ``effort`` empty.

- subscribes ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped with ``cmd_vel_stamped``):
  ``linear.x`` forward speed, m/s, and ``angular.z`` yaw rate, rad/s, for the steering
  (quad_gait/steering.py); until the first one arrives the gait is the thesis schedule, bit for
  bit. A command older than ``cmd_vel_timeout`` brings the robot to rest.
- subscribes ``odom`` (nav_msgs/Odometry): the body pose the steering's loops read, and
  ``sim_info`` (the link lengths and hips its envelope is derived from).
- publishes ``steering`` (std_msgs/Float64MultiArray, labelled like ``motor_currents``), at
  every command and step boundary once steering: ``vx_commanded``, ``wz_commanded`` (as
  received), ``vx_clamped``, ``wz_clamped`` (what the envelope lets through), ``vx_achieved``,
  ``wz_achieved`` (odometry over the last step), ``stride_left``, ``stride_right``,
  ``frequency``, ``heading_hold`` (0 or 1).
- publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, once a wall second; absolute,
  the ROS convention): ``gait: servo`` (WARN when answers hit the current limit) and
  ``gait: inputs`` (WARN when joint_states were refused or cmd_vel clamped or ignored), see
  quad_gait/diagnostics.py.

Parameters (``gait --help`` lists them): the placeholders of config/gait_node.yaml ('' and 0 =
the data files' value) are declared resolved, so ``ros2 param get``/``dump`` show the values the
node runs with and a dump restarts the same configuration. gait, natural_frequency,
damping_ratio, current_limit, heading_hold and cmd_vel_timeout change at run time (validated by
the set-parameters callback, which answers a refusal with a reason; gait_info is re-published);
the others are read-only. A new gait takes over through the standing pose, without a jump in the
references (quad_gait/steering.py: to rest over a step from the next boundary, the rest pose to
the new gait's over the next, then its first step); the command and the heading loop carry on.

The schedule is evaluated at the state's stamp minus ``start_delay``, so the gait follows the
simulation clock whatever the real-time factor. Stopping this node leaves the simulator safe:
its watchdog zeroes the currents when the commands stop.
"""

import gc
import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from quad_gait.config import config_path
from quad_gait.controller import GaitController, servo_builder
from quad_gait.diagnostics import gait_statuses, GaitSnapshot
from quad_gait.gaits import Gait, resolve_gait
from quad_gait.node_support import (check_runtime_value, declare_parameters, ExecutorThread,
                                    fail, init_ros, node_defaults, normalizer,
                                    ParameterSpec, PumpedCallbackGroup, TopicPump, usage,
                                    wants_help)
from quad_gait.protocol import (cdr_stamp_ns, labelled_array, labelled_layout_dims, stamp_ns,
                                yaw_of)
from quad_gait.servo import load_servo
from quad_gait.steering import HEADING_HOLD_MODES, no_slip_speed
from quad_gait.velocity_profile import load_profile, ProfilePlayer

DEFAULTS_FILE = 'gait_node.yaml'
NODE_NAME = 'gait'
# Seconds between two warnings about the same kind of bad joint_states.
WARN_PERIOD = 5.0

SPECS = (
    ParameterSpec('gait', 'string', 'gait name from quad_gait config/gaits.yaml; a change at '
                  'run time walks on through the standing pose (three steps)', runtime=True),
    ParameterSpec('model', 'string', "model id the simulator runs; '' = the gait's first model"),
    ParameterSpec('natural_frequency', 'double',
                  'servo closed-loop natural frequency, rad/s; 0 = servo.yaml', 0.0, 1e4,
                  runtime=True),
    ParameterSpec('damping_ratio', 'double', 'servo damping ratio; 0 = servo.yaml', 0.0, 100.0,
                  runtime=True),
    ParameterSpec('current_limit', 'double', 'command magnitude limit, A; 0 = servo.yaml',
                  0.0, 1e9, runtime=True),
    ParameterSpec('step_period', 'double', "duration of one step, s; 0 = the knot table's",
                  0.0, 100.0),
    ParameterSpec('start_delay', 'double',
                  'the schedule runs at (state stamp - start_delay), s', 0.0, 1e6),
    ParameterSpec('mirrored', 'bool', 'exchange left and right legs'),
    ParameterSpec('gait_file', 'string', "gaits YAML file; '' = the package's"),
    ParameterSpec('servo_file', 'string', "servo YAML file; '' = the package's"),
    ParameterSpec('heading_hold', 'mode',
                  "heading loop: 'auto' (on from the first command), 'on' or 'off'",
                  runtime=True),
    ParameterSpec('cmd_vel_timeout', 'double',
                  'a cmd_vel older than this (s, wall clock) brings the robot to rest; 0 = never',
                  0.0, 1e6, runtime=True),
    ParameterSpec('cmd_vel_stamped', 'bool', 'cmd_vel is geometry_msgs/TwistStamped'),
    ParameterSpec('cmd_vel_profile', 'string',
                  "velocity profile YAML played on the simulation clock; '' = cmd_vel"),
)
SERVO_GAINS = ('natural_frequency', 'damping_ratio', 'current_limit')
STEERING_LABELS = ('vx_commanded', 'wz_commanded', 'vx_clamped', 'wz_clamped', 'vx_achieved',
                   'wz_achieved', 'stride_left', 'stride_right', 'frequency', 'heading_hold')


class GaitNode(Node):
    """
    The gait node (see the module docstring).

    :param default_gait: the executable's gait (replaces the file's default).
    """

    def __init__(self, default_gait: str | None = None) -> None:
        super().__init__(NODE_NAME)
        defaults = node_defaults(config_path(DEFAULTS_FILE), NODE_NAME)
        if default_gait is not None:
            defaults['gait'] = default_gait
        resolved = {}
        p = declare_parameters(self, SPECS, defaults,
                               resolve=lambda values: _resolve(values, resolved))
        gait, model = resolved['gait'], p['model']
        build = servo_builder(model, p['servo_file'] or None, p['natural_frequency'],
                              p['damping_ratio'], p['current_limit'])
        period = p['step_period']
        self._p = p
        self.controller = GaitController(gait, build, period, p['start_delay'])
        self.model = model
        if p['heading_hold'] not in HEADING_HOLD_MODES:
            modes = ', '.join(HEADING_HOLD_MODES)
            raise ValueError(f'parameter heading_hold: expected one of {modes}, got '
                             f"{p['heading_hold']!r}")
        self.heading_mode = p['heading_hold']
        self.cmd_vel_timeout = p['cmd_vel_timeout']
        self._profile = (ProfilePlayer(load_profile(p['cmd_vel_profile']))
                         if p['cmd_vel_profile'] else None)
        # Written by the executor thread, read by the pump's: one reference each, swapped whole.
        self._pending: tuple[float, float] | None = None
        self._gait_request: tuple[Gait, float] | None = None     # a gait and its no-slip speed
        self._geometry: dict | None = None
        self._odom: list[tuple[int, bytes]] = []     # the latest odometry, serialized
        self._command_wall: float | None = None
        self._received = (math.nan, math.nan)
        self._resting = False
        self._boundary = None
        self._last_t = -math.inf
        self._last_warning: dict[str, float] = {}
        # Warnings held back by the throttle: since the last one logged, and in total.
        self._held_back: dict[str, int] = {}
        self.suppressed: dict[str, int] = {}
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                         reliability=ReliabilityPolicy.RELIABLE)
        self._currents = self.create_publisher(Float64MultiArray, 'motor_currents', 10)
        self._references = self.create_publisher(JointState, 'joint_references', 10)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # What a bag needs to know of this gait: its name, legs and servo settings (JSON).
        self._info = self.create_publisher(String, 'gait_info', latched)
        self._publish_info()
        self._steering_pub = self.create_publisher(Float64MultiArray, 'steering', 10)
        self.create_subscription(String, 'sim_info', self._on_sim_info, latched)
        if self._profile is None:
            kind = TwistStamped if p['cmd_vel_stamped'] else Twist
            self.create_subscription(kind, 'cmd_vel', self._on_cmd_vel, 10)
        # One state per publish tick (500-1000/s): a TopicPump serves it, not the executor;
        # odom first, so that a state's odometry is read before the state is answered; taken
        # serialized (a few us) and deserialized only for the state the steering reads.
        pumped = PumpedCallbackGroup()
        self.pump = TopicPump(self, [
            self.create_subscription(Odometry, 'odom', self._on_odom, qos, callback_group=pumped,
                                     raw=True),
            self.create_subscription(JointState, 'joint_states', self._on_state, qos,
                                     callback_group=pumped)])
        self._dims: list[MultiArrayDimension] = []
        self._refused: dict[tuple[str, ...], str] = {}
        self.answered = 0
        # For the diagnostics: answers at the current limit, and every warning by kind.
        self.saturated = 0
        self.problems: dict[str, int] = {}
        self._snapshot: GaitSnapshot | None = None
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self.publish_diagnostics)
        self.get_logger().info(
            f"gait '{gait.name}' on model '{model}', step period {period:g} s, start delay "
            f"{p['start_delay']:g} s; {gait.note}")
        for line in gait.describe().splitlines():
            self.get_logger().info(line)
        self.add_pre_set_parameters_callback(normalizer(SPECS))
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # -- runtime parameters and diagnostics (executor thread) ---------------------------------
    def publish_diagnostics(self) -> None:
        """Publish the statuses of quad_gait.diagnostics on ``/diagnostics``."""
        servo = self.controller.servo
        limit = servo.gains.current_limit if servo is not None else self._p['current_limit']
        now = GaitSnapshot(self.answered, self.saturated, limit, dict(self.problems))
        before, self._snapshot = self._snapshot, now
        hardware = self.get_fully_qualified_name()
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        for level, name, message, values in gait_statuses(hardware.lstrip('/'), now, before):
            msg.status.append(DiagnosticStatus(
                level=bytes([level]), name=name, message=message, hardware_id=hardware,
                values=[KeyValue(key=k, value=v) for k, v in values]))
        self._diagnostics.publish(msg)

    def _publish_info(self) -> None:
        p, gait = self._p, self.controller.gait
        self._info.publish(String(data=json.dumps({
            'gait': gait.name, 'gait_description': gait.describe(), 'mirrored': p['mirrored'],
            'step_period_s': p['step_period'],
            'start_delay_s': p['start_delay'], 'natural_frequency': p['natural_frequency'],
            'damping_ratio': p['damping_ratio'], 'current_limit': p['current_limit'],
            'heading_hold': self.heading_mode, 'cmd_vel_timeout_s': self.cmd_vel_timeout})))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Validate and apply runtime parameters (rclpy refuses the read-only ones)."""
        specs = {spec.name: spec for spec in SPECS}
        changes = {}
        for param in parameters:
            spec = specs.get(param.name)
            if spec is None:
                continue            # rclpy's own (use_sim_time, ...)
            value = param.value
            problem = check_runtime_value(spec, value)
            if problem is None and spec.kind == 'mode':
                value = 'on' if value is True else 'off' if value is False else value
                if value not in HEADING_HOLD_MODES:
                    problem = f'{spec.name}: expected one of {", ".join(HEADING_HOLD_MODES)}, ' \
                              f'got {param.value!r}'
            if problem is None and spec.name == 'gait':
                problem = self._gait_change_problem(value)
            if problem is None and spec.name in SERVO_GAINS and value == 0.0:
                problem = f'{spec.name}: 0 (= servo.yaml) is for start-up only: give the value'
            if problem:
                self.get_logger().warning(f'parameter set refused: {problem}')
                return SetParametersResult(successful=False, reason=problem)
            changes[spec.name] = value
        if not changes:
            return SetParametersResult(successful=True)
        p = dict(self._p, **changes)
        if any(name in SERVO_GAINS for name in changes):
            build = servo_builder(self.model, p['servo_file'] or None, p['natural_frequency'],
                                  p['damping_ratio'], p['current_limit'])
            c = self.controller
            # Swapped whole: the pump thread takes either servo, never half of one.
            servo = build(c.joints) if c.joints else None
            c._servo_for = build
            if servo is not None:
                c.servo = servo
        gait = self._resolved_gait(changes['gait']) if 'gait' in changes else None
        if gait is not None and gait.name != self.controller.gait.name:
            speed = no_slip_speed(gait, self.controller.joints,
                                  self._geometry['link_lengths'])
            self._gait_request = (gait, speed)      # the pump thread starts the change
        self.heading_mode = p['heading_hold']
        self.cmd_vel_timeout = p['cmd_vel_timeout']
        steering = self.controller.steering
        if 'heading_hold' in changes and steering is not None and self.heading_mode != 'auto':
            steering.hold_heading(self.heading_mode == 'on')
        self._p = p
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{k} = {v}' for k, v in sorted(changes.items())))
        self._publish_info()
        return SetParametersResult(successful=True)

    def _warn(self, kind: str, message: str) -> None:
        self.problems[kind] = self.problems.get(kind, 0) + 1
        now = self.get_clock().now().nanoseconds * 1e-9
        if now - self._last_warning.get(kind, -math.inf) >= WARN_PERIOD:
            self._last_warning[kind] = now
            held_back = self._held_back.pop(kind, 0)
            self.get_logger().warning(
                f'{message} ({held_back} more since the last)' if held_back else message)
        else:
            self._held_back[kind] = self._held_back.get(kind, 0) + 1
            self.suppressed[kind] = self.suppressed.get(kind, 0) + 1

    def log_suppressed(self) -> None:
        """Log the totals of the throttled warnings not logged, if any (at shutdown)."""
        if self.suppressed:
            self.get_logger().info('warnings not logged (throttled): ' + ', '.join(
                f'{n} {k}' for k, n in sorted(self.suppressed.items())))

    def _on_state(self, msg: JointState) -> None:
        c = self.controller
        names = tuple(msg.name)
        if names != c.joints:
            if names in self._refused:
                self._warn('joints', self._refused[names])
                return
            try:
                c.prepare(names)
            except ValueError as exc:
                # Remembered: building a servo reads the YAML files, too slow for every state.
                self._refused[names] = (f'joint_states: {exc} (model {self.model!r}; is the '
                                        'simulator running another model?): not answered')
                self._warn('joints', self._refused[names])
                return
            self._dims = labelled_layout_dims(names)
        n = len(names)
        if len(msg.position) != n or len(msg.velocity) != n:
            self._warn('length', f'joint_states: {n} names but {len(msg.position)} positions '
                       f'and {len(msg.velocity)} velocities: not answered')
            return
        theta = np.array(msg.position)
        omega = np.array(msg.velocity)
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(omega))):
            self._warn('finite', 'joint_states: a position or velocity is not finite: '
                       'not answered')
            return
        stamp = msg.header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        ns = stamp_ns(stamp)
        body = self._steer(t, ns)
        ref, rate, currents = c.command(t, theta, omega, body)
        if c.steering is not None and c.steering.next_boundary != self._boundary:
            self._boundary = c.steering.next_boundary
            self._publish_steering(ns)
        self._currents.publish(labelled_array(self._dims, currents, answers_ns=stamp_ns(stamp)))
        refs = JointState()
        refs.header.stamp = stamp
        refs.name = msg.name
        refs.position = ref.tolist()
        refs.velocity = rate.tolist()
        self._references.publish(refs)
        self.answered += 1
        limit = c.servo.gains.current_limit
        if currents.size and float(np.max(np.abs(currents))) >= limit * (1 - 1e-12):
            self.saturated += 1

    def _resolved_gait(self, name: str) -> Gait:
        p = self._p
        return resolve_gait(name, self.model, gait_file=p['gait_file'] or None,
                            mirrored=p['mirrored'])[0]

    def _gait_change_problem(self, name: str) -> str | None:
        """Return why the gait cannot change to ``name`` now, or None."""
        try:
            gait = self._resolved_gait(name)
        except ValueError as exc:
            return f'gait: {exc}'
        c = self.controller
        if gait.name == c.gait.name:
            return None
        if self._geometry is None or not c.joints:
            return ('gait: a change walks through the standing pose, which needs the '
                    'simulation running (sim_info and a joint_states): not yet')
        steering = c.steering
        if self._gait_request is not None or (steering is not None and steering.changing_gait):
            return 'gait: a change of gait is under way: set it again when it has ended'
        if gait.period != c.gait.period:
            return (f'gait: {name!r} has another step period ({gait.period:g} s, '
                    f'{c.gait.name!r} {c.gait.period:g} s)')
        try:
            no_slip_speed(gait, c.joints, self._geometry['link_lengths'])
        except KeyError as exc:
            return f'gait: sim_info has no link length for joint {exc}'
        return None

    # -- steering ---------------------------------------------------------------------------
    def _on_sim_info(self, msg: String) -> None:
        try:
            info = json.loads(msg.data)
            self._geometry = {'link_lengths': dict(info['link_lengths']),
                              'hips': {k: tuple(v) for k, v in info['hips'].items()}}
        except (ValueError, KeyError, TypeError, AttributeError):
            self._warn('sim_info', 'sim_info: no link_lengths and hips in it: no steering')

    def _on_odom(self, data: bytes) -> None:
        ns = cdr_stamp_ns(data)
        if ns is not None:
            self._odom = (self._odom + [(ns, data)])[-8:]

    def _pose(self, ns: int) -> tuple[float, float, float] | None:
        """Return the body pose of the latest odometry at or before the state ``ns``."""
        chosen = None
        for stamp, data in self._odom:
            if stamp <= ns:
                chosen = data
        if chosen is None:
            return None
        msg = deserialize_message(chosen, Odometry)
        pose = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                yaw_of(msg.pose.pose.orientation))
        return pose if all(map(math.isfinite, pose)) else None

    def _on_cmd_vel(self, msg) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        vx, wz = twist.linear.x, twist.angular.z
        for name, value in (('linear.x', vx), ('angular.z', wz)):
            if not math.isfinite(value):
                self._warn('cmd_vel', f'cmd_vel: {name} = {value!r} is not finite: ignored')
                return
        self._received = (vx, wz)
        self._pending = (vx, wz)
        self._command_wall = time.monotonic()

    def _attach(self) -> bool:
        c = self.controller
        if c.steering is not None:
            return True
        if self._geometry is None or not c.joints:
            return False
        lengths, hips = self._geometry['link_lengths'], self._geometry['hips']
        try:
            speed = no_slip_speed(c.gait, c.joints, lengths)
        except KeyError as exc:
            self._warn('sim_info', f'sim_info: no link length for joint {exc}: no steering')
            return False
        c.steer(speed, max((abs(h[1]) for h in hips.values()), default=0.0))
        c.steering.hold_heading(self.heading_mode == 'on')
        self.get_logger().info(f'steering: {c.steering.envelope.describe()}')
        return True

    def _steer(self, t: float, ns: int):
        """Apply what came in since the last state; return the body pose for the steering."""
        if t < self._last_t and self.controller.steering is not None:
            # The simulator was reset (its clock starts again): so does the steering, as it
            # would at start-up, and the profile plays again.
            self.controller.steering = None
            self._boundary = None
            if self._profile is not None:
                self._profile = ProfilePlayer(self._profile.segments)
            elif math.isfinite(self._received[0]):             # a command was received
                self._pending = self._received
        self._last_t = t
        command = self._pending
        if self._profile is not None:
            segment = self._profile.due(t)
            if segment is not None:
                command = self._received = (segment.vx, segment.wz)
        elif (command is None and self.cmd_vel_timeout > 0 and self._command_wall is not None
              and not self._resting
              and time.monotonic() - self._command_wall > self.cmd_vel_timeout):
            command, self._resting = (0.0, 0.0), True
            self._warn('timeout', f'cmd_vel: none for {self.cmd_vel_timeout:g} s: coming to rest')
        request = self._gait_request
        if request is not None and self._attach():
            self.controller.steering.change_gait(*request)
            self.controller.gait = request[0]
            # Cleared last: a set-parameters call in between sees the request or the change
            # under way, never neither.
            self._gait_request = None
            self.get_logger().info(f"gait: changing to '{request[0].name}' from the next step "
                                   'boundary, through the standing pose')
            self._publish_info()
        if command is not None and self._attach():
            self._pending = None
            if command != (0.0, 0.0) or self._profile is not None:
                self._resting = False
            steering = self.controller.steering
            if self.heading_mode == 'auto' and not steering.heading_hold:
                steering.hold_heading()
            clamped = steering.set_command(*command)
            if clamped:
                self._warn('clamped', 'cmd_vel: ' + '; '.join(clamped) + ': clamped')
            self._publish_steering(ns)
        elif command is not None and self._geometry is None:
            self._warn('no_info', 'cmd_vel: no sim_info yet (link lengths): held')
        elif self.heading_mode == 'on':
            self._attach()
        steering = self.controller.steering
        return self._pose(ns) if steering is not None and steering.active else None

    def _publish_steering(self, ns: int) -> None:
        steering = self.controller.steering
        if steering is None or not steering.active:
            return
        status = steering.status()
        values = [*self._received, *steering.command, status['vx_achieved'],
                  status['wz_achieved'], status['stride_left'], status['stride_right'],
                  status['frequency'], status['heading_hold']]
        self._steering_pub.publish(labelled_array(labelled_layout_dims(STEERING_LABELS),
                                                  np.array(values, dtype=float), ns))


def _resolve(values: dict, out: dict) -> dict:
    """
    Return the values the node runs with in place of the placeholders ('' and 0).

    The model ('' = the gait's first), the servo gains and limit (0 = servo.yaml's for the
    model), the step period (0 = the knot table's). ``out['gait']`` receives the gait.
    """
    servo_file = values['servo_file'] or None
    gait, model = resolve_gait(values['gait'], values['model'],
                               gait_file=values['gait_file'] or None, mirrored=values['mirrored'])
    # Check the servo data for this model now: a bad model id fails at start-up.
    gains = load_servo(model, _servo_joints(model, servo_file), servo_file).gains
    out['gait'] = gait
    final = {'model': model, 'step_period': values['step_period'] or float(gait.period)}
    for name in SERVO_GAINS:
        final[name] = values[name] or float(getattr(gains, name))
    return {k: v for k, v in final.items() if v != values[k]}


def _servo_joints(model: str, servo_file: str | None) -> tuple[str, ...]:
    # The joints servo.yaml lists for the model: enough to check the model's data at start-up.
    from quad_gait.config import load_yaml
    from quad_gait.servo import SERVO_FILE
    path = servo_file or config_path(SERVO_FILE)
    models = load_yaml(path).get('models', {})
    entry = models.get(model) if isinstance(models, dict) else None
    mus = entry.get('mu') if isinstance(entry, dict) else None
    if not isinstance(mus, dict) or not mus:
        known = ', '.join(map(str, models)) if isinstance(models, dict) else ''
        raise ValueError(f'{path}: no servo data for model {model!r} (known: {known})')
    return tuple(mus)


TOPICS_HELP = """Topics (relative names; a namespace or remapping moves them):
  subscribes joint_states, odom, sim_info, cmd_vel (geometry_msgs/Twist; TwistStamped with
             cmd_vel_stamped; none with cmd_vel_profile)
  publishes  motor_currents (one per joint_states), joint_references, steering, gait_info
             (transient local), /diagnostics (about 1 Hz of wall time)"""


def help_text(prog: str = 'gait', gait: str | None = None) -> str:
    """Return the usage of a gait executable (``gait --help``, ``trot --help``, ...)."""
    defaults = node_defaults(config_path(DEFAULTS_FILE), NODE_NAME)
    if gait is not None:
        defaults['gait'] = gait
    what = f"the gait '{gait}'" if gait is not None else 'the gait of parameter gait'
    return usage(prog, f'Answers every joint_states with the motor currents of {what}; the '
                 "defaults are config/gait_node.yaml of quad_gait ('' and 0 = the data files', "
                 'shown resolved by ros2 param get).', SPECS, defaults, TOPICS_HELP,
                 NODE_NAME).replace('<package>', 'quad_gait')


def main(argv: list[str] | None = None, gait: str | None = None, prog: str = 'gait') -> int:
    """Run the gait node (``gait`` fixes the executable's gait)."""
    if wants_help(argv):
        print(help_text(prog, gait), end='')
        return 0
    init_ros(prog, argv, NODE_NAME, SPECS)
    node = None
    spinner = None
    try:
        try:
            node = GaitNode(default_gait=gait)
        except ValueError as exc:
            fail(prog, str(exc))
        # Keep full garbage collections short: what exists now is never garbage.
        gc.collect()
        gc.freeze()
        # The executor serves the parameter services; the pump, in this thread, the states.
        spinner = ExecutorThread(node)
        node.pump.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if spinner is not None:
            spinner.stop()
        if node is not None:
            node.log_suppressed()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def trot_main() -> int:
    """Run executable ``trot``."""
    return main(gait='trot', prog='trot')


def pace_main() -> int:
    """Run executable ``pace``."""
    return main(gait='pace', prog='pace')


def bound_main() -> int:
    """Run executable ``bound``."""
    return main(gait='bound', prog='bound')


def amble_main() -> int:
    """Run executable ``amble``."""
    return main(gait='amble', prog='amble')


def walk_main() -> int:
    """Run executable ``walk``."""
    return main(gait='walk', prog='walk')


if __name__ == '__main__':
    sys.exit(main())
