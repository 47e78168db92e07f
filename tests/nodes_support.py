"""
Helpers of the node-graph tests: start the nodes as processes, and a probe node in the test.

The nodes run as real processes on a private DDS domain (localhost only). By default they are
the installed executables (``ros_ws/install/<pkg>/lib/<pkg>/<exe>``, what ``make build``
produces); with ``QUAD_NODES_FROM_SOURCE=1`` they run from the source tree
(``python -m quad_bg_sim.nodes.sim_node``), for iterating without a build.
"""

import contextlib
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time
from typing import Iterable, Sequence

REPO = pathlib.Path(__file__).resolve().parent.parent
SRC = REPO / 'ros_ws' / 'src'
INSTALL = REPO / 'ros_ws' / 'install'
FROM_SOURCE = os.environ.get('QUAD_NODES_FROM_SOURCE') == '1'
PACKAGES = ('quad_bg_sim', 'quad_gait', 'quad_msgs_tools')
MODULES = {('quad_bg_sim', 'sim'): 'quad_bg_sim.nodes.sim_node',
           ('quad_bg_sim', 'bringup'): 'quad_bg_sim.cli.bringup',
           ('quad_bg_sim', 'simulate'): 'quad_bg_sim.cli.simulate',
           ('quad_bg_sim', 'sweep'): 'quad_bg_sim.cli.sweep',
           ('quad_bg_sim', 'optimise'): 'quad_bg_sim.cli.optimise'}
for _gait in ('gait', 'trot', 'pace', 'bound', 'amble', 'walk'):
    MODULES[('quad_gait', _gait)] = 'quad_gait.nodes.gait_node'


def _python_paths() -> list[str]:
    if FROM_SOURCE:
        return [str(SRC / p) for p in PACKAGES]
    return [str(p) for p in sorted(INSTALL.glob('*/lib/python3*/site-packages'))]


def _prefixes() -> list[str]:
    return [] if FROM_SOURCE else [str(INSTALL / p) for p in PACKAGES if (INSTALL / p).is_dir()]


def _prepend(paths: list[str], value: str) -> str:
    return os.pathsep.join(paths + [p for p in value.split(os.pathsep) if p and p not in paths])


# The test process imports what the child processes run, and finds the same data files.
for _path in reversed(_python_paths()):
    if _path not in sys.path:
        sys.path.insert(0, _path)
