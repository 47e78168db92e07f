"""
Parameter tables: the thesis tables and the project's added parameters, as flat dictionaries.

A table file has ``source`` and ``parameters``; nested groups flatten with underscores, so
``mu: {front: {link1: 2.1}}`` becomes ``mu_front_link1``.

Every parameter has a physical range (config/parameter_ranges.yaml, with its unit and a short
description): a file may name only parameters listed there, and a value outside its range (or
not finite) is refused with one line naming the parameter, the value, the range and the source.
"""

from dataclasses import dataclass
import difflib
from fnmatch import fnmatchcase
from functools import lru_cache
import math
from pathlib import Path
import re
from typing import Any, Iterable, Mapping

import yaml

from quad_gait.config import config_path


RANGES_FILE = 'parameter_ranges.yaml'
_INTERVAL = re.compile(r'^\s*([\[(])\s*([^,\s]+)\s*,\s*([^,\s]+)\s*([\])])\s*$')


class ParameterError(ValueError):
    """A parameter file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class ParameterRange:
    """
    The physical range of one parameter (or of the parameters a pattern names).

    :param pattern: parameter name, or an fnmatch pattern (``K_m_*_link[12]``).
    :param low: lowest value (``-inf``: unbounded); ``low_open``: the bound itself excluded.
    :param high: highest value (``inf``: unbounded); ``high_open``: the bound itself excluded.
    :param unit: SI unit.
    :param description: what the parameter is.
    """

    pattern: str
    low: float
    high: float
    low_open: bool
    high_open: bool
    unit: str
    description: str

    def contains(self, value: float) -> bool:
        """Return whether ``value`` is finite and inside the range."""
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def text(self) -> str:
        """Return the range as the ranges file writes it, with the unit: ``(0, inf) kg``."""
        return (f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.high_open else ']'} {self.unit}")


def parse_range(pattern: str, text: str, unit: str = '', description: str = '') -> \
        ParameterRange:
    """
    Parse an interval ``'(0, inf)'``, ``'[0, 1]'``, ``'[-1.5, 1.5)'``.

    :raises ParameterError: not an interval of two numbers, low above high.
    """
    m = _INTERVAL.match(str(text))
    try:
        if m is None:
            raise ValueError
        low, high = float(m.group(2)), float(m.group(3))
        if math.isnan(low) or math.isnan(high) or low > high:
            raise ValueError
    except ValueError:
        raise ParameterError(f"{RANGES_FILE}: parameter '{pattern}': range {text!r} is not an"
                             " interval like '(0, inf)' or '[0, 1]'") from None
    return ParameterRange(pattern, low, high, m.group(1) == '(', m.group(4) == ')',
                          str(unit), str(description))


@lru_cache(maxsize=4)
def load_ranges(path: str | None = None) -> tuple[ParameterRange, ...]:
    """
    Load the ranges file (default: the package's config/parameter_ranges.yaml).

    :raises ParameterError: unreadable, not valid YAML, an entry without a valid ``range``.
    """
    p = Path(path) if path else config_path(RANGES_FILE, 'quad_bg_sim')
    doc = _read_yaml(p)
    entries = doc.get('parameters') if isinstance(doc, Mapping) else None
    if not isinstance(entries, Mapping):
        raise ParameterError(f"{p}: expected a mapping with a 'parameters' mapping")
    out = []
    for name, entry in entries.items():
        if not isinstance(entry, Mapping) or 'range' not in entry:
            raise ParameterError(f"{p}: parameter '{name}': expected a mapping with a 'range'")
        out.append(parse_range(str(name), entry['range'], entry.get('unit', ''),
                               entry.get('description', '')))
    return tuple(out)


def range_of(name: str, ranges: Iterable[ParameterRange] | None = None) -> \
        ParameterRange | None:
    """Return the range of parameter ``name`` (exact names before patterns), or None."""
    ranges = tuple(load_ranges() if ranges is None else ranges)
    for r in ranges:
        if r.pattern == name:
            return r
    return next((r for r in ranges if fnmatchcase(name, r.pattern)), None)


def _suggest(name: str, valid: Iterable[str]) -> str:
    valid = sorted(set(valid))
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else f"valid: {', '.join(valid)}"


def check_parameters(values: Mapping[str, float], source: str,
                     known: Iterable[str] | None = None) -> None:
    """
    Check that every name of ``values`` is known and every value inside its physical range.

    :param source: where the values come from (a file, ``--set``), for the message.
    :param known: the names allowed (e.g. a model's own); None: every name with a range.
    :raises ParameterError: one line naming the source, the parameter and the problem.
    """
    ranges = load_ranges()
    allowed = None if known is None else set(known)
    for name, value in values.items():
        r = range_of(name, ranges)
        if allowed is not None and name not in allowed:
            raise ParameterError(f"{source}: unknown parameter '{name}'"
                                 f' ({_suggest(name, allowed)})')
        if r is None:
            listed = [x.pattern for x in ranges]
            raise ParameterError(f"{source}: unknown parameter '{name}'"
                                 f' ({_suggest(name, listed)})')
        if not r.contains(value):
            raise ParameterError(f'{source}: parameter {name} = {value:g} is outside its range'
                                 f' {r.text()} ({r.description})')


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
    :raises ParameterError: unreadable file, bad YAML, missing ``parameters``, non-numbers,
        a name without a physical range (unknown), a value outside its range.
    """
    p = Path(path)
    if not p.exists() and p.parent == Path('.'):
        p = config_path(str(path), 'quad_bg_sim')
    doc = _read_yaml(p)
    if not isinstance(doc, Mapping) or not isinstance(doc.get('parameters'), Mapping):
        raise ParameterError(f"{p}: expected a mapping with a 'parameters' mapping")
    out: dict[str, float] = {}
    _flatten('', doc['parameters'], out, str(p))
    check_parameters(out, str(p))
    return out


def merge_tables(*tables: Mapping[str, float],
                 overrides: Mapping[str, float] | None = None,
                 overrides_source: str = '--set') -> dict[str, float]:
    """
    Merge tables left to right, then apply ``overrides`` (which must name known keys).

    :param overrides_source: where the overrides come from, for the messages.
    :raises ParameterError: an override of an unknown name, or outside its physical range.
    """
    merged: dict[str, float] = {}
    for table in tables:
        merged.update(table)
    for key, value in (overrides or {}).items():
        if key not in merged:
            raise ParameterError(f"{overrides_source}: unknown parameter '{key}'"
                                 f' ({_suggest(key, merged)})')
        check_parameters({key: float(value)}, overrides_source)
        merged[key] = float(value)
    return merged


def _read_yaml(p: Path) -> Any:
    try:
        return yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ParameterError(f'{p}: cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise ParameterError(f'{p}: not UTF-8 text') from None
    except yaml.YAMLError:
        raise ParameterError(f'{p}: not valid YAML') from None
