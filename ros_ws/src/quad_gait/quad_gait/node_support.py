"""
What the project's nodes share: parameters, one-line start-up errors, a lean message pump.

Parameters are declared from a spec table with their defaults read from a ``config/*.yaml``
parameter file.

High-rate subscriptions (500-1000 messages/s) are not served by an rclpy executor: its Python
loop rebuilds a wait set and a task per callback, about 0.2-0.3 ms of CPU a message (measured
here), which at 1 kHz takes most of the GIL the physics thread needs. A :class:`TopicPump`
thread waits on those subscriptions only and takes every message that is ready, about 0.1 ms a
message including DDS; services and parameter services stay on an ordinary executor.

The simulator node (quad_bg_sim) uses this too: the dependency goes quad_bg_sim -> quad_gait.
"""

from contextlib import ExitStack
from dataclasses import dataclass
import pathlib
import sys
import threading
from typing import Any, Callable, Mapping, NoReturn, Sequence


from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import (InvalidHandle, InvalidParameterTypeException,
                              InvalidParameterValueException, ParameterException)
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription

from quad_gait.config import load_yaml
from quad_gait.params_files import check_params_files, value_problem

# s. After a wake in which a subscription's ``admit`` dropped messages, the pump pauses this long.
FLOOD_PAUSE = 1e-3

_TYPES = {
    'double': (Parameter.Type.DOUBLE, ParameterType.PARAMETER_DOUBLE),
    'string': (Parameter.Type.STRING, ParameterType.PARAMETER_STRING),
    'bool': (Parameter.Type.BOOL, ParameterType.PARAMETER_BOOL),
    'integer': (Parameter.Type.INTEGER, ParameterType.PARAMETER_INTEGER),
    'double_array': (Parameter.Type.DOUBLE_ARRAY, ParameterType.PARAMETER_DOUBLE_ARRAY),
    'string_array': (Parameter.Type.STRING_ARRAY, ParameterType.PARAMETER_STRING_ARRAY),
    # A word such as on/off/auto: YAML (and so `-p name:=off`) reads on and off as booleans.
    'mode': (Parameter.Type.STRING, ParameterType.PARAMETER_NOT_SET),
}


@dataclass(frozen=True)
class ParameterSpec:
    """
    One node parameter.

    :param name: parameter name.
    :param kind: ``double``, ``integer``, ``string``, ``bool``, ``double_array``,
        ``string_array`` or ``mode`` (a word; ``on``/``off`` given as YAML booleans count).
    :param description: what it is, with its unit.
    :param low: lowest value of a number (None: unbounded).
    :param high: highest value of a number (None: unbounded).
    :param runtime: may change while the node runs (its set-parameters callback applies it);
        otherwise the parameter is ``read_only`` and rclpy refuses a set.
    """

    name: str
    kind: str
    description: str
    low: float | None = None
    high: float | None = None
    runtime: bool = False

    def descriptor(self, read_only: bool | None = None) -> ParameterDescriptor:
        """
        Build the ParameterDescriptor rclpy enforces (type, description, range, read-only).

        :param read_only: None: the spec's (read-only unless ``runtime``).
        """
        d = ParameterDescriptor(name=self.name, type=_TYPES[self.kind][1],
                                description=self.description,
                                read_only=not self.runtime if read_only is None else read_only,
                                additional_constraints='' if self.runtime else
                                'fixed at start-up: set it with --ros-args -p or --params-file',
                                dynamic_typing=self.kind == 'mode')
        if self.kind == 'double' and (self.low is not None or self.high is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=-sys.float_info.max if self.low is None else float(self.low),
                to_value=sys.float_info.max if self.high is None else float(self.high),
                step=0.0)]
        if self.kind == 'integer' and (self.low is not None or self.high is not None):
            d.integer_range = [IntegerRange(
                from_value=-2**63 if self.low is None else int(self.low),
                to_value=2**63 - 1 if self.high is None else int(self.high), step=1)]
        return d


def node_defaults(path: str | pathlib.Path, node_name: str) -> dict[str, Any]:
    """
    Read the ``ros__parameters`` of ``node_name`` in a ROS 2 parameter file.

    :raises ValueError: the file is missing or has no such section.
    """
    data = load_yaml(path)
    section = data.get(node_name)
    if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
        raise ValueError(f'{path}: no {node_name}: ros__parameters: section')
    return dict(section['ros__parameters'])


