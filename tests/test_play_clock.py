"""
``play`` through real DDS: exactly one /clock publisher, and ``--remap``.

A probe process counts the publishers of /clock (and lists the topics) on the graph while
``play`` runs: one, whether the bag has a recorded /clock (played as it is) or not (the
player's own ticks). ``--remap`` publishes a topic under its new name and not its old one.
Bad options give one line and exit 2.
"""

import json
import pathlib
import subprocess
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bag_talker import ros_env, run_tool, tool  # noqa: E402,I100
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'ros_ws' / 'src'
                       / 'quad_msgs_tools' / 'test'))
from bagfactory import BagBuilder, joint_state_cdr, SimRecording  # noqa: E402,I100

# Bad options end before ROS starts: the error cases share the first domain.
CLOCK_BAG_DOMAIN, OWN_CLOCK_DOMAIN, REMAP_DOMAIN, ERROR_DOMAIN = 90, 91, 92, 90
JOINTS = ('hip', 'knee')
S = 1_000_000_000
DURATION_S = 4.0

# Polls the graph for a while; prints the most /clock publishers seen at once, the fewest
# once one was seen, and every topic name seen.
PROBE = """
import json, sys, time
import rclpy
rclpy.init()
node = rclpy.create_node('clock_probe')
end = time.monotonic() + float(sys.argv[1])
counts, topics = [], set()
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
    n = node.count_publishers('/clock')
    if n or counts:
        counts.append(n)
    topics.update(name for name, _ in node.get_topic_names_and_types())
print(json.dumps({'counts': counts, 'topics': sorted(topics)}))
node.destroy_node()
rclpy.shutdown()
"""


def clock_bag(path):
    bag = SimRecording(path, JOINTS)
    for k in range(int(DURATION_S * 50)):
        bag.state(k * S // 50, [0.1 * k, -0.1 * k], log_time=S + k * S // 50)
    return bag.write()


def clockless_bag(path):
    bag = BagBuilder(path)
    for k in range(int(DURATION_S * 50)):
        bag.add('joint_states', 'sensor_msgs/msg/JointState',
                joint_state_cdr(k * S // 50, JOINTS, [0.1 * k, -0.1 * k]), S + k * S // 50)
    return bag.write()


def play_and_probe(bag, domain, *options):
    env = ros_env(domain)
    probe = subprocess.Popen([sys.executable, '-c', PROBE, str(DURATION_S - 0.5)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        play = subprocess.run(tool('play', bag, *options), env=env, capture_output=True,
                              text=True, timeout=60)
        out, err = probe.communicate(timeout=60)
    finally:
        if probe.poll() is None:
            probe.kill()
    assert play.returncode == 0, play.stderr
    assert probe.returncode == 0, err
    return play, json.loads(out)


@pytest.mark.dds
def test_a_bag_with_a_clock_plays_its_recorded_clock_only(tmp_path):
    play, seen = play_and_probe(clock_bag(tmp_path / 'with_clock'), CLOCK_BAG_DOMAIN)
    assert "the bag's recorded /clock" in play.stdout
    assert seen['counts'] and max(seen['counts']) == 1, seen['counts']
    # Every recorded /clock message went out (clock + joint_states + odom + energy per state).
    assert f'published {4 * int(DURATION_S * 50)} messages' in play.stdout


@pytest.mark.dds
def test_a_bag_without_a_clock_gets_the_players_own_clock(tmp_path):
    play, seen = play_and_probe(clockless_bag(tmp_path / 'no_clock'), OWN_CLOCK_DOMAIN)
    assert "the player's own clock at 100 Hz" in play.stdout
    assert seen['counts'] and max(seen['counts']) == 1, seen['counts']


@pytest.mark.dds
def test_remap_publishes_under_the_new_name_only(tmp_path):
    play, seen = play_and_probe(clock_bag(tmp_path / 'remapped'), REMAP_DOMAIN,
                                '--remap', '/joint_states:=/robot1/joint_states',
                                '--remap', 'odom:=/robot1/odom')
    assert '/robot1/joint_states' in seen['topics'] and '/robot1/odom' in seen['topics']
    assert '/joint_states' not in seen['topics'] and '/odom' not in seen['topics']
    assert '/energy' in seen['topics'] and max(seen['counts']) == 1


@pytest.mark.parametrize('options, message', [
    (['--remap', '/nope:=/x'], '--remap /nope: not a published topic'),
    (['--remap', 'odom'], "--remap 'odom': expected FROM:=TO"),
    (['--remap', 'odom:='], "--remap 'odom:=': expected FROM:=TO"),
    (['--remap', 'odom:=a b'], 'expected FROM:=TO'),
    (['--remap', 'odom:=/x', '--remap', '/odom:=/y'], '/odom is remapped twice'),
    (['--remap', 'odom:=/energy'], 'would both publish /energy'),
    (['--clock', 'own', '--topics', 'clock'], 'would publish two clocks'),
    (['--clock', 'own', '--clock-rate', '0'], '--clock own needs a positive --clock-rate'),
    (['--clock', 'sometimes'], "invalid choice: 'sometimes'"),
])
def test_bad_play_options_are_one_line(tmp_path, options, message):
    result = run_tool('play', clock_bag(tmp_path / 'bag'), *options,
                      env=ros_env(ERROR_DOMAIN))
    assert result.returncode == 2, result.stderr
    assert result.stderr.count('\n') == 1 and message in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr


def test_recorded_clock_needs_a_bag_with_one(tmp_path):
    result = run_tool('play', clockless_bag(tmp_path / 'bag'), '--clock', 'recorded',
                      env=ros_env(ERROR_DOMAIN))
    assert result.returncode == 2 and result.stderr.count('\n') == 1
    assert 'the bag has no /clock' in result.stderr
