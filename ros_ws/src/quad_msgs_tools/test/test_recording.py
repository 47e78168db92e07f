"""Which topics the recorder takes, and where its bag goes."""

import datetime
import pathlib

import pytest

from quad_msgs_tools.errors import BagError
from quad_msgs_tools.recording import bag_directory, default_bag_name, is_hidden, \
    TopicSelection


NOW = datetime.datetime(2026, 1, 31, 14, 5, 9)
GRAPH = [('/joint_states', ['sensor_msgs/msg/JointState']), ('/odom', ['nav_msgs/msg/Odometry']),
         ('/_hidden/x', ['std_msgs/msg/String']), ('/a/_b', ['std_msgs/msg/String']),
         ('/twice', ['std_msgs/msg/String', 'std_msgs/msg/Int32'])]


def test_names():
    assert default_bag_name(NOW) == 'rosbag2_2026_01_31-14_05_09'
    default = pathlib.Path('bags/rosbag2_2026_01_31-14_05_09')
    assert bag_directory(None, None, 'bags', NOW) == default
    assert bag_directory(None, 'run7', 'bags', NOW) == pathlib.Path('bags/run7')
    assert bag_directory('/tmp/x', None, 'bags', NOW) == pathlib.Path('/tmp/x')
    with pytest.raises(BagError, match='either --output or --name'):
        bag_directory('/tmp/x', 'y', 'bags', NOW)
    with pytest.raises(BagError, match='plain directory name'):
        bag_directory(None, 'a/b', 'bags', NOW)


def test_all_topics_skips_hidden_ambiguous_excluded_and_known():
    assert is_hidden('/_hidden/x') and is_hidden('/a/_b') and not is_hidden('/a_b')
    sel = TopicSelection(exclude='odom')
    assert sel.choose(GRAPH, []) == [('/joint_states', 'sensor_msgs/msg/JointState')]
    assert sel.choose(GRAPH, ['/joint_states']) == []
    assert [n for n, _ in TopicSelection(include_hidden=True).choose(GRAPH, [])] == [
        '/_hidden/x', '/a/_b', '/joint_states', '/odom']


def test_explicit_topics_relative_or_absolute():
    sel = TopicSelection(['odom', '/_hidden/x', '/not_there'])
    assert sel.choose(GRAPH, []) == [('/_hidden/x', 'std_msgs/msg/String'),
                                     ('/odom', 'nav_msgs/msg/Odometry')]


def test_bad_exclude():
    with pytest.raises(BagError, match="--exclude '\\(' is not a regular expression"):
        TopicSelection(exclude='(')
