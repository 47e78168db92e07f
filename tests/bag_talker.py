"""
The DDS peer of the bag tests (a talker, or with --listen a listener), and their helpers.

Run as a process (with the venv's python), it publishes ``joint_states``
(sensor_msgs/JointState) and ``odom`` (nav_msgs/Odometry) at a fixed rate with absolute
deadlines; message ``seq`` carries the sequence number in ``header.stamp.sec`` and
``header.frame_id`` and content that is a pure function of ``seq`` (see :func:`joint_state`
and :func:`odometry`), so a test can rebuild every message it should find in a bag. With
``--latched`` it first publishes one ``robot_description`` (std_msgs/String, transient
local). At the end (duration over, SIGINT or SIGTERM) it writes a JSON report: per topic the
number of messages sent and the wall time (ns) each was sent.
"""

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

REPO = pathlib.Path(__file__).resolve().parent.parent
PACKAGE_SRC = REPO / 'ros_ws' / 'src' / 'quad_msgs_tools'

try:
    import quad_msgs_tools  # noqa: F401  (installed and sourced)
except ImportError:  # a plain checkout: use the source tree
    sys.path.insert(0, str(PACKAGE_SRC))
    import quad_msgs_tools  # noqa: F401

JOINTS = [f'{leg}_{joint}' for leg in ('lf', 'rf', 'lh', 'rh') for joint in ('haa', 'hfe', 'kfe')]
ROBOT_DESCRIPTION = '<robot name="quad"><link name="base_link"/></robot>'
TOPICS = ('/joint_states', '/odom')


def joint_state(seq: int):
    """Return the JointState the talker sends as message ``seq``."""
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec = seq
    msg.header.frame_id = str(seq)
    msg.name = JOINTS
    msg.position = [seq * 1e-3 + i for i in range(len(JOINTS))]
    msg.velocity = [-seq * 1e-3 - i for i in range(len(JOINTS))]
    msg.effort = [float(seq % 97)] * len(JOINTS)
    return msg


def odometry(seq: int):
    """Return the Odometry the talker sends as message ``seq``."""
    from nav_msgs.msg import Odometry
    msg = Odometry()
    msg.header.stamp.sec = seq
    msg.header.frame_id = str(seq)
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = seq * 1e-3
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance = [float(seq % 7)] * 36
    msg.twist.twist.linear.x = 0.5
    msg.twist.covariance = [float(seq % 5)] * 36
    return msg


BUILDERS = {'/joint_states': joint_state, '/odom': odometry}


