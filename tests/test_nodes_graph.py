"""
The node graph over real DDS: simulator and gait nodes as processes, a probe in the test.

Each test runs a few seconds of simulation on its own domain (70-74, localhost only): topic
names, types and rates; killing and restarting the gait node; every kind of bad command; the
reset and pause services; 1 kHz publishing.
"""

import json
import math
import pathlib
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (  # noqa: E402,I100
    executable, NodeProcess, params, Probe, processes, wait_until)

from nav_msgs.msg import Odometry  # noqa: E402,I100
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from quad_bg_sim.geometry import rotation  # noqa: E402
from quad_bg_sim.messages import contact_labels, joint_state_msg, yaw_of  # noqa: E402
from quad_bg_sim.models import build_model  # noqa: E402
from quad_gait.protocol import (  # noqa: E402
    labelled_array, parse_stamp_label, read_labelled, stamp_ns)

pytestmark = [pytest.mark.dds, pytest.mark.slow]

STATE_TOPICS = {'clock': Clock, 'joint_states': JointState, 'odom': Odometry,
                'foot_contacts': Float64MultiArray, 'motor_power': Float64MultiArray,
                'energy': Float64MultiArray, 'robot_markers': MarkerArray,
                'robot_description': String}
EXPECTED_TYPES = {
    '/clock': 'rosgraph_msgs/msg/Clock', '/joint_states': 'sensor_msgs/msg/JointState',
    '/odom': 'nav_msgs/msg/Odometry', '/foot_contacts': 'std_msgs/msg/Float64MultiArray',
    '/motor_power': 'std_msgs/msg/Float64MultiArray', '/energy':
    'std_msgs/msg/Float64MultiArray', '/robot_markers': 'visualization_msgs/msg/MarkerArray',
    '/robot_description': 'std_msgs/msg/String', '/motor_currents':
    'std_msgs/msg/Float64MultiArray', '/joint_references': 'sensor_msgs/msg/JointState'}


def sim(tmp_path, domain, **values):
    return NodeProcess(executable('quad_bg_sim', 'sim') + params(**values), domain,
                       tmp_path / f'sim_{time.monotonic_ns()}.log')


def gait_node(tmp_path, domain, exe='trot', **values):
    return NodeProcess(executable('quad_gait', exe) + params(**values), domain,
                       tmp_path / f'{exe}_{time.monotonic_ns()}.log')


def stamps(messages):
    return np.array([stamp_ns(m.header.stamp) for _, m in messages])


def wall_rate(messages):
    times = [t for t, _ in messages]
    return (len(times) - 1) / (times[-1] - times[0])


def pacing(messages, period_ns):
    """
    Check the states are consecutive in simulation time and paced by the wall clock.

    Every state one publish period after the last (none lost between simulator and probe), and
    simulation time never ahead of the wall clock. How closely a machine keeps up is a speed
    figure, measured in bench/ (docs/benchmarks.md, achieved RTF and period error): here only
    a simulator that is not paced at all (far below real time, or stalled) fails.
    """
    s = stamps(messages)
    assert (np.diff(s) == period_ns).mean() > 0.99
    wall = messages[-1][0] - messages[0][0]
    simulated = (s[-1] - s[0]) * 1e-9
    assert 0.3 * wall <= simulated <= wall + 0.05


# Wall-clock assertions (rates, latencies, tracking with commands a period late): a scheduler
# stall of the shared 2-core machine can spoil one run, so such a test gets two more tries. The
# simulator's own stall figures are measured in bench/ (docs/benchmarks.md).
REAL_TIME = pytest.mark.flaky(reruns=2, reruns_delay=2)


