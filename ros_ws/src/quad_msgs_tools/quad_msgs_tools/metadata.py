"""
rosbag2 bag metadata (``metadata.yaml``, version 9) as data, and its YAML form.

The same mapping, without the ``rosbag2_bagfile_information`` root key, is what rosbag2's
mcap plugin stores in each file's ``rosbag2`` metadata record (key ``serialized_metadata``).
Times are integer nanoseconds, as rosbag2 writes them.
"""

from dataclasses import dataclass, field, replace
import os
import pathlib
from typing import Any

import yaml

from quad_msgs_tools.errors import MetadataError, MissingMetadataError
from quad_msgs_tools.qos import load_profiles, QosProfile

VERSION = 9
METADATA_FILE = 'metadata.yaml'
ROOT_KEY = 'rosbag2_bagfile_information'


@dataclass(frozen=True)
class TopicMetadata:
    """
    One recorded topic.

    :param name: fully qualified topic name, e.g. ``/joint_states``.
    :param type_name: ``pkg/msg/Type`` (rosbag2's ``type``).
    :param serialization_format: ``cdr``.
    :param offered_qos_profiles: the QoS its publishers offered.
    :param type_description_hash: ``RIHS01_...`` (empty if unknown).
    """

    name: str
    type_name: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ''


@dataclass(frozen=True)
class TopicInformation:
    """A topic and how many messages the bag holds on it."""

    topic_metadata: TopicMetadata
    message_count: int = 0


@dataclass(frozen=True)
class FileInformation:
    """One storage file of the bag (path relative to the bag directory)."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


@dataclass(frozen=True)
class BagMetadata:
    """Everything rosbag2 reads from ``metadata.yaml``."""

    storage_identifier: str = 'mcap'
    duration_ns: int = 0
    starting_time_ns: int = 0
    message_count: int = 0
    topics_with_message_count: tuple[TopicInformation, ...] = ()
    compression_format: str = ''
    compression_mode: str = ''
    relative_file_paths: tuple[str, ...] = ()
    files: tuple[FileInformation, ...] = ()
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = 'jazzy'
    version: int = VERSION

    def topic(self, name: str) -> TopicInformation | None:
        """
        Return the entry of a topic.

        :param name: the topic name.
        :return: the entry, or None.
        """
        return next((t for t in self.topics_with_message_count
                     if t.topic_metadata.name == name), None)

    def with_counts(self, counts: dict[str, int]) -> 'BagMetadata':
        """
        Return a copy whose per-topic counts are replaced.

        :param counts: topic name -> message count (missing topics count 0).
        :return: the copy.
        """
        topics = tuple(replace(t, message_count=counts.get(t.topic_metadata.name, 0))
                       for t in self.topics_with_message_count)
        return replace(self, topics_with_message_count=topics)


def to_dict(meta: BagMetadata) -> dict[str, Any]:
    """
    Return the metadata mapping in rosbag2's key order.

    :param meta: the metadata.
    :return: the mapping (without the root key).
    """
    return {
        'version': meta.version,
        'storage_identifier': meta.storage_identifier,
        'duration': {'nanoseconds': meta.duration_ns},
        'starting_time': {'nanoseconds_since_epoch': meta.starting_time_ns},
        'message_count': meta.message_count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.topic_metadata.name,
                    'type': t.topic_metadata.type_name,
                    'serialization_format': t.topic_metadata.serialization_format,
                    'offered_qos_profiles': [
                        p.to_dict() for p in t.topic_metadata.offered_qos_profiles],
                    'type_description_hash': t.topic_metadata.type_description_hash,
                },
                'message_count': t.message_count,
            }
            for t in meta.topics_with_message_count
        ],
        'compression_format': meta.compression_format,
        'compression_mode': meta.compression_mode,
        'relative_file_paths': list(meta.relative_file_paths),
        'files': [
            {
                'path': f.path,
                'starting_time': {'nanoseconds_since_epoch': f.starting_time_ns},
                'duration': {'nanoseconds': f.duration_ns},
                'message_count': f.message_count,
            }
            for f in meta.files
        ],
        # rosbag2 writes an empty map as a YAML null.
        'custom_data': dict(meta.custom_data) or None,
        'ros_distro': meta.ros_distro,
    }


class _Dumper(yaml.SafeDumper):
    """Indent block sequences inside mappings, as yaml-cpp (and so rosbag2) does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def _dump(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 16)


def serialized_metadata(meta: BagMetadata) -> str:
    """
    Return the YAML stored in the MCAP ``rosbag2`` metadata record.

    :param meta: the metadata.
    :return: YAML text without the root key.
    """
    return _dump(to_dict(meta))


def dump_yaml(meta: BagMetadata) -> str:
    """
    Return the text of ``metadata.yaml``.

    :param meta: the metadata.
    :return: YAML text with the ``rosbag2_bagfile_information`` root key.
    """
    return _dump({ROOT_KEY: to_dict(meta)})


