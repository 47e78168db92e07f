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

The schedule is evaluated at the state's stamp minus ``start_delay``, so the gait follows the
simulation clock whatever the real-time factor. Stopping this node leaves the simulator safe:
its watchdog zeroes the currents when the commands stop.
"""

import gc
import json
import math
import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from quad_gait.config import config_path
from quad_gait.controller import GaitController, servo_builder
from quad_gait.gaits import resolve_gait
from quad_gait.node_support import (declare_parameters, ExecutorThread, fail, init_ros,
                                    node_defaults, ParameterSpec, PumpedCallbackGroup,
                                    TopicPump)
from quad_gait.protocol import labelled_array, labelled_layout_dims, stamp_ns
from quad_gait.servo import load_servo

DEFAULTS_FILE = 'gait_node.yaml'
NODE_NAME = 'gait'
# Seconds between two warnings about the same kind of bad joint_states.
WARN_PERIOD = 5.0

SPECS = (
    ParameterSpec('gait', 'string', 'gait name from quad_gait config/gaits.yaml'),
    ParameterSpec('model', 'string', "model id the simulator runs; '' = the gait's first model"),
    ParameterSpec('natural_frequency', 'double',
                  'servo closed-loop natural frequency, rad/s; 0 = servo.yaml', 0.0, 1e4),
    ParameterSpec('damping_ratio', 'double', 'servo damping ratio; 0 = servo.yaml', 0.0, 100.0),
    ParameterSpec('current_limit', 'double', 'command magnitude limit, A; 0 = servo.yaml',
                  0.0, 1e9),
    ParameterSpec('step_period', 'double', "duration of one step, s; 0 = the knot table's",
                  0.0, 100.0),
    ParameterSpec('start_delay', 'double',
                  'the schedule runs at (state stamp - start_delay), s', 0.0, 1e6),
    ParameterSpec('mirrored', 'bool', 'exchange left and right legs'),
    ParameterSpec('gait_file', 'string', "gaits YAML file; '' = the package's"),
    ParameterSpec('servo_file', 'string', "servo YAML file; '' = the package's"),
)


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
        p = declare_parameters(self, SPECS, defaults)
        gait, model = resolve_gait(p['gait'], p['model'], gait_file=p['gait_file'] or None,
                                   mirrored=p['mirrored'])
        build = servo_builder(model, p['servo_file'] or None, p['natural_frequency'],
                              p['damping_ratio'], p['current_limit'])
        # Check the servo data for this model now: a bad model id fails at start-up.
        load_servo(model, _servo_joints(model, p['servo_file'] or None), p['servo_file'] or None)
        period = p['step_period'] or gait.period
        self.controller = GaitController(gait, build, period, p['start_delay'])
        self.model = model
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
        self._info.publish(String(data=json.dumps({
            'gait': gait.name, 'gait_description': gait.describe(), 'mirrored': p['mirrored'],
            'step_period_s': period, 'start_delay_s': p['start_delay'],
            'natural_frequency': p['natural_frequency'], 'damping_ratio': p['damping_ratio'],
            'current_limit': p['current_limit']})))
        # One state per publish tick (500-1000/s): a TopicPump serves it, not the executor.
        self.pump = TopicPump(self, [self.create_subscription(
            JointState, 'joint_states', self._on_state, qos,
            callback_group=PumpedCallbackGroup())])
        self._dims: list[MultiArrayDimension] = []
        self._refused: dict[tuple[str, ...], str] = {}
        self.answered = 0
        self.get_logger().info(
            f"gait '{gait.name}' on model '{model}', step period {period:g} s, start delay "
            f"{p['start_delay']:g} s; {gait.note}")
        for line in gait.describe().splitlines():
            self.get_logger().info(line)

    def _warn(self, kind: str, message: str) -> None:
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
        ref, rate, currents = c.command(t, theta, omega)
        self._currents.publish(labelled_array(self._dims, currents, answers_ns=stamp_ns(stamp)))
        refs = JointState()
        refs.header.stamp = stamp
        refs.name = msg.name
        refs.position = ref.tolist()
        refs.velocity = rate.tolist()
        self._references.publish(refs)
        self.answered += 1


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


def main(argv: list[str] | None = None, gait: str | None = None, prog: str = 'gait') -> int:
    """Run the gait node (``gait`` fixes the executable's gait)."""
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