@REAL_TIME
def test_topics_types_rates_and_odometry(tmp_path):
    domain = 70
    model = build_model('quad')
    probe = Probe(domain, STATE_TOPICS, latched=['robot_description'])
    try:
        with processes(sim(tmp_path, domain, model='quad'),
                       gait_node(tmp_path, domain, model='quad')) as (s, _):
            s.wait_for_log('clock running', 90)
            time.sleep(0.5)
            probe.wait_for('robot_description', 1, 10)
            description = probe.received['robot_description'][0][1].data
            probe.clear()
            time.sleep(3.0)
            got = {k: list(v) for k, v in probe.received.items()}
            types = dict(probe.node.get_topic_names_and_types())
            services = dict(probe.node.get_service_names_and_types())
    finally:
        probe.close()
    for name, type_name in EXPECTED_TYPES.items():
        assert types.get(name) == [type_name], name
    assert services['/reset'] == ['std_srvs/srv/Trigger']
    assert services['/pause'] == ['std_srvs/srv/SetBool']

    # A state every 2 ms of simulation time, none lost on the way, paced by the wall clock.
    for topic in ('joint_states', 'odom'):
        pacing(got[topic], 2_000_000)
    clock = [stamp_ns(m.clock) for _, m in got['clock']]
    assert (np.diff(clock) == 2_000_000).mean() > 0.99

    js = got['joint_states'][-1][1]
    assert tuple(js.name) == model.joints
    assert len(js.position) == len(js.velocity) == len(js.effort) == 8
    assert all(math.isfinite(v) for v in (*js.position, *js.velocity, *js.effort))

    # Odometry: the pose is the integral of the body-frame twist, rotated into odom.
    odom = [m for _, m in got['odom']]
    assert (odom[0].header.frame_id, odom[0].child_frame_id) == ('odom', 'base_link')
    t = stamps(got['odom']) * 1e-9
    x = np.array([m.pose.pose.position.x for m in odom])
    y = np.array([m.pose.pose.position.y for m in odom])
    yaw = np.array([yaw_of(m) for m in odom])
    u = np.array([m.twist.twist.linear.x for m in odom])
    v = np.array([m.twist.twist.linear.y for m in odom])
    w = np.array([m.twist.twist.angular.z for m in odom])
    vx, vy = u * np.cos(yaw) - v * np.sin(yaw), u * np.sin(yaw) + v * np.cos(yaw)
    dt = np.diff(t)
    assert x[-1] - x[0] > 0.5, 'the trot moves the body forward'
    for pos, vel in ((x, vx), (y, vy), (yaw, w)):
        integrated = np.sum(0.5 * (vel[1:] + vel[:-1]) * dt)
        assert integrated == pytest.approx(pos[-1] - pos[0], abs=1e-3 + 0.01 * abs(x[-1] - x[0]))

    # Labelled arrays; their last, empty dimension names the state they belong to: a state
    # time on the publish grid.
    period_ns = int(round(1e9 / 500))

    def on_grid(stamp_text):
        return stamp_text is not None and parse_stamp_label(stamp_text) % period_ns == 0

    contacts = got['foot_contacts'][-1][1]
    labels, _, stamp_text = read_labelled(contacts)
    assert list(labels) == contact_labels(model.legs)
    assert on_grid(stamp_text)
    assert set(contacts.data[0::5]) <= {0.0, 1.0}
    power = got['motor_power'][-1][1]
    labels, _, stamp_text = read_labelled(power)
    assert list(labels) == list(model.joints) and on_grid(stamp_text)
    energy = got['energy'][-1][1]
    labels, _, stamp_text = read_labelled(energy)
    assert on_grid(stamp_text)
    assert labels[-2:] == ('stored_change', 'power_balance_residual')
    assert {f'drive_{j}' for j in model.joints} <= set(labels)
    assert energy.data[-1] < 1e-6

    # Markers at most at their 30 Hz of wall time (fewer when the machine is busy: they are
    # the part of a tick that may be skipped), latched URDF for a late subscriber.
    markers = got['robot_markers']
    assert 5 <= wall_rate(markers) <= 33
    body, links, feet = markers[-1][1].markers
    assert (body.ns, links.ns, feet.ns) == ('body', 'links', 'feet')
    assert body.header.frame_id == 'odom' and len(feet.points) == 4
    assert '<robot name="quad">' in description


@REAL_TIME
def test_1khz_with_the_leg(tmp_path):
    domain = 71
    probe = Probe(domain, {'joint_states': JointState})
    metrics = tmp_path / 'metrics.json'
    try:
        with processes(sim(tmp_path, domain, model='leg', publish_rate=1000.0, duration=4.0,
                           metrics_file=str(metrics)),
                       gait_node(tmp_path, domain, 'gait', gait='swing', model='leg')) as (s, _):
            s.wait_for_log('clock running', 60)
            time.sleep(0.5)
            probe.clear()
            time.sleep(2.0)
            got = list(probe.received['joint_states'])
            s.process.wait(30)
    finally:
        probe.close()
    pacing(got, 1_000_000)
    m = json.loads(metrics.read_text())
    assert m['duration_s'] == pytest.approx(4.0)
    # The loop stays closed: offline it tracks to 0.001 rad; here most answers come a period
    # late (the round trip is about one period), which costs some accuracy at the schedule's
    # kinks, while an open loop would be off by tenths of a radian.
    assert max(m['tracking_rms_rad'].values()) < 0.03
    report = m['sim_node']
    assert report['ticks'] == 4000 and report['commands_accepted'] >= 0.9 * 4000