def declare_parameters(node: Node, specs: Sequence[ParameterSpec],
                       defaults: Mapping[str, Any],
                       resolve: Callable[[dict[str, Any]], Mapping[str, Any]] | None = None
                       ) -> dict[str, Any]:
    """
    Declare every parameter of ``specs`` with its default from ``defaults``; return the values.

    Every parameter ends with a value (an empty list is declared with its array type: a
    GetParameters request naming it gets an answer), and the ones not ``runtime`` end
    ``read_only``. ``resolve`` may first replace placeholders (``0`` = the data file's value)
    by the values the node runs with, so that the parameters show those.

    :param resolve: values -> {name: value the node runs with} for the ones that differ.
    :raises ValueError: one line naming the parameter: a value of the wrong type, out of
        range, or a default missing from the file.
    """
    unknown = sorted(set(defaults) - {s.name for s in specs})
    if unknown:
        raise ValueError(f'parameter file: unknown parameter {unknown[0]!r}')
    values = {}
    for spec in specs:
        if spec.name not in defaults:
            raise ValueError(f'parameter file: no default for parameter {spec.name!r}')
        default = defaults[spec.name]
        if spec.kind == 'double' and isinstance(default, int) and not isinstance(default, bool):
            default = float(default)
        if spec.kind.endswith('_array') and not default:
            # rclpy types an empty list as a byte array: declare the type, the value below.
            default = _TYPES[spec.kind][0]
        try:
            # Writable until the values are final (resolve, empty lists): locked below.
            param = node.declare_parameter(spec.name, default, spec.descriptor(read_only=False))
        except InvalidParameterTypeException as exc:
            # rclpy's message: "Trying to set parameter 'x' to '5' of type 'INTEGER', ...".
            given = str(exc).split(' to ', 1)[-1].split(' expecting', 1)[0].rstrip(', ')
            hint = ' (write a decimal point, e.g. 500.0)' if spec.kind.startswith('double') \
                else ''
            raise ValueError(f'parameter {spec.name}: expected a {spec.kind.replace("_", " ")},'
                             f' got {given}{hint}') from None
        except InvalidParameterValueException as exc:
            raise ValueError(f'parameter {spec.name}: {_reason(spec.name, exc)}') from None
        except ParameterException as exc:
            raise ValueError(f'parameter {spec.name}: {exc}') from None
        value = param.value
        if spec.kind.endswith('_array'):
            value = list(value) if value is not None else []
        values[spec.name] = _mode(spec.name, value) if spec.kind == 'mode' else value
    final = dict(resolve(values)) if resolve is not None else {}
    by_name = {s.name: s for s in specs}
    for spec in specs:
        if spec.kind == 'mode' and node.get_parameter(spec.name).value != values[spec.name]:
            final.setdefault(spec.name, values[spec.name])      # on/off read as booleans
    for spec in specs:
        if spec.kind.endswith('_array') and not values[spec.name]:
            final.setdefault(spec.name, [])
    for name, value in final.items():
        spec = by_name[name]
        result = node.set_parameters([Parameter(name, _TYPES[spec.kind][0], value)])[0]
        if not result.successful:
            raise ValueError(f'parameter {name}: {result.reason}')
        values[name] = value
    for spec in specs:
        if not spec.runtime:
            node.set_descriptor(spec.name, spec.descriptor())
    return values


def _reason(name: str, exc: Exception) -> str:
    # rclpy's "Invalid parameter value (...) for parameter. Reason: Parameter x ...: value".
    return str(exc).split('Reason: ', 1)[-1].rsplit(':', 1)[0].replace(f'Parameter {name} ', '')


def normalizer(specs: Sequence[ParameterSpec]) -> Callable[[list], list]:
    """
    Return a pre-set-parameters callback that gives a set the parameters' own types.

    ``ros2 param set /sim current_limit 5`` sends an integer: it becomes the double 5.0 (rclpy
    would refuse it for the type); a ``mode`` given as a YAML boolean (``off``) becomes the word.
    """
    kinds = {spec.name: spec.kind for spec in specs}

    def normalize(parameters: list) -> list:
        out = []
        for param in parameters:
            kind, value = kinds.get(param.name), param.value
            if kind == 'double' and isinstance(value, int) and not isinstance(value, bool):
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(value))
            elif kind == 'mode' and isinstance(value, bool):
                param = Parameter(param.name, Parameter.Type.STRING, _mode(param.name, value))
            out.append(param)
        return out
    return normalize


