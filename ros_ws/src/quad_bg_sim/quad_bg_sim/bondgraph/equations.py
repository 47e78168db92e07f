"""
State equations of a causally assigned bond graph, in the energy variables.

Every bond carries an effort ``e<i>`` and a flow ``f<i>``; causality says which element computes
each. Writing each element's constitutive relation in its causal form gives one definition per
bond variable. Sorting the definitions by dependency (strongly connected components, in
dependency order) makes them explicit; a component of more than one variable is an algebraic
loop (two resistors with no storage between them, for instance), solved symbolically when it is
linear in its variables and otherwise reported with the elements it involves.

The result, :class:`StateEquations`, holds sympy expressions for the state rates (``dp/dt`` of
every I, ``dq/dt`` of every C, signal states), every bond's effort and flow, the stored energy and
each element's power, all explicit in the time ``t``, the states, the inputs and the parameters.
"""

from dataclasses import dataclass, field
import reprlib

import sympy as sp

from .causality import assign_causality, Causality
from .expressions import ExpressionError, parse_expression, quote, UnknownNameError
from .graph import BondGraph, BondGraphError, Element, JUNCTIONS

T = sp.Symbol('t', real=True)


@dataclass
class StateEquations:
    """
    Derived equations of one graph.

    Symbols: ``states``, ``inputs`` and ``parameters`` (names, in vector order), the time
    :data:`T`. ``rates[i]`` is the time derivative of ``states[i]``.
    """

    graph: BondGraph
    causality: Causality
    states: list[str]
    state_kinds: list[str]
    initial: list[float]
    inputs: list[str]
    parameters: list[str]
    rates: list[sp.Expr]
    efforts: list[sp.Expr]
    flows: list[sp.Expr]
    energy: sp.Expr
    power_in: dict[str, sp.Expr]
    sequence: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)
    loops: list[tuple[str, ...]] = field(default_factory=list)

    @property
    def symbols(self) -> dict[str, sp.Symbol]:
        """Map every name (states, inputs, parameters and ``t``) to its symbol."""
        names = self.states + self.inputs + self.parameters
        return {**{n: sp.Symbol(n, real=True) for n in names}, 't': T}

    def sensor(self, name: str) -> sp.Expr:
        """Return the reading of sensor ``name`` (a De's effort or a Df's flow)."""
        el = self.graph.elements.get(name)
        if el is None or el.kind not in ('De', 'Df'):
            raise BondGraphError(f"'{name}' is not a sensor of '{self.graph.name}'")
        b, = self.graph.bonds_of(name)
        return self.efforts[b.index] if el.kind == 'De' else self.flows[b.index]


def bond_symbols(n: int) -> tuple[list[sp.Symbol], list[sp.Symbol]]:
    """Make the effort and flow symbols ``e<i>``, ``f<i>`` of ``n`` bonds."""
    return ([sp.Symbol(f'e{i}', real=True) for i in range(n)],
            [sp.Symbol(f'f{i}', real=True) for i in range(n)])


class _Parser:
    """Parse parameter values and laws (:mod:`.expressions`) in the graph's symbols."""

    def __init__(self, names: dict[str, sp.Symbol]) -> None:
        self.names = names

    def __call__(self, value: object, el: Element, what: str,
                 local: dict[str, sp.Symbol] | None = None) -> sp.Expr:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return sp.Float(value) if isinstance(value, float) else sp.Integer(value)
        if not isinstance(value, str):
            raise BondGraphError(f"element '{el.name}': {what} {reprlib.repr(value)} is not a"
                                 ' number or an expression')
        try:
            return parse_expression(value, {**self.names, **(local or {})})
        except UnknownNameError as exc:
            raise BondGraphError(
                f"element '{el.name}': unknown name '{quote(exc.name)}' in {what}"
                f" '{quote(value)}' (missing parameter?)") from None
        except ExpressionError as exc:
            raise BondGraphError(
                f"element '{el.name}': cannot parse {what} '{quote(value)}': {exc}") from None


