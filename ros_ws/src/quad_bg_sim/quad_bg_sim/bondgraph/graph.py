"""
Bond-graph assembly: elements, bonds and named parameters.

A bond points in the direction of positive power, from its ``tail`` element to its ``head``
element. Two-port elements (TF, GY and their modulated forms) take power in at port 1 (the bond
whose head they are) and give it out at port 2 (the bond whose tail they are).

Element parameters are numbers, names of graph parameters, or expressions (strings in the
language of :mod:`.expressions`, never evaluated as Python) in the graph's symbols: states
(``p_<I element>``, ``q_<C element>``, integrals of flow sensors and signal states), inputs,
parameters and the time ``t``. Constitutive laws of R and C elements are expressions in the port
variable (``f`` or ``e`` for R, ``q`` for C); a C with a nonlinear law may give its stored
``energy`` (an expression in ``q``, the integral of its law) where sympy cannot integrate the
law.
"""

from dataclasses import dataclass, field
import reprlib
from typing import Any, Mapping

ONE_PORTS = {'Se', 'Sf', 'C', 'I', 'R', 'De', 'Df'}
TWO_PORTS = {'TF', 'GY', 'MTF', 'MGY'}
JUNCTIONS = {'0', '1'}
ELEMENT_KINDS = ONE_PORTS | TWO_PORTS | JUNCTIONS

# Parameters each kind accepts; the first group is required (one of the alternatives in a tuple).
_REQUIRED: dict[str, tuple[tuple[str, ...], ...]] = {
    'Se': (('effort',),),
    'Sf': (('flow',),),
    'C': (('k', 'c', 'effort_law'),),
    'I': (('inertia',),),
    'R': (('r', 'effort_law', 'flow_law'),),
    'TF': (('modulus',),),
    'GY': (('modulus',),),
    'MTF': (('modulus',),),
    'MGY': (('modulus',),),
    '0': (),
    '1': (),
    'De': (),
    'Df': (),
}
_OPTIONAL = {'role', 'initial', 'integral', 'label'}
_ALLOWED: dict[str, set[str]] = {
    'Se': {'effort'}, 'Sf': {'flow'}, 'C': {'k', 'c', 'effort_law', 'energy'}, 'I': {'inertia'},
    'R': {'r', 'effort_law', 'flow_law'}, 'TF': {'modulus'}, 'GY': {'modulus'},
    'MTF': {'modulus'}, 'MGY': {'modulus'}, '0': set(), '1': set(), 'De': set(), 'Df': set(),
}


class BondGraphError(ValueError):
    """A graph that cannot be built or derived; the message names the element at fault."""


