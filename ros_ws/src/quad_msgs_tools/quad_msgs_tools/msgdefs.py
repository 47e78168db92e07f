"""
Message definitions as rosbag2 stores them: schema text and type description hash.

rosbag2's mcap storage plugin (Jazzy) stores, for each message type, the text of its ``.msg``
file followed by every message type it depends on, each once, each after a separator line of
80 ``=`` and a line ``MSG: pkg/Type``. Dependencies are the non-primitive field types of a
``.msg`` file, taken in sorted order and expanded depth first; a type already written is not
written again. When a type has no ``.msg`` file, the plugin falls back to ``.idl`` files
(``IDL: pkg/msg/Type`` separators, the root one included). The files are found in the
``share/<pkg>/msg`` directories of the ament prefixes (``AMENT_PREFIX_PATH``); the virtual
environment's own prefix is searched last because this workspace installs the message
packages from PyPI into it.

The type description hash (``RIHS01_...``) is the one rosidl generated into the
``share/<pkg>/msg/<Type>.json`` type description file; it equals what rclpy reports in a
publisher's endpoint info.
"""

from dataclasses import dataclass
import functools
import json
import os
import pathlib
import re
import sys

from quad_msgs_tools.errors import UnknownMessageTypeError

SEPARATOR = '=' * 80 + '\n'

# A type name as a schema or a graph query spells it: pkg/Type or pkg/msg/Type.
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# The type of a field (or constant) at the start of a .msg line, as rosbag2 scans for it.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))
_MAX_DEPTH = 50