@dataclass(frozen=True)
class EquationLayout:
    """
    The vector layout of a graph's equations, known without deriving them.

    ``states`` (with ``state_kinds`` and ``initial`` values), ``inputs`` and ``parameters`` in
    the order of :class:`StateEquations` and of the generated code's ``y``, ``u`` and ``P``.
    """

    graph: BondGraph
    states: list[str]
    state_kinds: list[str]
    initial: list[float]
    inputs: list[str]
    parameters: list[str]


def equation_layout(graph: BondGraph) -> EquationLayout:
    """
    Return the layout :func:`derive` gives ``graph``'s equations (no causality, no sympy).

    :raises BondGraphError: a state name defined twice.
    """
    states, kinds, initial = _state_names(graph)
    return EquationLayout(graph, states, kinds, initial, list(graph.inputs),
                          list(graph.parameters))


def _state_names(graph: BondGraph) -> tuple[list[str], list[str], list[float]]:
    names, kinds, initial = [], [], []
    for el in graph.elements.values():
        if el.kind == 'I':
            names.append(f'p_{el.name}'), kinds.append('p'), initial.append(el.initial)
        elif el.kind == 'C':
            names.append(f'q_{el.name}'), kinds.append('q'), initial.append(el.initial)
    for el in graph.elements.values():
        if el.kind == 'Df' and el.integral:
            names.append(el.integral), kinds.append('integral'), initial.append(el.initial)
    for st in graph.signal_states.values():
        names.append(st.name), kinds.append('signal'), initial.append(st.initial)
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise BondGraphError(f"state '{dup}' is defined twice in '{graph.name}'")
    return names, kinds, initial


