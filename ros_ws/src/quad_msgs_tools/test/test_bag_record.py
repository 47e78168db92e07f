"""A bag read into a run record: arrays matched to their states by the protocol's stamp labels."""

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from quad_gait.protocol import stamp
from quad_msgs_tools.bag_record import record_from_bag
from quad_msgs_tools.metadata import TopicMetadata
from quad_msgs_tools.writer import BagWriter

MS = 1_000_000
JOINTS = ['leg_link1', 'leg_link2']


def _array(labels, values, stamp_label):
    msg = Float64MultiArray(data=[float(v) for v in values])
    msg.layout.dim = [MultiArrayDimension(label=name, size=1, stride=1) for name in labels]
    msg.layout.dim.append(MultiArrayDimension(label=stamp_label, size=0, stride=0))
    return msg


def _bag(path, currents, energy):
    with BagWriter(path, fsync=False) as w:
        for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                                 ('/motor_currents', 'std_msgs/msg/Float64MultiArray'),
                                 ('/energy', 'std_msgs/msg/Float64MultiArray')):
            w.add_topic(TopicMetadata(topic, type_name))
        for k in range(3):
            state = JointState(name=JOINTS, position=[0.1 * k, 0.0], velocity=[0.0, 0.0])
            state.header.stamp = stamp(2 * k * MS)
            w.write('/joint_states', serialize_message(state), 2 * k * MS + 1)
        for i, (label, values) in enumerate(currents):
            w.write('/motor_currents', serialize_message(_array(JOINTS, values, label)),
                    10 * MS + i)
        for i, (label, value) in enumerate(energy):
            msg = _array(['drive_a', 'stored_change', 'power_balance_residual'],
                         [value, 0.0, 0.0], label)
            w.write('/energy', serialize_message(msg), 4 * MS + 2 + i)
    return path


def test_arrays_are_matched_to_the_state_their_stamp_label_names(tmp_path):
    record = record_from_bag(_bag(tmp_path / 'bag', [('stamp=0.004000000', [1.0, 2.0])],
                                  [('stamp=0.002000000', 5.0)]))
    assert record.t.tolist() == [0.0, 0.002, 0.004]
    assert record.currents.tolist() == [[0.0, 0.0], [0.0, 0.0], [1.0, 2.0]]
    assert record.energies[:, 0].tolist() == [0.0, 5.0, 5.0]


def test_a_stamp_label_that_does_not_parse_names_no_state(tmp_path):
    # Not nine digits of nanoseconds: a lax reading would take 'stamp=0.2000000' for the state
    # at 2 ms, and 'stamp=x.1' would not be a number at all. Neither is matched to any state
    # (not even by log time); the rest of the bag reads as usual.
    record = record_from_bag(_bag(
        tmp_path / 'bag', [('stamp=0.2000000', [9.0, 9.0]), ('stamp=0.004000000', [1.0, 2.0])],
        [('stamp=x.1', 7.0), ('stamp=0.002000000', 5.0)]))
    assert record.currents.tolist() == [[0.0, 0.0], [0.0, 0.0], [1.0, 2.0]]
    assert record.energies[:, 0].tolist() == [0.0, 5.0, 5.0]