os.environ['AMENT_PREFIX_PATH'] = _prepend(_prefixes(), os.environ.get('AMENT_PREFIX_PATH', ''))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def ros_env(domain: int) -> dict:
    """Return the environment of a node process on its own domain, localhost only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env['PYTHONPATH'] = _prepend(_python_paths(), env.get('PYTHONPATH', ''))
    env['AMENT_PREFIX_PATH'] = _prepend(_prefixes(), env.get('AMENT_PREFIX_PATH', ''))
    return env


def executable(package: str, name: str) -> list[str]:
    """
    Return the command that runs one of the project's executables.

    :raises AssertionError: not installed (run ``make build``), unless run from source.
    """
    if FROM_SOURCE:
        module = MODULES[(package, name)]
        if module == 'quad_gait.nodes.gait_node' and name != 'gait':
            return [sys.executable, '-c', f'import sys; from {module} import {name}_main; '
                    f'sys.argv[0] = {name!r}; sys.exit({name}_main())']
        return [sys.executable, '-m', module]
    path = INSTALL / package / 'lib' / package / name
    assert path.is_file(), f'{path} is not installed: run make build (or QUAD_NODES_FROM_SOURCE=1)'
    return [str(path)]


def params(**values) -> list[str]:
    """Return ``--ros-args -p name:=value ...`` for the given parameters."""
    out = ['--ros-args']
    for name, value in values.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, float):
            value = repr(value)
        elif isinstance(value, (list, tuple)):
            value = '[' + ', '.join(repr(v) for v in value) + ']'
        out += ['-p', f'{name}:={value}']
    return out


class NodeProcess:
    """
    One node process; its stdout and stderr go to a log file.

    :param argv: the command.
    :param domain: its DDS domain.
    :param log: the log file.
    """

    def __init__(self, argv: Sequence[str], domain: int, log: pathlib.Path) -> None:
        self.argv = list(argv)
        self.log = log
        self._stream = open(log, 'w')
        self.process = subprocess.Popen(self.argv, env=ros_env(domain), stdout=self._stream,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def text(self) -> str:
        """Return what the process has logged so far."""
        self._stream.flush()
        return self.log.read_text(errors='replace')

    def wait_for_log(self, needle: str, timeout: float) -> None:
        """Wait until the log contains ``needle``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if needle in self.text():
                return
            assert self.process.poll() is None, f'{self.argv[0]} exited:\n{self.text()}'
            time.sleep(0.05)
        raise AssertionError(f'no {needle!r} in the log of {self.argv} within {timeout} s:\n'
                             + self.text()[-3000:])

    def kill(self) -> None:
        """Kill it at once (SIGKILL), as a crash would."""
        self.process.kill()
        self.process.wait(10)

    def stop(self, timeout: float = 10.0) -> int:
        """Stop it with SIGINT (SIGKILL after ``timeout``); return the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        self._stream.close()
        return self.process.returncode


@contextlib.contextmanager
def processes(*procs: NodeProcess):
    """Stop the processes on leaving the block, whatever happened in it."""
    try:
        yield procs
    finally:
        for p in procs:
            p.stop()


class Probe:
    """
    A node inside the test process: records messages with their wall arrival times.

    :param domain: the DDS domain.
    :param topics: topic name -> message class, recorded into :attr:`received`.
    :param latched: topics subscribed transient-local (``robot_description``).
    """

    def __init__(self, domain: int, topics: dict, latched: Iterable[str] = ()) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from quad_gait.node_support import PumpedCallbackGroup, TopicPump

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('probe', context=self.context,
                                      start_parameter_services=False)
        self.received: dict[str, list] = {name: [] for name in topics}
        self._lock = threading.Lock()
        group = PumpedCallbackGroup()
        subs = []
        latched = set(latched)
        for name, cls in topics.items():
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            if name in latched:
                qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            subs.append(self.node.create_subscription(cls, name, self._recorder(name), qos,
                                                      callback_group=group))
        self.pump = TopicPump(self.node, subs, period=0.02)
        self._thread = threading.Thread(target=self.pump.run, daemon=True)
        self._thread.start()
        self.publishers = {}

    def _recorder(self, name: str):
        box = self.received[name]

        def record(msg) -> None:
            box.append((time.monotonic(), msg))
        return record

    def clear(self) -> None:
        """Forget what was received."""
        for box in self.received.values():
            box.clear()

    def wait_for(self, topic: str, count: int = 1, timeout: float = 30.0) -> None:
        """Wait until ``count`` messages of ``topic`` have arrived."""
        end = time.monotonic() + timeout
        while len(self.received[topic]) < count:
            assert time.monotonic() < end, f'{len(self.received[topic])} of {count} {topic}' \
                f' messages within {timeout} s'
            time.sleep(0.01)

    def publisher(self, topic: str, cls):
        """Return a publisher of ``topic`` (created once)."""
        if topic not in self.publishers:
            self.publishers[topic] = self.node.create_publisher(cls, topic, 10)
        return self.publishers[topic]

    def call(self, service: str, cls, request, timeout: float = 10.0):
        """Call a service and return its response."""
        from rclpy.executors import SingleThreadedExecutor
        client = self.node.create_client(cls, service)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f'no {service} service'
            future = client.call_async(request)
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(self.node)
            executor.spin_until_future_complete(future, timeout_sec=timeout)
            executor.remove_node(self.node)
            executor.shutdown()
            assert future.done(), f'{service}: no response within {timeout} s'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        """Stop the pump and shut the probe's context down."""
        self.pump.stop()
        self._thread.join(2.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def wait_until(predicate, timeout: float, what: str) -> None:
    """Poll ``predicate`` until it is true."""
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, f'{what}: not within {timeout} s'
        time.sleep(0.01)


# -- bags and process trees (the recording tests) --------------------------------------------
STATE_TOPICS = ('/clock', '/joint_states', '/odom', '/foot_contacts', '/motor_power', '/energy')


def bag_state_stamps(bag: pathlib.Path) -> dict[str, list[int]]:
    """
    Read the stamps (ns) of the simulator's state topics from a bag, with rosbags.

    :return: per state topic in the bag, the stamps in log-time order (repeats kept).
    """
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores

    typestore = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[int]] = {}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in STATE_TOPICS]
        for connection, _, raw in reader.messages(connections=connections):
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == '/clock':
                stamp = msg.clock
            elif hasattr(msg, 'header'):
                stamp = msg.header.stamp
            else:
                label = msg.layout.dim[-1].label
                assert label.startswith('stamp='), (connection.topic, label)
                sec, _, nsec = label[len('stamp='):].partition('.')
                out.setdefault(connection.topic, []).append(int(sec) * 10**9 + int(nsec))
                continue
            out.setdefault(connection.topic, []).append(stamp.sec * 10**9 + stamp.nanosec)
    return out


def mcap_message_counts(bag: pathlib.Path) -> dict[str, int]:
    """Count the messages per topic of a bag's MCAP files, with the mcap package's reader."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as f:
            for _, channel, _ in make_reader(f).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def child_pids(pid: int) -> dict[str, int]:
    """
    Return the direct children of a process, by the name of the program they run.

    A Python entry point counts by its script's name (``sim``, ``trot``, ``record``).
    """
    out = {}
    for stat in pathlib.Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) != pid:
                continue
            argv = (stat.parent / 'cmdline').read_bytes().split(b'\0')
        except (OSError, IndexError, ValueError):
            continue
        words = [pathlib.Path(a.decode()).name for a in argv if a]
        name = words[1] if len(words) > 1 and words[0].startswith('python') else words[0]
        out[name] = int(stat.parent.name)
    return out