def derive(graph: BondGraph) -> StateEquations:
    """
    Assign causality and derive the explicit state equations of ``graph``.

    :raises BondGraphError: for any structural, causal or algebraic problem, naming the element.
    """
    causality = assign_causality(graph)
    states, kinds, initial = _state_names(graph)
    clash = set(states) & (set(graph.inputs) | set(graph.parameters) | set(graph.elements))
    if clash:
        raise BondGraphError(f"state name '{sorted(clash)[0]}' is also used for another symbol")
    names = states + graph.inputs + list(graph.parameters)
    sym = {n: sp.Symbol(n, real=True) for n in names}
    sym['t'] = T
    parse = _Parser(sym)
    n = len(graph.bonds)
    e, f = bond_symbols(n)
    defs: dict[sp.Symbol, sp.Expr] = {}
    owner: dict[sp.Symbol, str] = {}
    rates: dict[str, sp.Expr] = {}

    def define(var: sp.Symbol, expr: sp.Expr, el: Element) -> None:
        defs[var] = expr
        owner[var] = el.name

    for el in graph.elements.values():
        bonds = graph.bonds_of(el.name)
        if el.kind in JUNCTIONS:
            _junction(el, bonds, causality, e, f, define)
            continue
        if el.kind in ('TF', 'MTF', 'GY', 'MGY'):
            b1, b2 = graph.ports(el.name)
            m = parse(el.params['modulus'], el, 'modulus')
            if el.kind == 'TF' or el.kind == 'GY':
                if m.free_symbols - {sym[p] for p in graph.parameters}:
                    raise BondGraphError(f"element '{el.name}' ({el.kind}): modulus depends on"
                                         f' the state; use M{el.kind}')
            _two_port(el, b1, b2, m, causality, e, f, define)
            continue
        b, = bonds
        s = 1 if b.head == el.name else -1
        sets_e = causality.sets_effort(b, el.name)
        i = b.index
        if el.kind == 'Se':
            define(e[i], parse(el.params['effort'], el, 'effort'), el)
        elif el.kind == 'Sf':
            define(f[i], -s * parse(el.params['flow'], el, 'flow'), el)
        elif el.kind == 'De':
            define(f[i], sp.Integer(0), el)
        elif el.kind == 'Df':
            define(e[i], sp.Integer(0), el)
        elif el.kind == 'I':
            p = sym[f'p_{el.name}']
            define(f[i], s * p / parse(el.params['inertia'], el, 'inertia'), el)
            rates[f'p_{el.name}'] = e[i]
        elif el.kind == 'C':
            q = sym[f'q_{el.name}']
            define(e[i], _c_law(el, q, parse), el)
            rates[f'q_{el.name}'] = s * f[i]
        elif el.kind == 'R':
            if sets_e:
                define(e[i], _r_effort(el, s * f[i], parse), el)
            else:
                define(f[i], s * _r_flow(el, e[i], parse), el)

    values, sequence, loops = _solve(defs, owner, e + f, graph)
    efforts = [values[v] for v in e]
    flows = [values[v] for v in f]

    sensors = {}
    for el in graph.elements.values():
        if el.kind in ('De', 'Df'):
            b, = graph.bonds_of(el.name)
            sensors[el.name] = efforts[b.index] if el.kind == 'De' else flows[b.index]
            if el.integral:
                rates[el.integral] = flows[b.index]
    sensor_syms = {name: sp.Symbol(name, real=True) for name in sensors}
    for st in graph.signal_states.values():
        host = Element('signal', st.name)
        expr = parse(st.rate, host, 'rate', local=sensor_syms)
        rates[st.name] = expr.xreplace({sensor_syms[k]: v for k, v in sensors.items()})
    subs = dict(zip(e + f, efforts + flows))
    rate_list = [sp.sympify(rates[name]).xreplace(subs) for name in states]

    energy = sp.Integer(0)
    power_in: dict[str, sp.Expr] = {}
    for el in graph.elements.values():
        if el.kind in ('Se', 'Sf', 'C', 'I', 'R'):
            b, = graph.bonds_of(el.name)
            s = 1 if b.head == el.name else -1
            power_in[el.name] = s * efforts[b.index] * flows[b.index]
        if el.kind == 'I':
            p = sym[f'p_{el.name}']
            energy += p ** 2 / (2 * parse(el.params['inertia'], el, 'inertia'))
        elif el.kind == 'C':
            q = sym[f'q_{el.name}']
            if el.params.get('energy') is not None:
                energy += parse(el.params['energy'], el, 'energy', {'q': q})
            else:
                qq = sp.Dummy('q')
                energy += sp.integrate(_c_law(el, qq, parse), (qq, 0, q))
    return StateEquations(
        graph=graph, causality=causality, states=states, state_kinds=kinds, initial=initial,
        inputs=list(graph.inputs), parameters=list(graph.parameters), rates=rate_list,
        efforts=efforts, flows=flows, energy=energy, power_in=power_in, sequence=sequence,
        loops=loops)


def _c_law(el: Element, q: sp.Expr, parse: _Parser) -> sp.Expr:
    if el.params.get('effort_law') is not None:
        return parse(el.params['effort_law'], el, 'effort_law', {'q': q})
    if el.params.get('k') is not None:
        return parse(el.params['k'], el, 'k') * q
    return q / parse(el.params['c'], el, 'c')


def _r_effort(el: Element, flow: sp.Expr, parse: _Parser) -> sp.Expr:
    if el.params.get('effort_law') is not None:
        return parse(el.params['effort_law'], el, 'effort_law', {'f': flow})
    if el.params.get('r') is not None:
        return parse(el.params['r'], el, 'r') * flow
    raise BondGraphError(f"R '{el.name}' is in resistance causality here (flow in, effort"
                         ' out); give it an effort_law')


