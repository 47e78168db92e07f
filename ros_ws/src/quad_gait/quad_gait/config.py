"""Where the package's YAML data lives: installed share directory or the source tree."""

import math
import pathlib

import yaml

PACKAGE = 'quad_gait'

_HERE = pathlib.Path(__file__).resolve().parent
# The source tree keeps config/ next to the Python package directory.
_SOURCE_CONFIG = _HERE.parent / 'config'
# Installed, this module is in <prefix>/lib/python3.X/site-packages/quad_gait and the data in
# <prefix>/share/quad_gait/config.
_PREFIX = _HERE.parents[3] if len(_HERE.parents) > 3 else _HERE
_PREFIX_CONFIG = _PREFIX / 'share' / PACKAGE / 'config'


def config_path(name: str) -> pathlib.Path:
    """
    Return the path of a file in the package's config directory.

    The installed ``share/quad_gait/config`` (found through the ament index) wins when the
    package is installed and holds the file; otherwise the source tree's ``config/`` is used,
    so the core also works from a plain checkout with ``PYTHONPATH=ros_ws/src/quad_gait``
    (and an installed copy whose prefix is not on AMENT_PREFIX_PATH uses its own share/).

    :param name: file name inside config/, e.g. ``'gaits.yaml'``.
    :return: the path (it may not exist if neither location has the file).
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        share = pathlib.Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError):
        # Not installed, or no AMENT_PREFIX_PATH: fall back to the checkout.
        share = None
    if share is not None:
        installed = share / 'config' / name
        if installed.is_file():
            return installed
    source = _SOURCE_CONFIG / name
    if not source.is_file() and (_PREFIX_CONFIG / name).is_file():
        # Installed but not on AMENT_PREFIX_PATH (setup.bash not sourced).
        return _PREFIX_CONFIG / name
    return source


def load_yaml(path: str | pathlib.Path) -> dict:
    """
    Read a YAML data file whose top level is a mapping.

    :param path: the file.
    :return: the parsed mapping.
    :raises ValueError: the file is missing, unreadable, not YAML or not a mapping; the
        message names the file.
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ValueError(f'{path}: cannot read: {exc.strerror or exc}') from None
    except UnicodeDecodeError:
        raise ValueError(f'{path}: not a UTF-8 text file') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' (line {where.line + 1})' if where is not None else ''
        raise ValueError(f'{path}: not valid YAML{line}') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: the top level must be a mapping')
    return data


def data_error(path: str | pathlib.Path, key: str, message: str) -> ValueError:
    """
    Build the one-line error for a bad entry of a data file.

    :param path: the file.
    :param key: dotted path of the bad key, e.g. ``'schedules.SF1.values'``.
    :param message: what is wrong with it.
    :return: the error to raise.
    """
    return ValueError(f'{path}: key {key!r}: {message}')


def check_keys(mapping: object, path: str | pathlib.Path, key: str,
               required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """
    Check that an entry is a mapping with the required keys and no unknown ones.

    Unknown keys are errors, not ignored: in reviewed data a misspelt key is a mistake.

    :param mapping: the entry.
    :param path: the file, for the message.
    :param key: dotted path of the entry, for the message.
    :param required: keys that must be present.
    :param optional: keys that may be present.
    :return: the entry, as a dict.
    :raises ValueError: naming the file and the key.
    """
    if not isinstance(mapping, dict):
        raise data_error(path, key, f'expected a mapping, got {type(mapping).__name__}')
    for name in required:
        if name not in mapping:
            raise data_error(path, f'{key}.{name}' if key else name, 'missing')
    for name in mapping:
        if name not in required and name not in optional:
            raise data_error(path, f'{key}.{name}' if key else str(name), 'unknown key')
    return mapping


def as_float(value: object, path: str | pathlib.Path, key: str,
             positive: bool = False, nonnegative: bool = False) -> float:
    """
    Read a finite real number from a data file entry.

    :param value: the entry.
    :param path: the file, for the message.
    :param key: dotted path of the entry, for the message.
    :param positive: require > 0.
    :param nonnegative: require >= 0.
    :return: the number.
    :raises ValueError: naming the file and the key.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise data_error(path, key, f'expected a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise data_error(path, key, f'expected a finite number, got {value!r}')
    if positive and number <= 0.0:
        raise data_error(path, key, f'must be positive, got {value!r}')
    if nonnegative and number < 0.0:
        raise data_error(path, key, f'must not be negative, got {value!r}')
    return number