def _number(value: Any, what: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise BondGraphError(f'{what} {reprlib.repr(value)} is not a number') from None


@dataclass
class Element:
    """
    One bond-graph element.

    :param kind: one of :data:`ELEMENT_KINDS`.
    :param name: unique name in the graph (also the name of a sensor's signal).
    :param params: constitutive parameters (numbers, parameter names or expressions).
    :param role: the element's class for energy accounting (e.g. ``motor_resistance``);
        defaults to the kind.
    """

    kind: str
    name: str
    params: dict[str, Any] = field(default_factory=dict)
    role: str = ''
    initial: float = 0.0
    integral: str | None = None
    label: str = ''


@dataclass(frozen=True)
class Bond:
    """A power bond from ``tail`` to ``head``; ``index`` is its position in the graph."""

    index: int
    tail: str
    head: str


@dataclass
class SignalState:
    """A non-energy state (a pose coordinate, a sensor integral) with its rate expression."""

    name: str
    rate: str
    initial: float = 0.0


class BondGraph:
    """
    A bond graph under construction.

    >>> g = BondGraph('rc')
    >>> g.add('Se', 'u', effort=1.0); g.add('1', 'j'); g.add('R', 'r', r=2.0)
    >>> g.add('C', 'c', c=0.5)
    >>> g.connect('u', 'j'); g.connect('j', 'r'); g.connect('j', 'c')
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.elements: dict[str, Element] = {}
        self.bonds: list[Bond] = []
        self.parameters: dict[str, float] = {}
        self.inputs: list[str] = []
        self.signal_states: dict[str, SignalState] = {}
        self.description = ''

    # -- building ---------------------------------------------------------------------------
    def add(self, kind: str, name: str, **params: Any) -> str:
        """
        Add an element and return its name.

        :raises BondGraphError: unknown kind, duplicate name, unknown or missing parameter.
        """
        kind = str(kind)
        if kind not in ELEMENT_KINDS:
            raise BondGraphError(
                f"element '{name}': unknown kind '{kind}'"
                f" (valid: {', '.join(sorted(ELEMENT_KINDS))})")
        if not name or not str(name).replace('_', 'a').isalnum():
            raise BondGraphError(f"element '{name}': names are letters, digits and underscores")
        if name in self.elements or name in self.parameters or name in self.inputs:
            raise BondGraphError(f"element '{name}': the name is already used")
        extra = {k: params.pop(k) for k in list(params) if k in _OPTIONAL}
        unknown = set(params) - _ALLOWED[kind]
        if unknown:
            raise BondGraphError(
                f"element '{name}' ({kind}): unknown parameter '{sorted(unknown)[0]}'"
                f" (valid: {', '.join(sorted(_ALLOWED[kind] | _OPTIONAL)) or 'none'})")
        for alternatives in _REQUIRED[kind]:
            if not any(params.get(a) is not None for a in alternatives):
                raise BondGraphError(
                    f"element '{name}' ({kind}): missing parameter '{' or '.join(alternatives)}'")
        if extra.get('integral') is not None and kind != 'Df':
            raise BondGraphError(f"element '{name}' ({kind}): only a Df sensor has an integral")
        if extra.get('integral') is not None and not isinstance(extra['integral'], str):
            raise BondGraphError(f"element '{name}' ({kind}): integral"
                                 f" {reprlib.repr(extra['integral'])} is not a name")
        self.elements[name] = Element(
            kind=kind, name=name, params=params, role=str(extra.get('role') or kind),
            initial=_number(extra.get('initial') or 0.0, f"element '{name}': initial"),
            integral=extra.get('integral'), label=str(extra.get('label') or ''))
        return name

    def connect(self, tail: str, head: str) -> Bond:
        """
        Add a bond with positive power from ``tail`` to ``head``.

        :raises BondGraphError: an end names no element.
        """
        for end in (tail, head):
            if end not in self.elements:
                raise BondGraphError(f"bond {tail} -> {head}: no element named '{end}'")
        if tail == head:
            raise BondGraphError(f'bond {tail} -> {head}: a bond needs two different elements')
        bond = Bond(len(self.bonds), tail, head)
        self.bonds.append(bond)
        return bond

    def parameter(self, name: str, value: float) -> str:
        """Declare (or overwrite) a named numeric parameter usable in expressions."""
        if name in self.elements or name in self.inputs:
            raise BondGraphError(f"parameter '{name}': the name is already used")
        self.parameters[name] = _number(value, f"parameter '{name}': value")
        return name

    def add_input(self, name: str) -> str:
        """Declare an input signal (a source value or mode set from outside at each step)."""
        if name in self.elements or name in self.parameters or name in self.inputs:
            raise BondGraphError(f"input '{name}': the name is already used")
        self.inputs.append(name)
        return name

    def add_state(self, name: str, rate: str, initial: float = 0.0) -> str:
        """Add a signal state whose rate is an expression of sensors, states and inputs."""
        if name in self.signal_states or name in self.elements:
            raise BondGraphError(f"state '{name}': the name is already used")
        self.signal_states[name] = SignalState(name, str(rate),
                                               _number(initial, f"state '{name}': initial"))
        return name

    # -- queries ----------------------------------------------------------------------------
    def bonds_of(self, name: str) -> list[Bond]:
        """Bonds that touch element ``name``, in graph order."""
        return [b for b in self.bonds if name in (b.tail, b.head)]

    def find_bond(self, a: str, b: str) -> Bond:
        """Return the bond between elements ``a`` and ``b`` (either direction)."""
        for bond in self.bonds:
            if {bond.tail, bond.head} == {a, b}:
                return bond
        raise BondGraphError(f"no bond between '{a}' and '{b}'")

    def validate(self) -> None:
        """
        Check the structure: every element bonded, one-ports with one bond, two-ports in and out.

        :raises BondGraphError: naming the first element at fault.
        """
        if not self.elements:
            raise BondGraphError(f"graph '{self.name}' has no elements")
        for el in self.elements.values():
            bonds = self.bonds_of(el.name)
            if not bonds:
                raise BondGraphError(f"element '{el.name}' ({el.kind}) has no bond (dangling)")
            if el.kind in ONE_PORTS and len(bonds) != 1:
                raise BondGraphError(
                    f"element '{el.name}' ({el.kind}) is a one-port but has {len(bonds)} bonds")
            if el.kind in TWO_PORTS:
                n_in = sum(b.head == el.name for b in bonds)
                n_out = sum(b.tail == el.name for b in bonds)
                if (n_in, n_out) != (1, 1):
                    raise BondGraphError(
                        f"element '{el.name}' ({el.kind}) needs one bond in and one bond out"
                        f' (has {n_in} in, {n_out} out)')
        for el in self.elements.values():
            if el.kind in JUNCTIONS and len(self.bonds_of(el.name)) < 2:
                raise BondGraphError(f"junction '{el.name}' has fewer than two bonds (dangling)")

    def ports(self, name: str) -> tuple[Bond, Bond]:
        """Port 1 (power in) and port 2 (power out) bonds of a two-port element."""
        bonds = self.bonds_of(name)
        return (next(b for b in bonds if b.head == name), next(b for b in bonds if b.tail == name))

    def with_parameters(self, values: Mapping[str, float]) -> 'BondGraph':
        """Set several parameters at once (unknown names are an error) and return self."""
        for key, value in values.items():
            if key not in self.parameters:
                raise BondGraphError(f"parameter '{key}' is not a parameter of '{self.name}'")
            self.parameter(key, value)
        return self
