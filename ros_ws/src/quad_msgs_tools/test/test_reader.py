"""The reader: every malformed input gets its own one-line error; messages in log-time order."""

import io
import os
import pathlib
import sys

from mcap.writer import CompressionType, IndexType, Writer
import pytest

from quad_msgs_tools.errors import (
    BagError, IncompleteBagError, MetadataError, MissingMetadataError, NotAnMcapError,
    ProfileError, TruncatedHeaderError, UnknownMessageTypeError)
from quad_msgs_tools.metadata import TopicMetadata
from quad_msgs_tools.reader import BagReader, format_info
from quad_msgs_tools.writer import BagWriter

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bagfactory import cdr_string, foreign_mcap, string_bag  # noqa: E402,I100


def one_line(exc: BaseException) -> str:
    text = str(exc)
    assert '\n' not in text and text
    return text


@pytest.mark.parametrize('content, error, message', [
    (b'', TruncatedHeaderError, 'empty file'),
    (b'\x89MCA', TruncatedHeaderError, 'truncated inside the MCAP header'),
    (b'\x89MCAP0\r\n\x01\xff\x00\x00\x00\x00\x00\x00\x00ros2', TruncatedHeaderError,
     'truncated inside the MCAP header'),
    (os.urandom(4096), NotAnMcapError, 'bad magic'),
    (b'\x89MCAP0\r\n' + b'\x05' + bytes(40), NotAnMcapError, 'no MCAP header record'),
])
def test_malformed_files(tmp_path, content, error, message):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    with pytest.raises(error, match=message) as info:
        BagReader(path)
    assert str(path) in one_line(info.value)


def test_wrong_profile(tmp_path):
    path = foreign_mcap(tmp_path / 'x.mcap', profile='')
    with pytest.raises(ProfileError, match="profile is '', not a ROS 2 bag") as info:
        BagReader(path)
    one_line(info.value)


@pytest.mark.parametrize('schema, message', [
    (None, 'has no schema'),
    (('foxglove.Log', 'protobuf'), "encoded as 'protobuf'"),
    (('NotAType', 'ros2msg'), "unknown message type 'NotAType'"),
])
def test_unknown_message_types(tmp_path, schema, message):
    path = foreign_mcap(tmp_path / 'x.mcap', schema=schema)
    with pytest.raises(UnknownMessageTypeError, match=message) as info:
        BagReader(path)
    one_line(info.value)


def test_non_cdr_channel(tmp_path):
    path = foreign_mcap(tmp_path / 'x.mcap', encoding='json')
    with pytest.raises(BagError, match="encoded as 'json', not cdr"):
        BagReader(path)


def test_unfinished_file_asks_for_repair(tmp_path):
    bag = string_bag(tmp_path / 'run')
    path = bag / 'run_0.mcap'
    data = path.read_bytes()
    path.write_bytes(data[:len(data) - 100])
    with pytest.raises(IncompleteBagError, match=f'no footer.*run: repair {bag}') as info:
        BagReader(bag)
    one_line(info.value)


def test_directory_problems(tmp_path):
    bag = string_bag(tmp_path / 'run')
    os.unlink(bag / 'metadata.yaml')
    with pytest.raises(MissingMetadataError, match='no metadata.yaml .*repair') as info:
        BagReader(bag)
    one_line(info.value)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    with pytest.raises(MetadataError, match='not valid YAML'):
        BagReader(bag)
    (bag / 'metadata.yaml').write_text('something_else: 1\n')
    with pytest.raises(MetadataError, match='no rosbag2_bagfile_information'):
        BagReader(bag)
    with pytest.raises(BagError, match='no such file or directory'):
        BagReader(tmp_path / 'missing')


def test_listed_file_missing(tmp_path):
    bag = string_bag(tmp_path / 'run')
    os.rename(bag / 'run_0.mcap', bag / 'moved.mcap')
    with pytest.raises(BagError, match='run_0.mcap: listed in metadata.yaml but missing'):
        BagReader(bag)


