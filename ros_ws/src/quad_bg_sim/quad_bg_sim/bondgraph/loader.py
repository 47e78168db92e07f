"""
Declarative bond graphs: build a :class:`~.graph.BondGraph` from a YAML document.

.. code-block:: yaml

    name: rc
    parameters: {R: 1.0, C: 0.5}
    inputs: [V]
    elements:
      source: {kind: Se, effort: V}
      j: {kind: '1'}
      resistor: {kind: R, r: R, role: resistor}
      capacitor: {kind: C, c: C, initial: 0.0}
    bonds:              # power flows from the first element to the second
      - [source, j]
      - [j, resistor]
      - [j, capacitor]
    states:             # optional signal states
      x: {rate: 'f_j', initial: 0.0}

Errors name the file and the element or key at fault. Expressions are read by
:mod:`.expressions` (never evaluated as Python) and checked when the document is loaded.
"""

from pathlib import Path
import reprlib
from typing import Any, Mapping

import yaml

from .expressions import check_expression, ExpressionError, quote
from .graph import BondGraph, BondGraphError

_TOP_KEYS = {'name', 'description', 'parameters', 'inputs', 'elements', 'bonds', 'states'}


def graph_from_dict(doc: Mapping[str, Any], source: str = '<dict>',
                    parameters: Mapping[str, float] | None = None) -> BondGraph:
    """
    Build a graph from a parsed document.

    :param parameters: values overriding the document's parameters (unknown names are an error).
    :raises BondGraphError: with ``source`` and the offending key in the message.
    """
    if not isinstance(doc, Mapping):
        raise BondGraphError(f'{source}: a bond graph document is a mapping')
    unknown = set(doc) - _TOP_KEYS
    if unknown:
        raise BondGraphError(f"{source}: unknown key '{sorted(unknown)[0]}'"
                             f" (valid: {', '.join(sorted(_TOP_KEYS))})")
    try:
        g = BondGraph(str(doc.get('name') or Path(source).stem))
        g.description = str(doc.get('description') or '')
        for key, value in dict(doc.get('parameters') or {}).items():
            g.parameter(str(key), value)
        if parameters:
            g.with_parameters(parameters)
        for name in list(doc.get('inputs') or []):
            g.add_input(str(name))
        elements = doc.get('elements')
        if not isinstance(elements, Mapping) or not elements:
            raise BondGraphError("'elements' must be a non-empty mapping")
        for name, spec in elements.items():
            if not isinstance(spec, Mapping) or 'kind' not in spec:
                raise BondGraphError(f"element '{name}': needs a mapping with a 'kind'")
            spec = dict(spec)
            g.add(str(spec.pop('kind')), str(name), **spec)
        for i, bond in enumerate(list(doc.get('bonds') or [])):
            if not isinstance(bond, (list, tuple)) or len(bond) != 2:
                raise BondGraphError(f'bond #{i + 1}: a bond is a pair [tail, head], got'
                                     f' {reprlib.repr(bond)}')
            g.connect(str(bond[0]), str(bond[1]))
        for name, spec in dict(doc.get('states') or {}).items():
            if not isinstance(spec, Mapping) or 'rate' not in spec:
                raise BondGraphError(f"state '{name}': needs a mapping with a 'rate'")
            if not isinstance(spec['rate'], (str, int, float)) or isinstance(spec['rate'], bool):
                raise BondGraphError(f"state '{name}': rate {reprlib.repr(spec['rate'])} is not"
                                     ' a number or an expression')
            g.add_state(str(name), spec['rate'], spec.get('initial', 0.0))
        g.validate()
        _check_expressions(g)
    except BondGraphError as exc:
        raise BondGraphError(f'{source}: {exc}') from None
    return g


def _check_expressions(g: BondGraph) -> None:
    """Refuse every parameter or law outside the expression language, before any use."""
    checks = [(f"element '{el.name}'", key, value)
              for el in g.elements.values() for key, value in el.params.items()]
    checks += [(f"state '{st.name}'", 'rate', st.rate) for st in g.signal_states.values()]
    for owner, key, value in checks:
        if value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)):
            continue
        if not isinstance(value, str):
            raise BondGraphError(f'{owner}: {key} {reprlib.repr(value)} is not a number or an'
                                 ' expression')
        try:
            check_expression(value)
        except ExpressionError as exc:
            raise BondGraphError(f"{owner}: cannot parse {key} '{quote(value)}': {exc}") from None


def load_graph(path: str | Path, parameters: Mapping[str, float] | None = None) -> BondGraph:
    """
    Load a bond graph from a YAML file.

    :raises BondGraphError: unreadable file, bad YAML or a bad graph, naming the file.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BondGraphError(f'{path}: cannot read ({exc.strerror})') from None
    except UnicodeDecodeError as exc:
        raise BondGraphError(f'{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at'
                             f' offset {exc.start})') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise BondGraphError(f'{path}: not valid YAML{where}') from None
    except RecursionError:
        raise BondGraphError(f'{path}: not a bond graph (YAML nested too deeply)') from None
    except (ValueError, TypeError) as exc:     # a YAML value its constructor refuses (a date)
        raise BondGraphError(f'{path}: not valid YAML ({exc})') from None
    return graph_from_dict(doc, str(path), parameters)
