"""The bag tools' defaults (``config/bag_tools.yaml``): where the file lives and what it holds."""

from dataclasses import dataclass, fields
import pathlib
from typing import Any

import yaml

from quad_gait.config import config_path

PACKAGE = 'quad_msgs_tools'
CONFIG_FILE = 'bag_tools.yaml'


@dataclass(frozen=True)
class RecordConfig:
    """Defaults of ``record`` (see config/bag_tools.yaml for the meaning of each)."""

    chunk_interval_s: float
    chunk_size_bytes: int
    compression: str
    max_bag_size_bytes: int
    max_bag_duration_s: float
    discovery_period_s: float
    queue_depth: int
    bags_root: str


@dataclass(frozen=True)
class PlayConfig:
    """Defaults of ``play`` (see config/bag_tools.yaml)."""

    rate: float
    clock_rate_hz: float
    delay_s: float
    queue_depth: int


def _section(data: dict, key: str, cls: type, path: pathlib.Path) -> Any:
    section = data.get(key)
    if not isinstance(section, dict):
        raise ValueError(f'{path}: no {key} mapping')
    values = {}
    for f in fields(cls):
        if f.name not in section:
            raise ValueError(f'{path}: {key}.{f.name} is missing')
        value = section[f.name]
        # YAML writes 1 for 1.0; a bool is an int to Python but never a valid number here.
        accepted = (int, float) if f.type is float else f.type
        if isinstance(value, bool) or not isinstance(value, accepted):
            raise ValueError(
                f'{path}: {key}.{f.name} must be a {f.type.__name__}, got {value!r}')
        values[f.name] = f.type(value)
    return cls(**values)


def load_config(path: str | pathlib.Path | None = None) -> tuple[RecordConfig, PlayConfig]:
    """
    Read the bag tools' defaults.

    :param path: the YAML file (default: config/bag_tools.yaml of the package, found by
        :func:`quad_gait.config.config_path`).
    :return: the record and play sections.
    :raises ValueError: the file is missing, not YAML, or a field is missing or mistyped;
        the message names the file.
    """
    path = pathlib.Path(path) if path is not None else config_path(CONFIG_FILE, PACKAGE)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise ValueError(f'{path}: cannot read: {exc.strerror}') from None
    except (yaml.YAMLError, UnicodeDecodeError):
        raise ValueError(f'{path}: not valid YAML') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping')
    return _section(data, 'record', RecordConfig, path), _section(data, 'play', PlayConfig, path)