def _r_flow(el: Element, effort: sp.Expr, parse: _Parser) -> sp.Expr:
    if el.params.get('flow_law') is not None:
        return parse(el.params['flow_law'], el, 'flow_law', {'e': effort})
    if el.params.get('r') is not None:
        return effort / parse(el.params['r'], el, 'r')
    raise BondGraphError(f"R '{el.name}' is in conductance causality here (effort in, flow"
                         ' out); give it a flow_law')


def _junction(el, bonds, causality, e, f, define) -> None:
    sigma = {b.index: (1 if b.head == el.name else -1) for b in bonds}
    if el.kind == '0':
        strong = next(b for b in bonds if not causality.sets_effort(b, el.name))
        common, summed = e, f
    else:
        strong = next(b for b in bonds if causality.sets_effort(b, el.name))
        common, summed = f, e
    k = strong.index
    for b in bonds:
        if b.index != k:
            define(common[b.index], common[k], el)
    total = sp.Add(*[sigma[b.index] * summed[b.index] for b in bonds if b.index != k])
    define(summed[k], -sigma[k] * total, el)


def _two_port(el, b1, b2, m, causality, e, f, define) -> None:
    i, j = b1.index, b2.index
    effort_out_at_1 = causality.sets_effort(b1, el.name)
    if el.kind in ('TF', 'MTF'):
        if effort_out_at_1:        # e1 = m e2, f2 = m f1
            define(e[i], m * e[j], el)
            define(f[j], m * f[i], el)
        else:
            define(e[j], e[i] / m, el)
            define(f[i], f[j] / m, el)
    else:
        if effort_out_at_1:        # e1 = m f2, e2 = m f1
            define(e[i], m * f[j], el)
            define(e[j], m * f[i], el)
        else:
            define(f[j], e[i] / m, el)
            define(f[i], e[j] / m, el)


def _components(defs: dict[sp.Symbol, sp.Expr], variables: set[sp.Symbol]):
    """Strongly connected components of the definition graph, dependencies first (Tarjan)."""
    deps = {v: [w for w in expr.free_symbols if w in variables] for v, expr in defs.items()}
    index: dict[sp.Symbol, int] = {}
    low: dict[sp.Symbol, int] = {}
    on_stack: set[sp.Symbol] = set()
    stack: list[sp.Symbol] = []
    out: list[list[sp.Symbol]] = []
    counter = 0
    for root in defs:
        if root in index:
            continue
        work = [(root, iter(deps[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(deps[w])))
                    advanced = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out, deps


def _solve(defs, owner, variables, graph):
    missing = [v for v in variables if v not in defs]
    if missing:
        raise BondGraphError(f'bond variable {missing[0]} has no defining element')
    varset = set(variables)
    comps, deps = _components(defs, varset)
    values: dict[sp.Symbol, sp.Expr] = {}
    sequence: list[tuple[sp.Symbol, sp.Expr]] = []
    loops: list[tuple[str, ...]] = []
    for comp in comps:
        if len(comp) == 1 and comp[0] not in deps[comp[0]]:
            v = comp[0]
            values[v] = defs[v].xreplace(values)
            sequence.append((v, defs[v]))
            continue
        elements = tuple(sorted({owner[v] for v in comp}))
        resistors = [n for n in elements if graph.elements[n].kind == 'R'] or list(elements)
        eqs = [v - defs[v].xreplace(values) for v in comp]
        try:
            a, rhs = sp.linear_eq_to_matrix(eqs, comp)
        except (sp.polys.polyerrors.PolynomialError, ValueError):
            raise BondGraphError(
                f"nonlinear algebraic loop through {', '.join(resistors)}; give one of them a"
                ' storage element (or a law in the other causality)') from None
        if a.det() == 0:
            raise BondGraphError(f"singular algebraic loop through {', '.join(elements)}")
        solution = a.LUsolve(rhs)
        for v, val in zip(comp, solution):
            values[v] = sp.simplify(val)  # small loops: a readable closed form is cheap
            sequence.append((v, values[v]))
        loops.append(tuple(resistors))
    return values, sequence, loops