def check_runtime_value(spec: ParameterSpec, value: Any) -> str | None:
    """Return why ``value`` cannot be set at run time for ``spec`` (type, range), or None."""
    if not spec.runtime:
        return f'{spec.name} is fixed at start-up (read-only): restart the node with ' \
               f'--ros-args -p {spec.name}:=VALUE'
    problem = value_problem(spec, value)
    return f'{spec.name}: {problem}' if problem else None


def usage(prog: str, summary: str, specs: Sequence[ParameterSpec], defaults: Mapping[str, Any],
          topics: str, node_name: str) -> str:
    """
    Return the ``--help`` text of a node executable: parameters, topics, how to set them.

    :param summary: what the node does, one paragraph.
    :param topics: the topics and services, one per line.
    """
    lines = [f'usage: {prog} [--help] [--ros-args [-p NAME:=VALUE]... '
             '[--params-file FILE]... [-r FROM:=TO]...]', '', summary, '',
             f'Parameters of node {node_name!r} (default; * = can change at run time with '
             f'ros2 param set /{node_name} NAME VALUE):']
    for spec in specs:
        default = defaults.get(spec.name)
        rng = ''
        if spec.low is not None or spec.high is not None:
            rng = f' [{"-inf" if spec.low is None else f"{spec.low:g}"}, ' \
                  f'{"inf" if spec.high is None else f"{spec.high:g}"}]'
        kind = spec.kind.replace('_', ' ')
        shown = ('true' if default else 'false') if isinstance(default, bool) else \
            repr(default)
        lines.append(f'  {spec.name}{" *" if spec.runtime else ""} ({kind}{rng}, default '
                     f'{shown})')
        lines.append(f'      {spec.description}')
    lines += ['', topics.rstrip(), '',
              'Examples:',
              f'  ros2 run <package> {prog} --ros-args -p NAME:=VALUE',
              f'  ros2 run <package> {prog} --ros-args --params-file {node_name}.yaml',
              f'  ros2 param dump /{node_name} > {node_name}.yaml   (a file that starts the '
              'same configuration)']
    return '\n'.join(lines) + '\n'


def wants_help(argv: Sequence[str] | None) -> bool:
    """Whether ``--help`` or ``-h`` comes before ``--ros-args`` in the arguments."""
    args = list(sys.argv if argv is None else argv)[1:]
    if '--ros-args' in args:
        args = args[:args.index('--ros-args')]
    return '--help' in args or '-h' in args


def _mode(name: str, value: Any) -> str:
    # on/off arrive as booleans from YAML; any other word as itself.
    if isinstance(value, bool):
        return 'on' if value else 'off'
    if not isinstance(value, str):
        raise ValueError(f'parameter {name}: expected a word, got {value!r}')
    return value


