"""
Where the packages' YAML data live, and how the data files are read.

:func:`config_path` is the one rule for all three packages (quad_gait, quad_bg_sim,
quad_msgs_tools): their data files are in ``config/`` next to the Python package in a source
checkout and in ``share/<package>/config`` once installed.
"""

import importlib.util
import math
import pathlib

import yaml

PACKAGE = 'quad_gait'


def config_path(name: str, package: str = PACKAGE) -> pathlib.Path:
    """
    Return the path of a file in a package's config directory.

    In order, the first that holds the file: the installed ``share/<package>/config`` found
    through the ament index; the source tree's ``config/`` next to the Python package
    (a plain checkout, e.g. ``PYTHONPATH=ros_ws/src/quad_gait``); the ``share/`` of the prefix
    the package is installed in (installed, but the prefix is not on AMENT_PREFIX_PATH:
    setup.bash not sourced). If none holds it, the source tree's path.

    :param name: file name inside config/, e.g. ``'gaits.yaml'``.
    :param package: the package whose data it is (its Python package has the same name).
    :return: the path (it may not exist if no location has the file).
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        share = pathlib.Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):
        # Not installed, or no AMENT_PREFIX_PATH: fall back to the package's own tree.
        share = None
    if share is not None:
        installed = share / 'config' / name
        if installed.is_file():
            return installed
    here = _package_directory(package)
    if here is None:
        return (share if share is not None else pathlib.Path(package)) / 'config' / name
    # The source tree keeps config/ next to the Python package directory.
    source = here.parent / 'config' / name
    # Installed, the Python package is in <prefix>/lib/python3.X/site-packages/<package> and
    # the data in <prefix>/share/<package>/config.
    if not source.is_file() and len(here.parents) > 3:
        prefixed = here.parents[3] / 'share' / package / 'config' / name
        if prefixed.is_file():
            return prefixed
    return source


def _package_directory(package: str) -> pathlib.Path | None:
    # The directory of the Python package ``package`` that an import would find (found, not
    # imported: the data of a higher package may be looked up without importing it).
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return pathlib.Path(list(spec.submodule_search_locations)[0]).resolve()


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
