"""
Check ROS 2 parameter files (``--ros-args --params-file F``) before rclpy reads them.

rclpy reports a missing or malformed file with a traceback, ignores parameter names the node
does not declare and names a parameter of the wrong type without its file. This module reads
the files first and reports each problem in one line naming the file: missing, not valid
YAML, not a parameter file, a parameter of the wrong type or out of its declared range, an
unknown parameter name.

Unknown names are an error in a section addressed to the node by name (``sim:`` or
``/ns/sim:``): a typo there is exactly the mistake that would otherwise go unnoticed. In a
wildcard section (``/**:``), which a launch file shares among all its nodes, a name another
node may own is a warning.

Pure: no rclpy. The specs are any objects with ``name``, ``kind``, ``low``, ``high``
(quad_gait.node_support.ParameterSpec).
"""

import difflib
import math
import pathlib
from typing import Any, Iterable, Mapping, Sequence

import yaml

_WILDCARDS = ('**', '/**', '*', '/*')
# Parameters every rclpy node declares itself (kind), and prefixes of those it may.
_BUILTIN = {'use_sim_time': 'bool', 'start_type_description_service': 'bool'}
_BUILTIN_PREFIXES = ('qos_overrides.',)


def params_files(argv: Sequence[str]) -> list[str]:
    """Return the files of every ``--params-file F`` inside ``--ros-args`` ... ``--``."""
    files, in_ros, i = [], False, 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            if i + 1 < len(argv):
                files.append(argv[i + 1])
            i += 1
        i += 1
    return files


def _sections(doc: Any, path: str, source: str) -> list[tuple[str, dict]]:
    # Every (node path, ros__parameters) in a parameter file, namespaces nested or in the key.
    if not isinstance(doc, Mapping):
        raise ValueError(f'{source}: not a ROS 2 parameter file (expected <node>: '
                         f'ros__parameters: {{...}} mappings, found {type(doc).__name__}'
                         f'{" under " + path if path else ""})')
    out = []
    for key, value in doc.items():
        name = f'{path}/{key}'.replace('//', '/') if path else str(key)
        if isinstance(value, Mapping) and 'ros__parameters' in value:
            params = value['ros__parameters']
            if not isinstance(params, Mapping):
                raise ValueError(f'{source}: {name}: ros__parameters is not a mapping')
            extra = sorted(str(k) for k in value if k != 'ros__parameters')
            if extra:
                raise ValueError(f'{source}: {name}: unexpected key {extra[0]!r} beside '
                                 'ros__parameters')
            out.append((name, dict(params)))
        else:
            out.extend(_sections(value, name, source))
    return out


def _flatten(prefix: str, params: Mapping, out: dict[str, Any]) -> None:
    for key, value in params.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def _addressed(section: str, node_name: str) -> str | None:
    # 'own' for a section naming the node, 'wildcard' for one shared by every node.
    if section in _WILDCARDS or section.rstrip('/').endswith('/**'):
        return 'wildcard'
    if section.strip('/').split('/')[-1] == node_name:
        return 'own'
    return None


def _type_problem(kind: str, value: Any) -> str | None:
    number = (int, float)
    if kind == 'double':
        if isinstance(value, bool) or not isinstance(value, number):
            return f'expected a double, got {value!r}'
        if isinstance(value, int):
            return f'expected a double, got integer {value} (write a decimal point, e.g. ' \
                   f'{value}.0)'
    elif kind == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            return f'expected an integer, got {value!r}'
    elif kind == 'bool':
        if not isinstance(value, bool):
            return f'expected true or false, got {value!r}'
    elif kind == 'string':
        if not isinstance(value, str):
            return f'expected a string, got {value!r} (quote it)'
    elif kind == 'mode':
        if not isinstance(value, (str, bool)):
            return f'expected a word, got {value!r}'
    elif kind == 'double_array':
        if not isinstance(value, list) or not all(isinstance(v, float) for v in value):
            return f'expected a list of doubles (with decimal points), got {value!r}'
    elif kind == 'string_array':
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            return f'expected a list of strings, got {value!r}'
    return None


def value_problem(spec: Any, value: Any) -> str | None:
    """Return what is wrong with ``value`` for ``spec`` (type, range), or None."""
    problem = _type_problem(spec.kind, value)
    if problem or spec.kind not in ('double', 'integer'):
        return problem
    if isinstance(value, float) and not math.isfinite(value):
        return f'{value} is not a finite number'
    low, high = spec.low, spec.high
    if (low is not None and value < low) or (high is not None and value > high):
        return (f'{value!r} is out of its range [{"-inf" if low is None else low}, '
                f'{"inf" if high is None else high}]')
    return None


def check_params_file(path: str | pathlib.Path, node_name: str,
                      specs: Iterable[Any]) -> list[str]:
    """
    Check one parameter file for the node ``node_name``; return the warnings.

    :raises ValueError: one line naming the file and the problem.
    """
    specs = {s.name: s for s in specs}
    p = pathlib.Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ValueError(f'--params-file {p}: no such file') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f'--params-file {p}: cannot read ({getattr(exc, "strerror", exc)})') \
            from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark is not None else ''
        raise ValueError(f'--params-file {p}: not valid YAML{where}') from None
    source = f'--params-file {p}'
    sections = _sections(doc, '', source)
    if not sections:
        raise ValueError(f'{source}: not a ROS 2 parameter file (no <node>: ros__parameters:'
                         ' section)')
    warnings, ours = [], []
    for section, params in sections:
        kind = _addressed(section, node_name)
        if kind is not None:
            values: dict[str, Any] = {}
            _flatten('', params, values)
            ours.append((section, kind, values))
    if not ours:
        raise ValueError(f"{source}: no section for node '{node_name}' (sections: "
                         f"{', '.join(s for s, _ in sections)})")
    for section, kind, values in ours:
        for name, value in values.items():
            spec = specs.get(name)
            if spec is None and (name in _BUILTIN or name.startswith(_BUILTIN_PREFIXES)):
                problem = _type_problem(_BUILTIN.get(name, ''), value)
                if problem:
                    raise ValueError(f'{source}: {section}: parameter {name}: {problem}')
                continue
            if spec is None:
                close = difflib.get_close_matches(name, list(specs), n=1)
                hint = f"did you mean '{close[0]}'?" if close else \
                    f"valid: {', '.join(sorted(specs))}"
                message = f"{source}: {section}: unknown parameter '{name}' of node " \
                          f"'{node_name}' ({hint})"
                if kind == 'own':
                    raise ValueError(message)
                warnings.append(message + ': ignored')
                continue
            problem = value_problem(spec, value)
            if problem:
                raise ValueError(f'{source}: {section}: parameter {name}: {problem}')
    return warnings


def check_params_files(argv: Sequence[str], node_name: str,
                       specs: Iterable[Any]) -> list[str]:
    """
    Check every ``--params-file`` of ``argv`` for the node; return the warnings.

    :raises ValueError: one line naming the file and the problem.
    """
    specs = tuple(specs)
    warnings = []
    for path in params_files(argv):
        warnings.extend(check_params_file(path, node_name, specs))
    return warnings