class ExecutorThread:
    """
    A single-threaded executor spinning continuously in a thread of its own.

    It serves what is not high-rate (services, parameter requests); :meth:`stop` ends it
    before the node is destroyed, since a thread still inside rcl at interpreter exit aborts the
    process.
    """

    def __init__(self, node: Node) -> None:
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self._thread = threading.Thread(target=self._spin, name='executor', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except (ExternalShutdownException, ShutdownException):
            pass

    def stop(self) -> None:
        """Shut the executor down and wait (briefly) for its thread."""
        self.executor.shutdown(timeout_sec=1.0)
        self._thread.join(1.0)


def fail(prog: str, message: str, code: int = 2) -> NoReturn:
    """Print ``prog: error: message`` on stderr and exit (a start-up error, no traceback)."""
    print(f'{prog}: error: {message}', file=sys.stderr, flush=True)
    raise SystemExit(code)


def init_ros(prog: str, argv: Sequence[str] | None, node_name: str,
             specs: Sequence[ParameterSpec], **options: Any) -> None:
    """
    Check the ``--params-file`` files of ``argv`` for the node, then ``rclpy.init``.

    A bad file (missing, not YAML, not a parameter file, a value of the wrong type or out of
    range, an unknown name in the node's own section) is one ``prog: error:`` line and exit 2;
    an unknown name in a wildcard section, a ``prog: warning:`` line (see
    quad_gait.params_files). What rcl still refuses is one line too.

    :param options: passed to ``rclpy.init`` (``signal_handler_options``).
    """
    args = list(sys.argv if argv is None else argv)
    try:
        for warning in check_params_files(args, node_name, specs):
            print(f'{prog}: warning: {warning}', file=sys.stderr, flush=True)
    except ValueError as exc:
        fail(prog, str(exc))
    try:
        rclpy.init(args=argv, **options)
    except _rclpy.RCLError as exc:
        # rcl's message: "failed to initialize rcl: <reason>, at <file>:<line>, ...".
        reason = str(exc).split(', at /', 1)[0].replace('\n', ' ').strip()
        fail(prog, f'cannot start ROS: {reason}')


class PumpedCallbackGroup(CallbackGroup):
    """
    Callback group that no executor runs: its subscriptions are served by a TopicPump.

    Executors build their wait sets from the entities whose group ``can_execute``; this group
    never can, so the node's executor leaves these subscriptions alone.
    """

    def can_execute(self, entity) -> bool:
        """Refuse every entity (a TopicPump takes their messages)."""
        return False

    def beginning_execution(self, entity) -> bool:
        """Refuse every entity (a TopicPump takes their messages)."""
        return False

    def ending_execution(self, entity) -> None:
        """Do nothing: no executor runs these entities."""


class TopicPump:
    """
    Wait on a few subscriptions and call their callbacks with every message ready.

    Create the subscriptions with ``callback_group=PumpedCallbackGroup()``. :meth:`run` loops
    until :meth:`stop` or the context shuts down; call it in a thread of its own (or the main
    thread), while an executor spins the node's other entities.

    A subscription with an ``admit`` function is taken serialized and asks it before each
    message: only an admitted one is deserialized and handed to the callback, the others are
    dropped unread (counted in :attr:`dropped`). Taking a message serialized costs about a
    fifth of taking it as a Python message, and after dropping some the pump pauses for
    :data:`FLOOD_PAUSE` instead of waking for every message, so a flood costs little.

    :param node: the node owning the subscriptions.
    :param subscriptions: the subscriptions to serve.
    :param period: seconds between two checks for stop or shutdown when nothing arrives.
    :param admit: subscription -> function of no argument, whether to read its next message.
    """

    def __init__(self, node: Node, subscriptions: Sequence[Subscription],
                 period: float = 0.05,
                 admit: Mapping[Subscription, Callable[[], bool]] | None = None) -> None:
        self._node = node
        self._subscriptions = tuple(subscriptions)
        self._admit = tuple((admit or {}).get(sub) for sub in self._subscriptions)
        self._timeout_ns = int(period * 1e9)
        self._stop = threading.Event()
        self.taken = 0
        self.dropped = 0

    def stop(self) -> None:
        """Make :meth:`run` return within one period."""
        self._stop.set()

    def run(self) -> None:
        """Serve the subscriptions until stopped or the context shuts down."""
        context = self._node.context
        wait_set = _rclpy.WaitSet(len(self._subscriptions), 0, 0, 0, 0, 0, context.handle)
        while not self._stop.is_set() and context.ok():
            try:
                self._serve(wait_set, context)
            except (InvalidHandle, _rclpy.RCLError):
                # The node or the context went away while waiting: that is a shutdown.
                if self._stop.is_set() or not context.ok():
                    return
                raise

    def _serve(self, wait_set, context) -> None:
        subs = self._subscriptions
        flooded = False
        with ExitStack() as stack:
            for sub in subs:
                stack.enter_context(sub.handle)
            stack.enter_context(context.handle)
            wait_set.clear_entities()
            for sub in subs:
                wait_set.add_subscription(sub.handle)
            wait_set.wait(self._timeout_ns)
            ready = wait_set.get_ready_entities('subscription')
            for sub, admit in zip(subs, self._admit):
                if sub.handle.pointer not in ready:
                    continue
                while True:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw or admit is not None)
                    if taken is None:
                        break
                    self.taken += 1
                    if admit is None:
                        sub.callback(taken[0])
                    elif admit():
                        sub.callback(taken[0] if sub.raw else
                                     deserialize_message(taken[0], sub.msg_type))
                    else:
                        self.dropped += 1
                        flooded = True
        if flooded:
            # Let the flood pile up in the subscription's history (kept or discarded by DDS,
            # without the GIL) rather than waking for every message of it.
            self._stop.wait(FLOOD_PAUSE)
