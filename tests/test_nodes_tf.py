"""
TF: ``/tf`` and ``/tf_static`` of the simulator, against odom, the markers and the URDF.

The pure parts first (the transforms composed to the feet, the frame prefix, odom's height and
covariances), then one run over real DDS (domain 85): a trot on the quad with TF at every
state; a probe that joins late still gets ``/tf_static`` (latched); odom → base_link is odom's
pose; composing the transforms down to each foot frame gives the foot marker, and every
transform is a joint of the URDF on ``robot_description``.
"""

import math
import pathlib
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from nodes_support import (  # noqa: E402,I100
    executable, NodeProcess, params, Probe, processes, ros_env)

from nav_msgs.msg import Odometry  # noqa: E402,I100
from std_msgs.msg import String  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from quad_bg_sim.frames import (check_publish_tf, prefix_of_namespace,  # noqa: E402
                                resolve_frame_prefix)
from quad_bg_sim.geometry import frame_tree, hip_height, robot_points, rotation  # noqa: E402
from quad_bg_sim.messages import (EXACT_VARIANCE, MarkerBuilder, odometry_msg,  # noqa: E402
                                  StateMessages, TransformMessages, UNMODELLED_VARIANCE)
from quad_bg_sim.models import build_model  # noqa: E402
from quad_bg_sim.observation import Observation  # noqa: E402
from quad_bg_sim.urdf import urdf_from_model  # noqa: E402
from quad_gait.protocol import stamp_ns  # noqa: E402

MODELS = ['leg', 'biped_single', 'biped', 'quad', 'quad3d']


