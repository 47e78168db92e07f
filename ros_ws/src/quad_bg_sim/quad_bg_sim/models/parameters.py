"""
Parameter tables: the thesis tables and the project's added parameters, as flat dictionaries.

A table file has ``source`` and ``parameters``; nested groups flatten with underscores, so
``mu: {front: {link1: 2.1}}`` becomes ``mu_front_link1``.
"""

from pathlib import Path
from typing import Any, Mapping

import yaml

from ..config import config_path


class ParameterError(ValueError):
    """A parameter file that cannot be used; the message names the file and the key."""


def _flatten(prefix: str, value: Any, out: dict[str, float], source: str) -> None:
    if isinstance(value, Mapping):
        for key, sub in value.items():
            _flatten(f'{prefix}_{key}' if prefix else str(key), sub, out, source)
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{source}: parameter '{prefix}' is not a number ({value!r})")
    out[prefix] = float(value)


def load_table(path: str | Path) -> dict[str, float]:
    """
    Load one parameter table and return its flattened values.

    A bare file name is looked up in the package's config folder.
    :raises ParameterError: unreadable file, bad YAML, missing ``parameters``, non-numbers.
    """
    p = Path(path)
    if not p.exists() and p.parent == Path('.'):
        p = config_path(str(path))
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ParameterError(f'{p}: cannot read ({exc.strerror})') from None
    except yaml.YAMLError:
        raise ParameterError(f'{p}: not valid YAML') from None
    if not isinstance(doc, Mapping) or not isinstance(doc.get('parameters'), Mapping):
        raise ParameterError(f"{p}: expected a mapping with a 'parameters' mapping")
    out: dict[str, float] = {}
    _flatten('', doc['parameters'], out, str(p))
    return out


def merge_tables(*tables: Mapping[str, float],
                 overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """Merge tables left to right, then apply ``overrides`` (which must name known keys)."""
    merged: dict[str, float] = {}
    for table in tables:
        merged.update(table)
    for key, value in (overrides or {}).items():
        if key not in merged:
            raise ParameterError(f"unknown parameter '{key}' (known: {', '.join(sorted(merged))})")
        merged[key] = float(value)
    return merged