def test_3d_odometry_is_the_integral_of_its_twist(tmp_path):
    # The 3D model in lockstep: the full pose (height, attitude quaternion) and the body-frame
    # twist whose rotation into odom integrates to the position.
    domain = 79
    probe = Probe(domain, {'odom': Odometry, 'robot_description': String},
                  latched=['robot_description'])
    try:
        with processes(sim(tmp_path, domain, model='quad3d_held', real_time_factor=0.0),
                       gait_node(tmp_path, domain, model='quad3d_held')) as (s, _):
            s.wait_for_log('clock running', 90)
            wait_until(lambda: len(probe.received['odom']) > 1500, 120, '3 s of odometry')
            received = list(probe.received['odom'])
            description = probe.received['robot_description'][0][1].data
    finally:
        probe.close()
    assert '<robot name="quad3d_held">' in description
    # The state at t = 0 is re-published until the gait node answers it: keep it once.
    first = {}
    for _, m in received:
        first.setdefault(stamp_ns(m.header.stamp), m)
    odom = [first[k] for k in sorted(first)]
    assert (odom[0].header.frame_id, odom[0].child_frame_id) == ('odom', 'base_link')
    t = np.array(sorted(first)) * 1e-9
    assert np.allclose(np.diff(t), 2e-3)    # lockstep: every state, in order
    position = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                          m.pose.pose.position.z] for m in odom])
    q = np.array([[m.pose.pose.orientation.w, m.pose.pose.orientation.x,
                   m.pose.pose.orientation.y, m.pose.pose.orientation.z] for m in odom])
    linear = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y,
                        m.twist.twist.linear.z] for m in odom])
    assert np.abs(np.linalg.norm(q, axis=1) - 1.0).max() < 1e-9
    # Standing on its suspensions, 0.70 m up, level to a hundredth of a radian.
    assert 0.68 < position[:, 2].min() and position[:, 2].max() < 0.71
    assert np.abs(q[:, 1:3]).max() < 0.005
    world = np.array([rotation(qk) @ vk for qk, vk in zip(q, linear)])
    integrated = np.sum(0.5 * (world[1:] + world[:-1]) * np.diff(t)[:, None], axis=0)
    travelled = position[-1] - position[0]
    assert travelled[0] > 0.3, 'the trot moves the body forward'
    assert integrated == pytest.approx(travelled, abs=2e-3)


@REAL_TIME
def test_killing_the_gait_node_zeroes_the_currents_and_a_restart_resumes(tmp_path):
    domain = 72
    probe = Probe(domain, {'joint_states': JointState, 'motor_power': Float64MultiArray,
                           'odom': Odometry})
    s = sim(tmp_path, domain, model='quad')
    g = gait_node(tmp_path, domain, model='quad')
    restarted = None
    try:
        with processes(s, g):
            s.wait_for_log('clock running', 90)
            time.sleep(1.5)
            g.kill()
            killed = time.monotonic()
            time.sleep(1.5)
            after_kill = [(t, m) for t, m in probe.received['motor_power'] if t > killed]
            states = [(t, m) for t, m in probe.received['joint_states'] if t > killed]
            assert s.process.poll() is None
            restarted = gait_node(tmp_path, domain, model='quad')
            restarted.wait_for_log('slot 1', 30)
            wait_until(lambda: any(t > killed + 1.5 and max(map(abs, m.data)) > 0
                                   for t, m in probe.received['motor_power']), 30,
                       'motor power after the restart')
            resumed = time.monotonic()
            x0 = probe.received['odom'][-1][1].pose.pose.position.x
            time.sleep(2.0)
            x1 = probe.received['odom'][-1][1].pose.pose.position.x
            log = s.text()
    finally:
        if restarted is not None:
            restarted.stop()
        probe.close()
    # Zero currents mean zero electrical power at every drive (V i with i = 0), exactly.
    zero = next(t for t, m in after_kill if not any(m.data))
    assert zero - killed <= 0.3
    assert all(not any(m.data) for t, m in after_kill if t > zero)
    # The simulator kept publishing, finite, at its rate.
    pacing(states, 2_000_000)
    assert all(np.isfinite(m.position).all() and np.isfinite(m.velocity).all()
               for _, m in states)
    assert log.count('(watchdog)') == 1 and log.count('motor_currents resumed') == 1
    assert x1 - x0 > 0.3, f'walking resumed after {resumed - killed:.1f} s: x {x0} -> {x1}'