def test_a_single_file_reads_without_metadata_yaml(tmp_path):
    bag = string_bag(tmp_path / 'run', times=(5, 9))
    os.unlink(bag / 'metadata.yaml')
    reader = BagReader(bag / 'run_0.mcap')
    assert reader.metadata.message_count == 2
    assert (reader.metadata.starting_time_ns, reader.metadata.duration_ns) == (5, 4)
    assert reader.topics == {'/a': 'std_msgs/msg/String'}


def test_messages_merge_across_files_in_log_time_order(tmp_path):
    bag = tmp_path / 'merge'
    with BagWriter(bag, fsync=False, max_file_duration_ns=30, chunk_size=64) as w:
        w.add_topic(TopicMetadata('/a', 'std_msgs/msg/String'))
        w.add_topic(TopicMetadata('/b', 'std_msgs/msg/String'))
        # Receive order is not log-time order at the edges (two receiving threads).
        for t, topic in [(10, '/a'), (12, '/b'), (11, '/a'), (25, '/b'), (20, '/a'),
                         (41, '/b'), (40, '/a'), (70, '/b'), (65, '/a')]:
            w.write(topic, cdr_string(f'{topic}{t}'), t)
    reader = BagReader(bag)
    assert len(reader.summaries) > 1
    got = [(m.log_time, m.topic) for m in reader.messages()]
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    assert len(got) == 9
    assert [m.log_time for m in reader.messages(topics=['/b'])] == [12, 25, 41, 70]
    assert [m.log_time for m in reader.messages(start_ns=20, end_ns=41)] == [20, 25, 40]


def test_info_text_lists_every_topic(tmp_path):
    bag = string_bag(tmp_path / 'run', times=(1_700_000_000_000_000_000,
                                              1_700_000_002_500_000_000))
    text = format_info(BagReader(bag))
    assert 'Files:             run_0.mcap' in text
    assert 'Duration:          2.500000000s' in text
    assert 'Messages:          2' in text
    assert 'Topic: /a | Type: std_msgs/msg/String | Count: 2 | Serialization Format: cdr' in text
    assert 'Nov 14 2023 22:13:20.000 UTC' in text


def test_in_memory_check_of_a_bag_written_by_mcap_writer(tmp_path):
    # A ros2-profile file written by another library reads fine: no dependence on our layout.
    path = foreign_mcap(tmp_path / 'other.mcap')
    reader = BagReader(path)
    [m] = list(reader.messages())
    expected = ('/a', 'std_msgs/msg/String', 5, cdr_string('x'))
    assert (m.topic, m.type_name, m.log_time, m.data) == expected
    assert io.BytesIO(m.data).read(4) == b'\x00\x01\x00\x00'


@pytest.mark.parametrize('indexes', [IndexType.ALL, IndexType.CHUNK, IndexType.NONE])
def test_files_with_and_without_message_indexes_read_alike(tmp_path, indexes):
    path = tmp_path / 'x.mcap'
    with open(path, 'wb') as f:
        w = Writer(f, index_types=indexes, chunk_size=100, compression=CompressionType.LZ4)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
        a, b = w.register_channel('/a', 'cdr', sid), w.register_channel('/b', 'cdr', sid)
        for i, t in enumerate([30, 10, 20, 60, 40, 50, 50, 70]):
            w.add_message(a if i % 2 else b, t, cdr_string(str(i)), t)
        w.finish()
    reader = BagReader(path)
    got = [(m.log_time, m.topic, m.data) for m in reader.messages()]
    assert [t for t, _, _ in got] == [10, 20, 30, 40, 50, 50, 60, 70]
    assert [d for t, _, d in got if t == 50] == [cdr_string('5'), cdr_string('6')]  # file order
    assert [t for t, _, _ in (
        (m.log_time, m.topic, m.data) for m in reader.messages(topics=['/a'], start_ns=20))] \
        == [50, 60, 70]
