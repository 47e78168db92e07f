"""
Bags -> run records: small recordings built in tmp_path, every field checked, no DDS.

The bags hold the topics, labels and stamp labels the simulator and the gait node publish
(bagfactory.SimRecording), with numbers chosen so that each field of the record is known.
"""

import math
import pathlib
import sys

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from quad_gait.protocol import stamp
from quad_msgs_tools.bag_record import record_from_bag, records_from_bags, RunDataError
from quad_msgs_tools.errors import BagError
from quad_msgs_tools.metadata import TopicMetadata
from quad_msgs_tools.writer import BagWriter

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bagfactory import (  # noqa: E402,I100
    BagBuilder, cdr_string, joint_state_cdr, labelled_cdr, SimRecording, STRING, string_bag,
    yaw_quaternion)

JOINTS = ('front_link1', 'front_link2', 'rear_link1', 'rear_link2')
LEGS = ('front', 'rear')
POWER = ('drive_front_link1', 'drive_front_link2', 'drive_rear_link1', 'drive_rear_link2',
         'mechanical', 'dissipated_foot_friction', 'storage')
PERIOD_NS = 2_000_000
START_NS = 3_000_000_000          # a bag need not start at t = 0: the record's t starts at 0
N = 6
SIM_INFO = {'model': 'biped', 'tables': ['biped.yaml'], 'parameters': {'M_b': 600.0},
            'body_mass_kg': 600.0, 'gravity': 9.81}
GAIT_INFO = {'gait': 'walk'}


def theta_of(k):
    return [0.01 * k, -0.02 * k, 0.03 * k, -0.04 * k]


def yaw_of(k):
    # Crosses +pi between samples 3 and 4: the record's heading is unwrapped.
    return 2.9 + 0.1 * k if k < 4 else 2.9 + 0.1 * k - 2 * math.pi


def contacts_of(k):
    return {'front': (float(k % 2 == 0), 10.0 * k, 20.0, 0.3, 0.4),
            'rear': (1.0, 0.0, 30.0, 0.0, 0.0)}


def energies_of(k):
    return [1.0 * k, 2.0 * k, 0.5 * k, 0.0, 3.0 * k, 0.1 * k, 0.2 * k]


def write_run(path, namespace='', repeat_first=2, info=True):
    """Write a run of N states, each answered but the last; the first one published twice."""
    rec = SimRecording(path, JOINTS, LEGS, POWER, namespace=namespace)
    if info:
        rec.info(SIM_INFO, GAIT_INFO)
    for k in range(N):
        ns = START_NS + k * PERIOD_NS
        for _ in range(repeat_first if k == 0 else 1):
            rec.state(ns, theta_of(k), [0.5 * k] * 4,
                      pose=(0.1 * k, -0.01 * k, 0.0, *yaw_quaternion(yaw_of(k))),
                      twist=(0.2, 0.01, 0.0, 0.0, 0.0, 0.05 * k), contacts=contacts_of(k),
                      energies=energies_of(k), stored_change=0.3 * k, residual=1e-9 * k)
        if k < N - 1:
            rec.answer(ns, [0.011 * k] * 4, [1.0 + k, -1.0 - k, 2.0, -2.0])
    return rec.write()


def one_line(exc: BaseException) -> str:
    text = str(exc)
    assert text and '\n' not in text
    return text