def test_every_kind_of_bad_command_is_survived_and_warned_once(tmp_path):
    domain = 73
    joints = build_model('leg').joints
    metrics = tmp_path / 'metrics.json'
    probe = Probe(domain, {'joint_states': JointState})
    bad = {
        'wrong_length': labelled_array(['leg_link1'], [1.0]),
        'wrong_labels': labelled_array(['knee', 'hip'], [1.0, 2.0]),
        'bad_stamp': Float64MultiArray(
            layout=labelled_array(list(joints) + ['stamp=soon'], [0.0] * 3).layout,
            data=[1.0, 2.0]),
        'non_finite': labelled_array(joints, [math.nan, 1.0]),
        'over_limit': labelled_array(joints, [1e12, -1e12]),
        'stale': labelled_array(joints, [1.0, 1.0], answers_ns=0),
    }
    try:
        with processes(sim(tmp_path, domain, model='leg', wait_for_commands=False,
                           duration=4.0, metrics_file=str(metrics))) as (s,):
            s.wait_for_log('clock running', 60)
            time.sleep(1.0)
            publisher = probe.publisher('motor_currents', Float64MultiArray)
            wait_until(lambda: publisher.get_subscription_count() > 0, 10, 'subscription')
            # Matched on this side is not yet matched on the other: give discovery a moment,
            # or the first (volatile) messages are dropped before the reader knows the writer.
            time.sleep(0.5)
            for _ in range(3):
                for msg in bad.values():
                    publisher.publish(msg)
                time.sleep(0.05)
            time.sleep(0.5)
            alive = s.process.poll() is None
            states = [m for _, m in list(probe.received['joint_states'])[-200:]]
            s.process.wait(30)
            log = s.text()
    finally:
        probe.close()
    assert alive and s.process.returncode == 0
    assert all(np.isfinite(m.position).all() and np.isfinite(m.velocity).all() for m in states)
    words = {'wrong_length': '1 values for 2 joints', 'wrong_labels': "['knee', 'hip']",
             'bad_stamp': "'stamp=soon'", 'non_finite': 'non-finite value for leg_link1',
             'over_limit': 'clamped', 'stale': 'stale, rejected'}
    warnings = [line for line in log.splitlines() if '[WARN]' in line and 'motor_currents:'
                in line]
    for kind, text in words.items():
        assert sum(text in line for line in warnings) == 1, (kind, warnings)
    counts = json.loads(metrics.read_text())['sim_node']['commands_rejected']
    assert counts == {'wrong_length': 3, 'wrong_labels': 3, 'bad_stamp': 3, 'non_finite': 3,
                      'over_limit': 3, 'stale': 3, 'out_of_order': 0, 'flood': 0}


def test_reset_and_pause_services(tmp_path):
    domain = 74
    probe = Probe(domain, {'joint_states': JointState, 'clock': Clock,
                           'energy': Float64MultiArray})
    try:
        with processes(sim(tmp_path, domain, model='leg'),
                       gait_node(tmp_path, domain, 'gait', gait='swing', model='leg')) as (s, _):
            s.wait_for_log('clock running', 60)
            time.sleep(1.0)
            paused = probe.call('pause', SetBool, SetBool.Request(data=True))
            time.sleep(0.2)
            before = list(probe.received['joint_states'])
            time.sleep(0.6)
            during = list(probe.received['joint_states'])
            resumed = probe.call('pause', SetBool, SetBool.Request(data=False))
            wait_until(lambda: len(probe.received['joint_states']) > len(during) + 100, 10,
                       'states after resuming')
            after = list(probe.received['joint_states'])
            time.sleep(0.5)
            probe.clear()
            reset = probe.call('reset', Trigger, Trigger.Request())
            wait_until(lambda: len(probe.received['joint_states']) > 300, 10,
                       'states after the reset')
            post = list(probe.received['joint_states'])
            energy = list(probe.received['energy'])
    finally:
        probe.close()
    assert paused.success and paused.message == 'paused'
    assert resumed.success and resumed.message == 'running'
    # Paused: no state published, the clock stands still; resumed: the next stamp follows on.
    assert len(during) == len(before)
    last = stamp_ns(before[-1][1].header.stamp)
    assert stamp_ns(after[len(during)][1].header.stamp) == last + 2_000_000
    # Reset: back to t = 0 in the start pose of the swing (SF1, SF2 at t = 0), energies zero.
    assert reset.success
    s0 = stamps(post)
    first = int(np.argmax(s0 == 0))
    assert s0[first] == 0
    assert post[first][1].position == pytest.approx([0.1047, 0.1047], abs=1e-9)
    assert not any(post[first][1].velocity)
    assert any(not any(m.data[:-1]) for _, m in energy), 'energies restart from zero'
    start = len(s0) - 1 - int(np.argmax(s0[::-1] == 0))
    assert np.all(np.diff(s0[start:]) == 2_000_000), 'the clock runs again from 0'


