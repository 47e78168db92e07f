"""metadata.yaml version 9: every field rosbag2 reads, written and parsed back exactly."""

import pytest
import yaml

from quad_msgs_tools.errors import MetadataError, MissingMetadataError
from quad_msgs_tools.metadata import (
    BagMetadata, dump_yaml, FileInformation, from_dict, parse_yaml, read_metadata_file,
    serialized_metadata, TopicInformation, TopicMetadata, write_metadata_file)
from quad_msgs_tools.qos import QosProfile


META = BagMetadata(
    duration_ns=2_000_000_000, starting_time_ns=1_700_000_000_000_000_000, message_count=3,
    topics_with_message_count=(TopicInformation(TopicMetadata(
        '/joint_states', 'sensor_msgs/msg/JointState', 'cdr', (QosProfile(),), 'RIHS01_aa'), 3),),
    relative_file_paths=('run_0.mcap',),
    files=(FileInformation('run_0.mcap', 1_700_000_000_000_000_000, 2_000_000_000, 3),),
    custom_data={'robot': 'quad'})


def test_layout_has_every_version_9_field_in_rosbag2_order():
    data = yaml.safe_load(dump_yaml(META))
    info = data['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['duration'] == {'nanoseconds': 2_000_000_000}
    assert info['starting_time'] == {'nanoseconds_since_epoch': 1_700_000_000_000_000_000}
    tm = info['topics_with_message_count'][0]['topic_metadata']
    assert list(tm) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                        'type_description_hash']
    assert tm['offered_qos_profiles'][0]['reliability'] == 'reliable'
    start = {'nanoseconds_since_epoch': 1_700_000_000_000_000_000}
    assert info['files'][0] == {'path': 'run_0.mcap', 'starting_time': start,
                                'duration': {'nanoseconds': 2_000_000_000}, 'message_count': 3}
    assert '\n    - topic_metadata:' in dump_yaml(META)     # sequences indented like yaml-cpp


def test_round_trip(tmp_path):
    write_metadata_file(tmp_path, META)
    assert read_metadata_file(tmp_path) == META
    assert from_dict(yaml.safe_load(serialized_metadata(META))) == META
    empty = BagMetadata()
    assert yaml.safe_load(dump_yaml(empty))['rosbag2_bagfile_information']['custom_data'] is None
    assert parse_yaml(dump_yaml(empty), 'x') == empty


def test_older_versions_read_with_defaults():
    data = yaml.safe_load(serialized_metadata(META))
    data['version'] = 3
    for key in ('files', 'custom_data', 'ros_distro'):
        del data[key]
    data['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'] = 'junk'
    meta = from_dict(data)
    assert meta.files == () and meta.custom_data == {}
    assert meta.topics_with_message_count[0].topic_metadata.offered_qos_profiles == ()
    assert meta.topics_with_message_count[0].topic_metadata.type_description_hash == ''


@pytest.mark.parametrize('edit, message', [
    (lambda d: d.pop('message_count'), 'missing field message_count'),
    (lambda d: d.update(version=10), 'version 10 is newer than 9'),
    (lambda d: d.update(duration={'seconds': 1}), 'duration: missing field nanoseconds'),
    (lambda d: d['topics_with_message_count'][0].update(message_count='many'),
     r'topics_with_message_count\[0\]: field message_count has the wrong type'),
    (lambda d: d.update(message_count=True), 'field message_count has the wrong type'),
    (lambda d: d['topics_with_message_count'][0]['topic_metadata'].update(
        offered_qos_profiles=[{'history': 'keep_last'}]), 'missing field depth'),
])
def test_malformed(edit, message):
    data = yaml.safe_load(serialized_metadata(META))
    edit(data)
    with pytest.raises(MetadataError, match=message):
        from_dict(data, 'metadata.yaml')


def test_missing_file(tmp_path):
    with pytest.raises(MissingMetadataError, match='run: repair'):
        read_metadata_file(tmp_path)
