"""
The RViz config and the Foxglove layout: they parse, are installed, and name the sim's topics.

Every topic either file names must be one the simulator publishes (the ``Published topics``
list of quad_bg_sim/nodes/sim_node.py's docstring, /tf_static with /tf, plus /diagnostics, which
issue 13's diagnostics work adds), so that neither shows an empty display.
"""

import ast
import json
import pathlib
import re
import sys

import yaml

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import nodes_support as ns  # noqa: E402,I100

SHARE = ns.INSTALL / 'quad_bg_sim' / 'share' / 'quad_bg_sim'
RVIZ = ns.SRC / 'quad_bg_sim' / 'config' / 'rviz' / 'quad.rviz'
LAYOUT = ns.SRC / 'quad_bg_sim' / 'config' / 'foxglove' / 'quad_layout.json'
# Published by the sim with issue 13's diagnostics (diagnostic_msgs/DiagnosticArray), and
# /tf_static, which the docstring names in /tf's entry.
ADDED = {'/tf_static', '/diagnostics'}


def sim_topics() -> set[str]:
    source = (ns.SRC / 'quad_bg_sim' / 'quad_bg_sim' / 'nodes' / 'sim_node.py').read_text()
    doc = ast.get_docstring(ast.parse(source))
    published = doc.split('Published topics', 1)[1].split('\n\n', 2)[1]
    names = {'/' + n.lstrip('/') for n in re.findall(r'^- ``(/?[a-z_]+)``', published,
                                                     flags=re.MULTILINE)}
    assert {'/joint_states', '/odom', '/robot_markers', '/robot_description', '/tf'} <= names
    return names | ADDED


def _values(node, key_pattern):
    # Every string value under a key matching the pattern, at any depth.
    if isinstance(node, dict):
        for key, value in node.items():
            if isinstance(value, str) and re.fullmatch(key_pattern, str(key)):
                yield value
            yield from _values(value, key_pattern)
    elif isinstance(node, list):
        for item in node:
            yield from _values(item, key_pattern)


def rviz_topics(config) -> set[str]:
    displays = config['Visualization Manager']['Displays']
    return {d['Topic']['Value'] for d in displays if 'Topic' in d} | \
        {d['Description Topic']['Value'] for d in displays if 'Description Topic' in d}


def test_the_rviz_config_shows_the_robot_in_odom():
    config = yaml.safe_load(RVIZ.read_text())
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'odom'
    classes = {d['Class']: d for d in manager['Displays']}
    assert {'rviz_default_plugins/RobotModel', 'rviz_default_plugins/TF',
            'rviz_default_plugins/MarkerArray', 'rviz_default_plugins/Odometry'} <= set(classes)
    model = classes['rviz_default_plugins/RobotModel']
    assert model['Description Source'] == 'Topic'
    # robot_description is latched: RViz must ask for transient local to get it.
    assert model['Description Topic'] == {**model['Description Topic'],
                                          'Value': '/robot_description',
                                          'Durability Policy': 'Transient Local'}
    assert rviz_topics(config) == {'/robot_description', '/robot_markers', '/odom'}
    assert rviz_topics(config) <= sim_topics()


def test_the_foxglove_layout_names_only_published_topics():
    layout = json.loads(LAYOUT.read_text())
    panels = layout['configById']
    assert {p.split('!')[0] for p in panels} >= {'3D', 'Plot', 'DiagnosticSummary'}
    # Every panel the mosaic places is configured, and every configured one is placed.
    placed = set()

    def walk(node):
        if isinstance(node, str):
            placed.add(node)
        else:
            walk(node['first'])
            walk(node['second'])
    walk(layout['layout'])
    assert placed == set(panels)
    topics = set(panels['3D!robot']['topics']) | {panels['3D!robot']['layers']['urdf']['topic']}
    for path in _values(panels, r'value|topicPath|topicToRender'):
        topics.add('/' + path.lstrip('/').split('.', 1)[0])
    assert {'/joint_states', '/odom', '/robot_markers', '/robot_description', '/tf',
            '/diagnostics'} <= topics
    assert topics <= sim_topics(), sorted(topics - sim_topics())
    assert panels['3D!robot']['layers']['grid']['frameId'] == 'odom'


def test_both_are_installed_as_package_data():
    assert (SHARE / 'rviz' / 'quad.rviz').read_text() == RVIZ.read_text()
    assert (SHARE / 'foxglove' / 'quad_layout.json').read_text() == LAYOUT.read_text()