def test_every_field_of_a_recorded_run(tmp_path):
    r = record_from_bag(write_run(tmp_path / 'walk'))
    assert (r.model, r.gait, r.joints, r.legs, r.walking) == ('biped', 'walk', JOINTS, LEGS,
                                                              True)
    assert r.power_names == POWER[:-1] + ('storage',)
    np.testing.assert_array_equal(r.t, np.arange(N) * PERIOD_NS / 1e9)
    np.testing.assert_allclose(r.theta, [theta_of(k) for k in range(N)])
    np.testing.assert_allclose(r.omega, [[0.5 * k] * 4 for k in range(N)])
    # Each answer is matched to the state it answers; the last state has none: its reference
    # is its own angles and its currents zero.
    expected_ref = [[0.011 * k] * 4 for k in range(N - 1)] + [theta_of(N - 1)]
    np.testing.assert_allclose(r.reference, expected_ref)
    expected_currents = [[1.0 + k, -1.0 - k, 2.0, -2.0] for k in range(N - 1)] + [[0.0] * 4]
    np.testing.assert_allclose(r.currents, expected_currents)
    unwrapped = [2.9 + 0.1 * k for k in range(N)]
    np.testing.assert_allclose(r.body, [[0.1 * k, -0.01 * k, unwrapped[k], 0.2, 0.01, 0.05 * k]
                                        for k in range(N)], atol=1e-12)
    np.testing.assert_array_equal(r.stance, [[k % 2 == 0, True] for k in range(N)])
    np.testing.assert_allclose(r.slip, [[0.5, 0.0]] * N)
    np.testing.assert_allclose(r.energies, [energies_of(k) for k in range(N)])
    np.testing.assert_allclose(r.stored, [0.3 * k for k in range(N)])
    np.testing.assert_allclose(r.residual, [1e-9 * k for k in range(N)])
    for name, width in (('theta', 4), ('omega', 4), ('reference', 4), ('currents', 4),
                        ('body', 6), ('stance', 2), ('slip', 2), ('energies', len(POWER))):
        assert getattr(r, name).shape == (N, width), name
    assert r.stance.dtype == bool and r.t.dtype == float
    assert r.meta['bag'] is True and r.meta['source'] == str(tmp_path / 'walk')
    assert r.meta['parameters'] == {'M_b': 600.0} and r.meta['body_mass_kg'] == 600.0


def test_a_state_published_twice_counts_once_its_last_copy(tmp_path):
    rec = SimRecording(tmp_path / 'bag', ('j',))
    rec.state(0, [0.1])
    rec.state(0, [0.2])                # the simulator repeats t = 0 while it waits
    rec.state(PERIOD_NS, [0.3])
    r = record_from_bag(rec.write())
    np.testing.assert_array_equal(r.t, [0.0, PERIOD_NS / 1e9])
    np.testing.assert_array_equal(r.theta[:, 0], [0.2, 0.3])


def test_states_out_of_order_in_the_bag_are_sorted_by_stamp(tmp_path):
    rec = SimRecording(tmp_path / 'bag', ('j',))
    for k in (2, 0, 1):
        rec.state(k * PERIOD_NS, [float(k)])
    r = record_from_bag(rec.write())
    np.testing.assert_array_equal(r.theta[:, 0], [0.0, 1.0, 2.0])


def test_a_namespaced_recording(tmp_path):
    bag = write_run(tmp_path / 'ns', namespace='/robot1')
    with pytest.raises(RunDataError, match='no joint_states topic'):
        record_from_bag(bag)
    r = record_from_bag(bag, namespace='/robot1')
    np.testing.assert_allclose(r.theta, [theta_of(k) for k in range(N)])
    assert r.model == 'biped'


def test_without_the_info_topics_the_model_is_unknown(tmp_path):
    r = record_from_bag(write_run(tmp_path / 'bag', info=False))
    assert (r.model, r.gait) == ('unknown', None)
    assert 'parameters' not in r.meta


def test_info_that_is_not_a_json_object_is_ignored(tmp_path):
    rec = SimRecording(tmp_path / 'bag', ('j',))
    rec.add('sim_info', STRING, cdr_string('not json'))
    rec.add('gait_info', STRING, cdr_string('[1, 2]'))
    rec.state(0, [0.0])
    r = record_from_bag(rec.write())
    assert (r.model, r.gait) == ('unknown', None)