# -- helpers for the tests ------------------------------------------------------------------
def ros_env(domain: int) -> dict:
    """Return an environment for a DDS test process on its own domain, localhost only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    # Children import the same quad_msgs_tools as the test process.
    package_root = str(pathlib.Path(quad_msgs_tools.__file__).resolve().parent.parent)
    env['PYTHONPATH'] = os.pathsep.join(
        [package_root] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env


def tool(name: str, *args: str) -> list:
    """Return the command line of one of the bag tools (record, play, info, repair)."""
    return [sys.executable, '-m', f'quad_msgs_tools.cli.{name}', *map(str, args)]


def run_tool(name: str, *args: str, timeout: float = 60, env: dict | None = None):
    """Run a bag tool to completion; return the CompletedProcess (text output)."""
    return subprocess.run(tool(name, *args), capture_output=True, text=True, timeout=timeout,
                          env=env if env is not None else ros_env(69))


def talker_command(report: pathlib.Path, duration: float, rate: float = 500.0,
                   wait_subscribers: int = 0, latched: bool = False) -> list:
    """Return the command line that runs this file as the talker."""
    cmd = [sys.executable, str(pathlib.Path(__file__).resolve()), '--report', str(report),
           '--duration', str(duration), '--rate', str(rate),
           '--wait-subscribers', str(wait_subscribers)]
    return cmd + (['--latched'] if latched else [])


def wait_for_line(proc: subprocess.Popen, needle: str, timeout: float) -> list:
    """
    Read a process's stdout until a line contains ``needle``.

    :return: the lines read.
    :raises AssertionError: the process ended or the time ran out first.
    """
    import selectors
    lines = []
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    buf = ''
    while time.monotonic() < end:
        if not sel.select(timeout=max(0.0, end - time.monotonic())):
            break
        chunk = os.read(proc.stdout.fileno(), 65536).decode(errors='replace')
        if not chunk:
            break
        buf += chunk
        while '\n' in buf:
            line, buf = buf.split('\n', 1)
            lines.append(line)
            if needle in line:
                return lines
    raise AssertionError(f'no line with {needle!r} within {timeout} s; got {lines!r}')


def listener_command(report: pathlib.Path, expect: int, timeout: float) -> list:
    """Return the command line that runs this file as a raw listener of TOPICS."""
    return [sys.executable, str(pathlib.Path(__file__).resolve()), '--listen',
            '--report', str(report), '--expect', str(expect), '--duration', str(timeout)]


# -- the processes --------------------------------------------------------------------------
def listen(args) -> int:
    """
    Subscribe (serialized) to TOPICS and robot_description; report what arrived and when.

    The report lists ``[topic, DDS receive time ns, base64 CDR]`` in arrival order; /clock
    messages are listed too but do not count towards ``--expect``.
    """
    import base64

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    rclpy.init()
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append('SIGTERM'))
    node = rclpy.create_node('bag_listener')
    got = []
    counted = [0]

    def keep(topic):
        def on_message(data, info):
            got.append([topic, info['received_timestamp'],
                        base64.b64encode(data).decode()])
            if topic != '/clock':
                counted[0] += 1
        return on_message

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    subs = [node.create_subscription(JointState, 'joint_states', keep('/joint_states'), qos,
                                     raw=True),
            node.create_subscription(Odometry, 'odom', keep('/odom'), qos, raw=True),
            node.create_subscription(String, 'robot_description', keep('/robot_description'),
                                     latched, raw=True),
            node.create_subscription(Clock, '/clock', keep('/clock'),
                                     QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                                     raw=True)]
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # Spin continuously in its own thread; the main thread only watches for the end.
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print('listener: ready', flush=True)
    end = time.monotonic() + args.duration
    try:
        while not stop and time.monotonic() < end and counted[0] < args.expect:
            time.sleep(0.02)
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        pathlib.Path(args.report).write_text(json.dumps({'received': list(got)}))
        print(f'listener: got {counted[0]}', flush=True)
        del subs
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main() -> int:
    """Publish (or with --listen, receive) until done or signalled; write the report."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--report', required=True, help='JSON report path')
    parser.add_argument('--duration', type=float, default=3.0)
    parser.add_argument('--rate', type=float, default=500.0, help='messages/s per topic')
    parser.add_argument('--wait-subscribers', type=int, default=0,
                        help='wait for this many subscribers on each topic before sending')
    parser.add_argument('--latched', action='store_true',
                        help='publish one transient-local robot_description first')
    parser.add_argument('--listen', action='store_true', help='be the listener instead')
    parser.add_argument('--expect', type=int, default=0,
                        help='listener: stop after this many messages')
    args = parser.parse_args()
    if args.listen:
        return listen(args)

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    stop = []
    rclpy.init()
    # After rclpy.init, so these handlers replace rclpy's and the report still gets written.
    signal.signal(signal.SIGTERM, lambda *_: stop.append('SIGTERM'))
    signal.signal(signal.SIGINT, lambda *_: stop.append('SIGINT'))
    node = rclpy.create_node('bag_talker')
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {'/joint_states': node.create_publisher(JointState, 'joint_states', qos),
            '/odom': node.create_publisher(Odometry, 'odom', qos)}
    if args.latched:
        latched = node.create_publisher(String, 'robot_description', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        latched.publish(String(data=ROBOT_DESCRIPTION))
    sent = {t: [] for t in TOPICS}
    try:
        deadline = time.monotonic() + 30.0
        while args.wait_subscribers and not stop and any(
                p.get_subscription_count() < args.wait_subscribers for p in pubs.values()):
            if time.monotonic() > deadline:
                print('talker: no subscribers', flush=True)
                return 3
            time.sleep(0.01)
        # Matching is reported by the publisher first; give the reader side a moment too.
        time.sleep(0.2 if args.wait_subscribers else 0.0)
        print('talker: publishing', flush=True)
        t0 = time.monotonic()
        period = 1.0 / args.rate
        seq = 0
        while not stop and seq * period < args.duration:
            pause = t0 + seq * period - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            for topic in TOPICS:
                msg = BUILDERS[topic](seq)
                sent[topic].append(time.time_ns())
                pubs[topic].publish(msg)
            seq += 1
    finally:
        report = {'rate': args.rate, 'stopped_by': stop[0] if stop else 'duration',
                  'latched': args.latched,
                  'topics': {t: {'count': len(v), 'send_times_ns': v} for t, v in sent.items()}}
        pathlib.Path(args.report).write_text(json.dumps(report))
        print(f'talker: sent {", ".join(f"{t}={len(v)}" for t, v in sent.items())}',
              flush=True)
        # Let reliable delivery of the last samples finish before the writers go away.
        # (Bounded: a killed subscriber never acknowledges.)
        from rclpy.duration import Duration
        end = time.monotonic() + 2.0
        for pub in pubs.values():
            left = max(0.0, end - time.monotonic())
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
