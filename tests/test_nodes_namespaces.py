"""
Two robots on one DDS domain (86), each simulator and gait node under its own namespace.

``__ns:=/robot1`` and ``/robot2``: every topic and service but ``/clock``, ``/tf`` and
``/tf_static`` lives under the namespace; the TF frames and the URDF's links carry the
namespace's prefix; only the simulator with ``publish_clock`` (robot1's) publishes ``/clock``.
The two robots run different models (biped_single, biped), so a message that crossed over
would show. Each gait node drives its own robot (the simulators hold their clocks until their
first command arrives); resetting robot1 leaves robot2 running; a recorder under /robot1
given relative topic names records robot1's topics.
"""

import pathlib
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (  # noqa: E402,I100
    executable, mcap_message_counts, NodeProcess, params, Probe, processes, wait_until)

from nav_msgs.msg import Odometry  # noqa: E402,I100
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from quad_bg_sim.models import build_model  # noqa: E402
from quad_gait.protocol import stamp_ns  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.slow]

ROBOTS = {'robot1': 'biped_single', 'robot2': 'biped'}


def node(tmp_path, domain, package, exe, namespace, **values):
    argv = executable(package, exe) + params(**values) + ['-r', f'__ns:=/{namespace}']
    return NodeProcess(argv, domain, tmp_path / f'{exe}_{namespace}.log')


def test_two_namespaced_robots_do_not_cross_talk(tmp_path):
    domain = 86
    procs = []
    for i, (robot, model) in enumerate(ROBOTS.items()):
        # Half real time: four nodes share the machine's cores.
        procs.append(node(tmp_path, domain, 'quad_bg_sim', 'sim', robot, model=model,
                          real_time_factor=0.5, publish_clock=i == 0))
        procs.append(node(tmp_path, domain, 'quad_gait', 'walk', robot, model=model))
    # robot1's recorder, given relative names: it records robot1's topics, and /clock.
    bag = tmp_path / 'robot1_bag'
    procs.append(NodeProcess(executable('quad_msgs_tools', 'record') + [
        '--topics', 'joint_states', 'odom', '/clock', '-o', str(bag), '--ros-args', '-r',
        '__ns:=/robot1'], domain, tmp_path / 'record.log'))
    topics = {'/clock': Clock, '/tf': TFMessage}
    for robot in ROBOTS:
        topics.update({f'/{robot}/joint_states': JointState, f'/{robot}/odom': Odometry,
                       f'/{robot}/robot_description': String})
    with processes(*procs):
        for sim in procs[:4:2]:
            sim.wait_for_log('clock running', 120)
        probe = Probe(domain, topics, latched=[f'/{r}/robot_description' for r in ROBOTS])
        try:
            for robot in ROBOTS:
                probe.wait_for(f'/{robot}/odom', 50, 30)
            probe.wait_for('/clock', 50, 30)
            wait_until(lambda: all(probe.received[f'/{r}/robot_description'] for r in ROBOTS),
                       20, 'both robot_descriptions')
            names = dict(probe.node.get_topic_names_and_types())
            services = dict(probe.node.get_service_names_and_types())
            clock_publishers = probe.node.count_publishers('/clock')
            tf_publishers = probe.node.count_publishers('/tf')
            before = {r: stamp_ns(probe.received[f'/{r}/odom'][-1][1].header.stamp)
                      for r in ROBOTS}
            response = probe.call('/robot1/reset', Trigger, Trigger.Request())
            assert response.success
            reset_at = time.monotonic()
            time.sleep(1.5)
            got = {k: list(v) for k, v in probe.received.items()}
        finally:
            probe.close()

    counts = mcap_message_counts(bag)
    assert set(counts) == {'/robot1/joint_states', '/robot1/odom', '/clock'}, counts
    assert min(counts.values()) > 0

    # Topics and services under the namespaces; /clock and /tf global; nothing at the root.
    for robot in ROBOTS:
        for topic in ('joint_states', 'odom', 'motor_currents', 'robot_description',
                      'sim_info', 'robot_markers'):
            assert f'/{robot}/{topic}' in names, (robot, topic)
        for service in ('reset', 'pause'):
            assert f'/{robot}/{service}' in services
        assert f'/{robot}/clock' not in names
    assert not {'/joint_states', '/odom', '/motor_currents'} & set(names)
    assert not {'/reset', '/pause'} & set(services)
    assert names['/clock'] == ['rosgraph_msgs/msg/Clock']
    assert names['/tf'] == ['tf2_msgs/msg/TFMessage']
    assert clock_publishers == 1 and tf_publishers == 2

    for robot, model_id in ROBOTS.items():
        model = build_model(model_id)
        # Each robot's states are its own simulator's: its model's joints, its frames.
        states = got[f'/{robot}/joint_states']
        assert {tuple(m.name) for _, m in states} == {model.joints}
        odom = [m for _, m in got[f'/{robot}/odom']]
        assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {
            (f'{robot}/odom', f'{robot}/base_link')}
        urdf = ET.fromstring(got[f'/{robot}/robot_description'][0][1].data)
        assert all(link.get('name').startswith(f'{robot}/') for link in urdf.findall('link'))
        frames = {t.child_frame_id for _, m in got['/tf'] for t in m.transforms
                  if t.header.frame_id.startswith(f'{robot}/')}
        assert frames | {f'{robot}/base_link'} >= {
            link.get('name') for link in urdf.findall('link')} - {
            f'{robot}/{leg}_foot' for leg in model.legs}

    # The reset restarted robot1's clock only: robot2's states go on from where they were.
    def after_reset(robot):
        return np.array([stamp_ns(m.header.stamp) for t, m in got[f'/{robot}/odom']
                         if t > reset_at + 0.2])
    one, two = after_reset('robot1'), after_reset('robot2')
    assert len(one) and len(two)
    assert one[0] < before['robot1'] and one.max() < before['robot1'] + 1_500_000_000
    assert two[0] > before['robot2'] and np.all(np.diff(two) > 0)
    # The one /clock is robot1's simulation time: it restarted too.
    clock = [stamp_ns(m.clock) for t, m in got['/clock'] if t > reset_at + 0.2]
    assert clock and max(clock) < before['robot1'] + 1_500_000_000


def test_the_recorder_takes_relative_topics_in_its_namespace():
    from quad_msgs_tools.recording import qualify, TopicSelection
    assert qualify('odom') == '/odom' and qualify('/clock', '/robot1') == '/clock'
    assert qualify('odom', '/robot1') == '/robot1/odom'
    selection = TopicSelection(['joint_states', '/clock', '/tf'])
    selection.in_namespace('/robot1')
    graph = [(name, ['t']) for name in ('/joint_states', '/robot1/joint_states', '/clock',
                                        '/tf', '/robot2/joint_states')]
    chosen = [n for n, _ in selection.choose(graph, [])]
    assert chosen == ['/clock', '/robot1/joint_states', '/tf']
    everything = TopicSelection()
    everything.in_namespace('/robot1')
    assert len(everything.choose(graph, [])) == len(graph)