@dataclass(frozen=True)
class MessageDefinition:
    """
    A schema as the ros2 MCAP profile stores it.

    :param type_name: ``pkg/msg/Type``.
    :param encoding: ``ros2msg`` or ``ros2idl``.
    :param text: the concatenated definition text.
    """

    type_name: str
    encoding: str
    text: str


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` (or ``pkg/Type``) into package, interface folder and type.

    :param type_name: the type name.
    :return: ``(package, folder, type)``, the folder defaulting to ``msg``.
    :raises UnknownMessageTypeError: the name does not have that form.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise UnknownMessageTypeError(
            f"message type '{type_name}' is not of the form pkg/msg/Type")
    package, folder, name = match.groups()
    return package, folder or 'msg', name


def normalize_type_name(type_name: str) -> str:
    """
    Return the ``pkg/msg/Type`` spelling of a type name.

    :param type_name: ``pkg/Type`` or ``pkg/msg/Type``.
    :return: ``pkg/msg/Type``.
    """
    package, folder, name = split_type_name(type_name)
    return f'{package}/{folder}/{name}'


def prefix_path() -> tuple[pathlib.Path, ...]:
    """
    Return the install prefixes searched for interface files, in search order.

    :return: the ``AMENT_PREFIX_PATH`` entries, then the Python environment's prefix.
    """
    prefixes = [pathlib.Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if p]
    venv = pathlib.Path(sys.prefix)
    if venv not in prefixes:
        prefixes.append(venv)
    return tuple(prefixes)


def package_share_directory(package: str, prefixes: tuple[pathlib.Path, ...]) -> pathlib.Path:
    """
    Find ``share/<package>`` the way the ament index does.

    :param package: the package name.
    :param prefixes: install prefixes, searched in order.
    :return: the share directory.
    :raises UnknownMessageTypeError: no prefix holds the package.
    """
    for prefix in prefixes:
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        if marker.is_file():
            return prefix / 'share' / package
    # Packages installed without the index marker (plain pip) still have share/<pkg>/msg.
    for prefix in prefixes:
        if (prefix / 'share' / package).is_dir():
            return prefix / 'share' / package
    raise UnknownMessageTypeError(f"package '{package}' is not installed (no share/{package})")


def _read_interface(identifier: str, extension: str,
                    prefixes: tuple[pathlib.Path, ...]) -> str | None:
    package, folder, name = split_type_name(identifier)
    try:
        share = package_share_directory(package, prefixes)
    except UnknownMessageTypeError:
        return None
    path = share / folder / (name + extension)
    try:
        # newline='' keeps the file's bytes: rosbag2 copies the text verbatim.
        with open(path, encoding='utf-8', newline='') as stream:
            return stream.read()
    except OSError:
        return None


def msg_dependencies(text: str, package: str) -> list[str]:
    """
    List the message types a ``.msg`` text refers to, as rosbag2 finds them.

    :param text: the ``.msg`` file text.
    :param package: the package of that file, for unqualified type names.
    :return: the dependency names (``pkg/Type`` as written, or ``package/Type``), sorted.
    """
    found = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        found.add(name if '/' in name else f'{package}/{name}')
    return sorted(found)


def idl_dependencies(text: str) -> list[str]:
    """
    List the ``.idl`` files an IDL text includes.

    :param text: the ``.idl`` file text.
    :return: the included names without ``.idl``, sorted.
    """
    return sorted({m.group(1) for m in _IDL_INCLUDE.finditer(text)})


class _NotFound(Exception):
    pass


def _full_text(root: str, extension: str, prefixes: tuple[pathlib.Path, ...]) -> str:
    seen: set[str] = set()
    tag = 'MSG: ' if extension == '.msg' else 'IDL: '

    def expand(identifier: str, depth: int) -> str:
        if depth <= 0:
            raise UnknownMessageTypeError(
                f"message type '{root}': dependencies nest deeper than {_MAX_DEPTH}")
        text = _read_interface(identifier, extension, prefixes)
        if text is None:
            raise _NotFound(identifier)
        if extension == '.msg':
            deps = msg_dependencies(text, split_type_name(identifier)[0])
        else:
            deps = idl_dependencies(text)
        result = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                result += '\n' + SEPARATOR + tag + dep + '\n' + expand(dep, depth - 1)
        return result

    body = expand(root, _MAX_DEPTH)
    return body if extension == '.msg' else SEPARATOR + tag + root + '\n' + body


@functools.lru_cache(maxsize=256)
def _cached_definition(type_name: str, prefixes: tuple[pathlib.Path, ...]) -> MessageDefinition:
    try:
        return MessageDefinition(type_name, 'ros2msg', _full_text(type_name, '.msg', prefixes))
    except _NotFound as exc:
        missing = exc.args[0]
    try:
        return MessageDefinition(type_name, 'ros2idl', _full_text(type_name, '.idl', prefixes))
    except _NotFound:
        # Name what stopped the .msg expansion: the type itself or one of its dependencies.
        detail = '' if missing == type_name else f' (its dependency {missing} is missing)'
        raise UnknownMessageTypeError(
            f"message type '{type_name}' has no .msg or .idl definition installed{detail}"
        ) from None


def message_definition(type_name: str) -> MessageDefinition:
    """
    Build the schema rosbag2 writes for a message type.

    :param type_name: ``pkg/msg/Type`` (``pkg/Type`` is accepted).
    :return: the definition, encoding ``ros2msg`` (or ``ros2idl`` when only IDL exists).
    :raises UnknownMessageTypeError: malformed name, or no definition installed.
    """
    return _cached_definition(normalize_type_name(type_name), prefix_path())


@functools.lru_cache(maxsize=256)
def _cached_hash(type_name: str, prefixes: tuple[pathlib.Path, ...]) -> str:
    package, folder, name = split_type_name(type_name)
    path = package_share_directory(package, prefixes) / folder / (name + '.json')
    try:
        with open(path, encoding='utf-8') as stream:
            hashes = json.load(stream)['type_hashes']
    except (OSError, ValueError, KeyError, TypeError):
        raise UnknownMessageTypeError(
            f"message type '{type_name}' has no readable type description ({path})") from None
    for entry in hashes:
        if isinstance(entry, dict) and entry.get('type_name') == type_name:
            return str(entry['hash_string'])
    raise UnknownMessageTypeError(f"{path} has no type hash for '{type_name}'")


def type_description_hash(type_name: str) -> str:
    """
    Return the RIHS01 type description hash of a message type.

    :param type_name: ``pkg/msg/Type`` (``pkg/Type`` is accepted).
    :return: e.g. ``'RIHS01_a13e...'``.
    :raises UnknownMessageTypeError: malformed name, or no type description installed.
    """
    return _cached_hash(normalize_type_name(type_name), prefix_path())