def compose(transforms, root: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every frame reachable from ``root``: (origin, rotation matrix) in ``root``."""
    children: dict[str, list] = {}
    for t in transforms:
        children.setdefault(t.header.frame_id, []).append(t)
    frames = {root: (np.zeros(3), np.eye(3))}
    todo = [root]
    while todo:
        parent = todo.pop()
        p, r = frames[parent]
        for t in children.get(parent, []):
            tr, q = t.transform.translation, t.transform.rotation
            frames[t.child_frame_id] = (p + r @ np.array([tr.x, tr.y, tr.z]),
                                        r @ rotation((q.w, q.x, q.y, q.z)))
            todo.append(t.child_frame_id)
    return frames


def observation(model, theta, pose):
    n = len(model.joints)
    legs = len(model.legs) if model.walking else 0
    return Observation(
        ns=4_000_000, theta=np.asarray(theta, dtype=float), omega=np.zeros(n),
        torque=np.zeros(n), drive_power=np.zeros(n), energies=np.zeros(3), stored_change=0.0,
        residual=0.0, body=np.zeros(6), pose=np.asarray(pose, dtype=float),
        twist=np.zeros(6), stance=np.ones(legs, dtype=bool), traction=np.zeros((4, legs)))


# -- pure -------------------------------------------------------------------------------------
@pytest.mark.parametrize('model_id', MODELS)
def test_transforms_put_every_foot_where_the_markers_draw_it(model_id):
    model = build_model(model_id)
    rng = np.random.default_rng(3)
    for _ in range(4):
        theta = rng.uniform(-1.0, 1.0, len(model.joints))
        yaw = rng.uniform(-3, 3)
        z = 0.7 if model.spatial else 0.0
        pose = [rng.uniform(-2, 2), rng.uniform(-2, 2), z, math.cos(yaw / 2), 0, 0,
                math.sin(yaw / 2)]
        lift = 0.0 if model.spatial else hip_height(model, theta)
        obs = observation(model, theta, pose)
        tf = TransformMessages(model, lift, 'r1/')
        transforms = list(tf.fill(obs).transforms) + list(tf.static().transforms)
        frames = compose(transforms, 'r1/odom')
        feet = MarkerBuilder(model, lift, 'r1/').build(obs.ns, obs).markers[2]
        assert feet.header.frame_id == 'r1/odom'
        for leg, marker in zip(robot_points(model, obs.pose, theta, lift), feet.points):
            assert frames[f'r1/{leg}_foot'][0] == pytest.approx(
                [marker.x, marker.y, marker.z], abs=1e-9)
        # odom -> base_link is the odom message's pose.
        odom = StateMessages(model.joints, (), model.traction_axes, ['a'], lift, 'r1/',
                             model.spatial).fill(obs).odom
        base = tf.tf.transforms[0]
        p = odom.pose.pose.position
        frames_of_odom = (odom.header.frame_id, odom.child_frame_id)
        assert (base.header.frame_id, base.child_frame_id) == frames_of_odom
        assert [base.transform.translation.x, base.transform.translation.y,
                base.transform.translation.z] == [p.x, p.y, p.z]


@pytest.mark.parametrize('model_id', MODELS)
def test_tf_frames_are_the_urdf_links_and_joints(model_id):
    model = build_model(model_id)
    urdf = ET.fromstring(urdf_from_model(model, 'r2/'))
    links = {link.get('name') for link in urdf.findall('link')}
    joints = {(j.find('parent').get('link'), j.find('child').get('link')): j
              for j in urdf.findall('joint')}
    tf = TransformMessages(model, 0.5, 'r2/')
    moving, fixed = tf.tf.transforms[1:], tf.static().transforms
    assert {t.child_frame_id for t in (*moving, *fixed)} | {'r2/base_link'} == links
    for t, kind in [(t, 'revolute') for t in moving] + [(t, 'fixed') for t in fixed]:
        joint = joints[(t.header.frame_id, t.child_frame_id)]
        assert joint.get('type') == kind
        xyz = [float(v) for v in joint.find('origin').get('xyz').split()]
        tr = t.transform.translation
        assert [tr.x, tr.y, tr.z] == pytest.approx(xyz, abs=1e-9)
    # Joint names (joint_states) are never prefixed; the revolute ones are the model's joints.
    assert {j.name for j in frame_tree(model) if j.kind == 'revolute'} == set(model.joints)
    assert not any(j.get('name').startswith('r2/') for j in urdf.findall('joint'))


@pytest.mark.parametrize('model_id', MODELS)
def test_tf_gives_the_frames_robot_state_publisher_computes_from_the_urdf(model_id):
    # test_nodes_urdf.forward_kinematics is robot_state_publisher's computation (mimic joints
    # included) from joint_states and robot_description: the sim's own link TF agrees.
    from test_nodes_urdf import forward_kinematics
    model = build_model(model_id)
    theta = np.random.default_rng(5).uniform(-1.0, 1.0, len(model.joints))
    tf = TransformMessages(model, 0.0, '')
    obs = observation(model, theta, [0, 0, 0, 1, 0, 0, 0])
    frames = compose(list(tf.fill(obs).transforms[1:]) + list(tf.static().transforms),
                     'base_link')
    expected = forward_kinematics(urdf_from_model(model), dict(zip(model.joints, theta)))
    assert set(frames) == set(expected)
    for link, origin in expected.items():
        assert frames[link][0] == pytest.approx(origin, abs=1e-12), link


def test_publish_tf_odom_only_leaves_the_links_to_robot_state_publisher():
    tf = TransformMessages(build_model('quad'), 0.5, '', links=False)
    assert [(t.header.frame_id, t.child_frame_id) for t in tf.tf.transforms] == [
        ('odom', 'base_link')]
    assert tf.static() is None


def test_odometry_height_and_covariances():
    planar = build_model('quad')
    theta = np.full(len(planar.joints), 0.2)
    lift = hip_height(planar, theta)
    obs = observation(planar, theta, [1.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    odom = StateMessages(planar.joints, (), planar.traction_axes, ['a'], lift, '',
                         False).fill(obs).odom
    # base_link at the markers' hip height: the deepest foot on the ground z = 0.
    assert odom.pose.pose.position.z == pytest.approx(lift) and lift > 0.5
    for cov in (odom.pose.covariance, odom.twist.covariance):
        diag = np.asarray(cov).reshape(6, 6).diagonal().tolist()
        assert diag == [EXACT_VARIANCE, EXACT_VARIANCE] + [UNMODELLED_VARIANCE] * 3 + [
            EXACT_VARIANCE]
        assert np.count_nonzero(cov) == 6
    spatial = odometry_msg(0, np.array([0, 0, 0.7, 1, 0, 0, 0.0]), np.zeros(6), 'a/', True)
    assert (spatial.header.frame_id, spatial.child_frame_id) == ('a/odom', 'a/base_link')
    assert np.asarray(spatial.pose.covariance).reshape(6, 6).diagonal().tolist() == [
        EXACT_VARIANCE] * 6


@pytest.mark.parametrize('namespace, prefix', [('/', ''), ('', ''), ('/robot1', 'robot1/'),
                                               ('/fleet/robot2', 'fleet/robot2/')])
def test_frame_prefix_derives_from_the_namespace(namespace, prefix):
    assert prefix_of_namespace(namespace) == prefix
    assert resolve_frame_prefix('auto', namespace) == prefix
    assert resolve_frame_prefix('', namespace) == ''
    assert resolve_frame_prefix('other_', namespace) == 'other_'


@pytest.mark.parametrize('value', ['/robot1/', 'robot 1/', 'robot1/base-link', 'ü/'])
def test_bad_frame_prefix_is_one_clear_line(value):
    with pytest.raises(ValueError, match=r'^parameter frame_prefix: .* not a frame prefix'):
        resolve_frame_prefix(value, '/')


def test_bad_publish_tf_is_one_clear_line():
    assert check_publish_tf('odom') == 'odom'
    with pytest.raises(ValueError, match="^parameter publish_tf: 'links' is not one of all"):
        check_publish_tf('links')


# -- over DDS ---------------------------------------------------------------------------------
def by_stamp(messages, stamp_of):
    return {stamp_of(m): m for _, m in messages}


@pytest.mark.dds
@pytest.mark.slow
def test_tf_over_dds_agrees_with_odom_markers_and_urdf(tmp_path):
    domain = 85
    model = build_model('quad')
    sim = NodeProcess(executable('quad_bg_sim', 'sim') + params(
        model='quad', tf_rate=0.0, marker_rate=20.0), domain, tmp_path / 'sim.log')
    gait = NodeProcess(executable('quad_gait', 'trot') + params(model='quad'), domain,
                       tmp_path / 'gait.log')
    with processes(sim, gait):
        sim.wait_for_log('clock running', 90)
        time.sleep(1.0)
        # Joins a running sim: the latched topics still arrive.
        probe = Probe(domain, {'/tf': TFMessage, '/tf_static': TFMessage, 'odom': Odometry,
                               'robot_markers': MarkerArray, 'robot_description': String},
                      latched=['/tf_static', 'robot_description'])
        try:
            probe.wait_for('/tf_static', 1, 20)
            probe.wait_for('robot_description', 1, 20)
            probe.wait_for('robot_markers', 10, 30)
            got = {k: list(v) for k, v in probe.received.items()}
            tf_publishers = probe.node.count_publishers('/tf')
        finally:
            probe.close()
    assert tf_publishers == 1
    static = got['/tf_static'][0][1].transforms
    assert sorted(t.child_frame_id for t in static) == sorted(f'{leg}_foot'
                                                              for leg in model.legs)
    tf = by_stamp(got['/tf'], lambda m: stamp_ns(m.transforms[0].header.stamp))
    odom = by_stamp(got['odom'], lambda m: stamp_ns(m.header.stamp))
    # tf_rate 0: a /tf with every state, each transform stamped with the state's time.
    common = sorted(set(tf) & set(odom))
    assert len(common) > 100
    for ns in common[::10]:
        msg = tf[ns]
        assert {stamp_ns(t.header.stamp) for t in msg.transforms} == {ns}
        base = msg.transforms[0]
        assert (base.header.frame_id, base.child_frame_id) == ('odom', 'base_link')
        p, q = odom[ns].pose.pose.position, odom[ns].pose.pose.orientation
        tr, r = base.transform.translation, base.transform.rotation
        assert [tr.x, tr.y, tr.z, r.w, r.x, r.y, r.z] == [p.x, p.y, p.z, q.w, q.x, q.y, q.z]
    # odom at the markers' height, moving forward.
    lift = hip_height(model, np.zeros(len(model.joints)))
    assert 0.5 * lift < odom[common[-1]].pose.pose.position.z < 1.5 * lift
    assert odom[common[-1]].pose.pose.position.x > odom[common[0]].pose.pose.position.x
    # Each foot marker is where the transforms, composed down to the foot frame, put it.
    checked = 0
    for _, markers in got['robot_markers']:
        feet = markers.markers[2]
        msg = tf.get(stamp_ns(feet.header.stamp))
        if msg is None:
            continue
        frames = compose(list(msg.transforms) + list(static), 'odom')
        for leg, point in zip(model.legs, feet.points):
            assert frames[f'{leg}_foot'][0] == pytest.approx([point.x, point.y, point.z],
                                                             abs=1e-6)
        checked += 1
    assert checked >= 5
    # Every transform is a joint of the URDF the sim publishes, with its origin.
    urdf = ET.fromstring(got['robot_description'][0][1].data)
    joints = {(j.find('parent').get('link'), j.find('child').get('link')): j
              for j in urdf.findall('joint')}
    links = {link.get('name') for link in urdf.findall('link')}
    for t in list(tf[common[-1]].transforms[1:]) + list(static):
        xyz = [float(v) for v in joints[(t.header.frame_id,
                                         t.child_frame_id)].find('origin').get('xyz').split()]
        tr = t.transform.translation
        assert [tr.x, tr.y, tr.z] == pytest.approx(xyz, abs=1e-6)
    assert set(compose(list(tf[common[-1]].transforms) + list(static), 'odom')) == (
        links | {'odom'})


@pytest.mark.dds
@pytest.mark.parametrize('values, words', [
    ({'frame_prefix': '/robot1/'}, "parameter frame_prefix: '/robot1/' is not a frame prefix"),
    ({'frame_prefix': 'a b'}, "parameter frame_prefix: 'a b' is not a frame prefix"),
    ({'publish_tf': 'links'}, "parameter publish_tf: 'links' is not one of all, odom, none"),
])
def test_bad_frame_parameters_are_one_line_before_the_run(tmp_path, values, words):
    result = subprocess.run(executable('quad_bg_sim', 'sim') + params(model='quad', **values),
                            env=ros_env(87), capture_output=True, text=True, timeout=120,
                            cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'sim: error: {words}'), result.stderr
    assert 'Traceback' not in result.stderr and 'deriving the equations' not in result.stderr