def test_arrays_without_a_stamp_label_belong_to_the_state_logged_before_them(tmp_path):
    rec = SimRecording(tmp_path / 'bag', ('front_link',), ('front',), ('drive_front_link',))
    labels = ['front/stance', 'front/F_t', 'front/F_n', 'front/slip_t', 'front/slip_n']
    for k in range(3):
        rec.add('joint_states', 'sensor_msgs/msg/JointState',
                joint_state_cdr(k * PERIOD_NS, ('front_link',), [0.0]), log_time=100 + 10 * k)
        rec.add('foot_contacts', 'std_msgs/msg/Float64MultiArray',
                labelled_cdr(labels, [float(k != 1), 0, 0, 3.0 * k, 4.0 * k]),
                log_time=105 + 10 * k)
        if k != 1:                     # energy is cumulative: a missing sample repeats
            rec.add('energy', 'std_msgs/msg/Float64MultiArray', labelled_cdr(
                ['drive_front_link', 'stored_change', 'power_balance_residual'],
                [7.0 * (k + 1), 1.0, 0.5]), log_time=106 + 10 * k)
    r = record_from_bag(rec.write())
    np.testing.assert_array_equal(r.stance[:, 0], [True, False, True])
    np.testing.assert_allclose(r.slip[:, 0], [0.0, 5.0, 10.0])
    np.testing.assert_allclose(r.energies[:, 0], [7.0, 7.0, 21.0])
    np.testing.assert_allclose(r.stored, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(r.residual, [0.5, 0.0, 0.5])


def test_a_joints_only_recording_has_no_legs_no_energy_and_zero_currents(tmp_path):
    b = BagBuilder(tmp_path / 'bag')
    for k in range(3):
        b.add('joint_states', 'sensor_msgs/msg/JointState',
              joint_state_cdr(k * PERIOD_NS, ('a', 'b'), [k, -k], [1, 2]))
    r = record_from_bag(b.write())
    assert (r.legs, r.walking, r.power_names) == ((), False, ())
    assert r.stance.shape == (3, 0) and r.energies.shape == (3, 0)
    np.testing.assert_array_equal(r.reference, r.theta)
    np.testing.assert_array_equal(r.currents, np.zeros((3, 2)))
    np.testing.assert_array_equal(r.body, np.zeros((3, 6)))
    np.testing.assert_array_equal(r.stored, np.zeros(3))


def test_currents_of_the_wrong_length_or_for_another_state_are_not_taken(tmp_path):
    rec = SimRecording(tmp_path / 'bag', ('a', 'b'))
    for k in range(4):
        rec.state(k * PERIOD_NS, [0.0, 0.0])
    rec.answer(0, [0, 0], [1.0, 2.0, 3.0], labels=('a', 'b', 'c'))      # one too many
    rec.answer(PERIOD_NS, [0, 0], [1.0, 2.0], stamp=123)                # no such state
    rec.answer(2 * PERIOD_NS, [0, 0], [4.0, 5.0])
    rec.answer(3 * PERIOD_NS, [0, 0], [6.0])                            # one too few
    r = record_from_bag(rec.write())
    np.testing.assert_array_equal(r.currents, [[0, 0], [0, 0], [4, 5], [0, 0]])


def test_records_from_bags_labels_each_bag_by_its_folder_made_unique(tmp_path):
    first = write_run(tmp_path / 'a' / 'run')
    second = write_run(tmp_path / 'b' / 'run')
    other = write_run(tmp_path / 'other')
    records = records_from_bags([first, second, other])
    assert list(records) == ['run', 'run_2', 'other']
    assert records['run_2'].meta['source'] == str(second)


def test_records_from_no_bags_is_empty():
    assert records_from_bags([]) == {}


# -- what a record cannot be made of: one line naming the bag -------------------------------
def test_a_bag_without_joint_states(tmp_path):
    bag = string_bag(tmp_path / 'chatter')
    with pytest.raises(RunDataError, match='no joint_states topic; not a recording of the '
                                           'simulator') as info:
        record_from_bag(bag)
    assert one_line(info.value).startswith(str(bag))


def test_joint_states_without_joint_names(tmp_path):
    b = BagBuilder(tmp_path / 'bag')
    b.add('joint_states', 'sensor_msgs/msg/JointState', joint_state_cdr(0, (), []))
    with pytest.raises(RunDataError, match='joint_states has no messages with joint names') \
            as info:
        record_from_bag(b.write())
    assert one_line(info.value).startswith(str(tmp_path / 'bag'))


def test_an_empty_recording(tmp_path):
    # The recorder subscribed to joint_states but the simulator never published.
    b = BagBuilder(tmp_path / 'empty')
    b.types['/joint_states'] = 'sensor_msgs/msg/JointState'
    with pytest.raises(RunDataError, match='joint_states has no messages with joint names') \
            as info:
        record_from_bag(b.write())
    one_line(info.value)


@pytest.mark.parametrize('content', [b'', b'not a bag at all' * 10])
def test_a_file_that_is_not_a_bag(tmp_path, content):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    with pytest.raises(BagError) as info:
        record_from_bag(path)
    assert str(path) in one_line(info.value)


def test_compare_warns_of_the_arrays_whose_stamp_label_is_malformed(tmp_path, capsys):
    # Arrays whose stamp label does not parse are matched to no state; compare says so in one
    # line naming the bag and the topic, and compares the rest.
    from quad_msgs_tools.cli import compare
    rec = SimRecording(tmp_path / 'bad_stamp', JOINTS, LEGS, POWER)
    rec.info(SIM_INFO, GAIT_INFO)
    for k in range(N):
        ns = START_NS + k * PERIOD_NS
        rec.state(ns, theta_of(k), [0.5 * k] * 4, contacts=contacts_of(k),
                  energies=energies_of(k), stored_change=0.3 * k, residual=1e-9 * k)
        rec.answer(ns, [0.011 * k] * 4, [1.0, -1.0, 2.0, -2.0],
                   stamp='stamp=never' if k == 3 else None)
    bag = rec.write()
    assert compare.main([str(bag), '--out', str(tmp_path / 'out'), '--quiet']) == 0
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith(f'compare: warning: {bag}: /motor_currents: '
                                                   f'1 of {N} messages carry a stamp label')
    assert "'stamp=never'" in err and 'Traceback' not in err


# -- arrays matched by the protocol's stamp labels (bags written with rclpy's serializer) ----
MS = 1_000_000
LEG_JOINTS = ['leg_link1', 'leg_link2']


def _stamped_array(labels, values, stamp_label):
    msg = Float64MultiArray(data=[float(v) for v in values])
    msg.layout.dim = [MultiArrayDimension(label=name, size=1, stride=1) for name in labels]
    msg.layout.dim.append(MultiArrayDimension(label=stamp_label, size=0, stride=0))
    return msg


def _stamped_bag(path, currents, energy):
    with BagWriter(path, fsync=False) as w:
        for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                                 ('/motor_currents', 'std_msgs/msg/Float64MultiArray'),
                                 ('/energy', 'std_msgs/msg/Float64MultiArray')):
            w.add_topic(TopicMetadata(topic, type_name))
        for k in range(3):
            state = JointState(name=LEG_JOINTS, position=[0.1 * k, 0.0], velocity=[0.0, 0.0])
            state.header.stamp = stamp(2 * k * MS)
            w.write('/joint_states', serialize_message(state), 2 * k * MS + 1)
        for i, (label, values) in enumerate(currents):
            msg = _stamped_array(LEG_JOINTS, values, label)
            w.write('/motor_currents', serialize_message(msg), 10 * MS + i)
        for i, (label, value) in enumerate(energy):
            msg = _stamped_array(['drive_a', 'stored_change', 'power_balance_residual'],
                                 [value, 0.0, 0.0], label)
            w.write('/energy', serialize_message(msg), 4 * MS + 2 + i)
    return path