def write_metadata_file(bag_dir: str | os.PathLike, meta: BagMetadata) -> pathlib.Path:
    """
    Write ``metadata.yaml`` atomically (a reader never sees a half-written file).

    :param bag_dir: the bag directory.
    :param meta: the metadata.
    :return: the path written.
    :raises OSError: the file cannot be written.
    """
    path = pathlib.Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as stream:
        stream.write(dump_yaml(meta))
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return path


def _get(data: dict, key: str, kind: type | tuple, where: str) -> Any:
    if key not in data:
        raise MetadataError(f'{where}: missing field {key}')
    value = data[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is int):
        raise MetadataError(f'{where}: field {key} has the wrong type ({value!r})')
    return value


def _ns(data: dict, key: str, inner: str, where: str) -> int:
    value = _get(data, key, dict, where)
    return int(_get(value, inner, int, f'{where}: {key}'))


def from_dict(data: Any, where: str = 'metadata') -> BagMetadata:
    """
    Read a metadata mapping (without root key) of version 1 to 9.

    :param data: the parsed YAML.
    :param where: names the source in error messages.
    :return: the metadata.
    :raises MetadataError: a required field is missing or malformed.
    """
    if not isinstance(data, dict):
        raise MetadataError(f'{where}: expected a mapping')
    version = _get(data, 'version', int, where)
    if version > VERSION:
        raise MetadataError(f'{where}: version {version} is newer than {VERSION}')
    topics = []
    for i, entry in enumerate(_get(data, 'topics_with_message_count', list, where)):
        at = f'{where}: topics_with_message_count[{i}]'
        if not isinstance(entry, dict):
            raise MetadataError(f'{at}: expected a mapping')
        tm = _get(entry, 'topic_metadata', dict, at)
        qos_data = tm.get('offered_qos_profiles', []) if version >= 4 else []
        try:
            profiles = load_profiles(qos_data)
        except ValueError as exc:
            raise MetadataError(f'{at}: {exc}') from None
        topics.append(TopicInformation(
            TopicMetadata(
                name=_get(tm, 'name', str, at), type_name=_get(tm, 'type', str, at),
                serialization_format=_get(tm, 'serialization_format', str, at),
                offered_qos_profiles=profiles,
                type_description_hash=(str(tm.get('type_description_hash') or '')
                                       if version >= 7 else '')),
            message_count=_get(entry, 'message_count', int, at)))
    files = []
    for i, entry in enumerate(data.get('files') or []):
        at = f'{where}: files[{i}]'
        if not isinstance(entry, dict):
            raise MetadataError(f'{at}: expected a mapping')
        files.append(FileInformation(
            path=_get(entry, 'path', str, at),
            starting_time_ns=_ns(entry, 'starting_time', 'nanoseconds_since_epoch', at),
            duration_ns=_ns(entry, 'duration', 'nanoseconds', at),
            message_count=_get(entry, 'message_count', int, at)))
    custom = data.get('custom_data') or {}
    if not isinstance(custom, dict):
        raise MetadataError(f'{where}: custom_data is not a mapping')
    paths = _get(data, 'relative_file_paths', list, where)
    if not all(isinstance(p, str) for p in paths):
        raise MetadataError(f'{where}: relative_file_paths must be strings')
    return BagMetadata(
        version=version,
        storage_identifier=_get(data, 'storage_identifier', str, where),
        duration_ns=_ns(data, 'duration', 'nanoseconds', where),
        starting_time_ns=_ns(data, 'starting_time', 'nanoseconds_since_epoch', where),
        message_count=_get(data, 'message_count', int, where),
        topics_with_message_count=tuple(topics),
        compression_format=str(data.get('compression_format') or ''),
        compression_mode=str(data.get('compression_mode') or ''),
        relative_file_paths=tuple(paths),
        files=tuple(files),
        custom_data={str(k): str(v) for k, v in custom.items()},
        ros_distro=str(data.get('ros_distro') or ''))


def parse_yaml(text: str, where: str) -> BagMetadata:
    """
    Parse ``metadata.yaml`` text (with its root key).

    :param text: the file text.
    :param where: the file, for error messages.
    :return: the metadata.
    :raises MetadataError: not YAML, no root key, or malformed fields.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        raise MetadataError(f'{where}: not valid YAML') from None
    if not isinstance(data, dict) or ROOT_KEY not in data:
        raise MetadataError(f'{where}: no {ROOT_KEY} mapping')
    return from_dict(data[ROOT_KEY], where)


def read_metadata_file(bag_dir: str | os.PathLike) -> BagMetadata:
    """
    Read a bag directory's ``metadata.yaml``.

    :param bag_dir: the bag directory.
    :return: the metadata.
    :raises MissingMetadataError: the file does not exist.
    :raises MetadataError: it cannot be read or is malformed.
    """
    path = pathlib.Path(bag_dir) / METADATA_FILE
    if not path.is_file():
        raise MissingMetadataError(
            f'{bag_dir}: no {METADATA_FILE} (was the recorder killed? run: repair {bag_dir})')
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise MetadataError(f'{path}: cannot read: {getattr(exc, "strerror", exc)}') from None
    return parse_yaml(text, str(path))