def test_an_integrator_failure_resets_to_a_safe_state(tmp_path):
    # An absurd (but not impossible) rotor-to-link damping, 1e300 N m s/rad, overflows the
    # integrator at t = 0.004 s. (A negative knee spring is refused at start-up now.)
    domain = 72
    # Subscribed to every state topic: the simulator waits for that before its clock runs.
    probe = Probe(domain, {name: STATE_TOPICS[name] for name in (
        'clock', 'joint_states', 'odom', 'motor_power', 'energy')})
    metrics = tmp_path / 'metrics.json'
    s = sim(tmp_path, domain, model='leg', parameter_overrides=['K_m_leg_link1=1e300'],
            initial_angles=[0.1, 0.2], wait_for_commands=False, wait_for_all_topics=True,
            duration=5.0, metrics_file=str(metrics))
    try:
        with processes(s):
            s.process.wait(60)
            log = s.text()
            states = [m for _, m in probe.received['joint_states']]
    finally:
        probe.close()
    assert s.process.returncode == 1
    errors = [line for line in log.splitlines() if '[ERROR]' in line]
    assert len(errors) == 4, log
    assert all('integrator failed stepping from t = 0.0' in e for e in errors[:3])
    assert 'reset to the initial state' in errors[0]
    assert 'failed 3 times in a row' in errors[3] and 'ending the run' in errors[3]
    assert 'Traceback' not in log
    # What was published stayed finite, and the clock went back to 0 after each failure.
    assert states and all(np.isfinite(m.position).all() for m in states)
    t = stamps([(0.0, m) for m in states])
    assert (np.diff(t) < 0).sum() >= 2
    report = json.loads(metrics.read_text())['sim_node']
    assert report['integrator_failures'] == 3 and report['gave_up']


def test_the_gait_node_answers_good_states_only(tmp_path):
    domain = 73
    joints = build_model('quad').joints
    probe = Probe(domain, {'motor_currents': Float64MultiArray,
                           'joint_references': JointState})
    good = joint_state_msg(4_000_000, joints, [0.2] * 8, [0.0] * 8)
    bad = [joint_state_msg(1, ['leg_link1', 'leg_link2'], [0.0, 0.0], [0.0, 0.0]),
           joint_state_msg(2, joints, [0.2] * 7, [0.0] * 8),
           joint_state_msg(3, joints, [math.nan] + [0.2] * 7, [0.0] * 8)]
    try:
        with processes(gait_node(tmp_path, domain, model='quad')) as (g,):
            g.wait_for_log('slot 1', 30)
            publisher = probe.publisher('joint_states', JointState)
            wait_until(lambda: publisher.get_subscription_count() > 0, 10, 'subscription')
            time.sleep(0.5)
            for _ in range(3):
                for msg in bad:
                    publisher.publish(msg)
            publisher.publish(good)
            probe.wait_for('motor_currents', 1, 10)
            probe.wait_for('joint_references', 1, 10)
            time.sleep(0.3)
            log = g.text()
            answers = [m for _, m in probe.received['motor_currents']]
            references = [m for _, m in probe.received['joint_references']]
    finally:
        probe.close()
    # Only the good state is answered: stamped with it, in its joint order.
    assert len(answers) == 1 and len(references) == 1
    labels, data, stamp_text = read_labelled(answers[0])
    assert labels == joints and stamp_text == 'stamp=0.004000000'
    assert np.isfinite(data).all() and np.abs(data).max() > 0
    assert stamp_ns(references[0].header.stamp) == 4_000_000
    assert tuple(references[0].name) == joints and len(references[0].velocity) == 8
    warnings = [line for line in log.splitlines() if '[WARN]' in line]
    assert len(warnings) == 3, warnings
    assert "no joint 'leg_link1'" in warnings[0] and 'not answered' in warnings[0]
    assert '8 names but 7 positions' in warnings[1]
    assert 'not finite' in warnings[2]