def test_arrays_are_matched_to_the_state_their_stamp_label_names(tmp_path):
    record = record_from_bag(_stamped_bag(tmp_path / 'bag',
                                          [('stamp=0.004000000', [1.0, 2.0])],
                                          [('stamp=0.002000000', 5.0)]))
    assert record.t.tolist() == [0.0, 0.002, 0.004]
    assert record.currents.tolist() == [[0.0, 0.0], [0.0, 0.0], [1.0, 2.0]]
    assert record.energies[:, 0].tolist() == [0.0, 5.0, 5.0]


def test_a_stamp_label_that_does_not_parse_names_no_state(tmp_path):
    # Not nine digits of nanoseconds: a lax reading would take 'stamp=0.2000000' for the state
    # at 2 ms, and 'stamp=x.1' would not be a number at all. Neither is matched to any state
    # (not even by log time); the rest of the bag reads as usual.
    record = record_from_bag(_stamped_bag(
        tmp_path / 'bag', [('stamp=0.2000000', [9.0, 9.0]), ('stamp=0.004000000', [1.0, 2.0])],
        [('stamp=x.1', 7.0), ('stamp=0.002000000', 5.0)]))
    assert record.currents.tolist() == [[0.0, 0.0], [0.0, 0.0], [1.0, 2.0]]
    assert record.energies[:, 0].tolist() == [0.0, 5.0, 5.0]
