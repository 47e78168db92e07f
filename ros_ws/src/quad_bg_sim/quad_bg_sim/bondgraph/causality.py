"""
Sequential causality assignment procedure (SCAP, Karnopp–Rosenberg).

Order: sources (and sensors), then storage elements in preferred integral causality, then R
elements, then any bond still free; after each choice the consequences are propagated through
junctions, transformers and gyrators. The result says, for every bond, which end sets its effort
(the end that does not carry the causal stroke; the stroke sits at the end that receives effort).

Storage forced into derivative causality is an error naming the element (this engine does not
reduce such graphs; merge the storage elements or add a compliance). R elements whose causality
had to be chosen freely close algebraic loops; :mod:`.equations` solves those loops symbolically
when they are linear and otherwise fails naming the R elements.
"""

from dataclasses import dataclass

from .graph import Bond, BondGraph, BondGraphError, JUNCTIONS

TAIL, HEAD = 'tail', 'head'


@dataclass(frozen=True)
class Causality:
    """
    Causal assignment of a graph.

    :param effort_by: for bond ``i``, ``'tail'`` or ``'head'``: the end that sets its effort.
    :param free_resistors: R elements whose causality was chosen freely (algebraic loops).
    """

    effort_by: tuple[str, ...]
    free_resistors: tuple[str, ...]

    def sets_effort(self, bond: Bond, element: str) -> bool:
        """Tell whether ``element`` (an end of ``bond``) sets the bond's effort."""
        side = TAIL if bond.tail == element else HEAD
        return self.effort_by[bond.index] == side


def _side(bond: Bond, element: str) -> str:
    return TAIL if bond.tail == element else HEAD


def _other(side: str) -> str:
    return HEAD if side == TAIL else TAIL


class _Assigner:
    def __init__(self, graph: BondGraph) -> None:
        self.g = graph
        self.effort_by: list[str | None] = [None] * len(graph.bonds)
        self.bonds_of = {name: graph.bonds_of(name) for name in graph.elements}

    def sets_effort(self, bond: Bond, element: str) -> bool | None:
        side = self.effort_by[bond.index]
        return None if side is None else side == _side(bond, element)

    def assign(self, bond: Bond, element: str, element_sets_effort: bool, why: str) -> None:
        side = _side(bond, element) if element_sets_effort else _other(_side(bond, element))
        current = self.effort_by[bond.index]
        if current == side:
            return
        if current is not None:
            raise BondGraphError(f"causal conflict at '{element}' on bond {bond.tail} -> "
                                 f'{bond.head}: {why}')
        self.effort_by[bond.index] = side
        for end in (bond.tail, bond.head):
            self.propagate(end)

    def propagate(self, name: str) -> None:
        el = self.g.elements[name]
        bonds = self.bonds_of[name]
        if el.kind in JUNCTIONS:
            self._junction(name, el.kind, bonds)
        elif el.kind in ('TF', 'MTF', 'GY', 'MGY'):
            known = [(b, self.sets_effort(b, name)) for b in bonds]
            done = [(b, s) for b, s in known if s is not None]
            if len(done) == 1:
                (b, s), = done
                other = bonds[1] if b is bonds[0] else bonds[0]
                same = el.kind in ('GY', 'MGY')
                self.assign(other, name, s if same else not s,
                            f"{el.kind} '{name}' fixes the causality of its second port")

    def _junction(self, name: str, kind: str, bonds: list[Bond]) -> None:
        # A 0-junction has one bond bringing effort in (strong); a 1-junction one bringing flow.
        def strong(b: Bond) -> bool | None:
            s = self.sets_effort(b, name)
            if s is None:
                return None
            return (not s) if kind == '0' else s

        states = [strong(b) for b in bonds]
        n_strong = sum(s is True for s in states)
        what = 'effort' if kind == '0' else 'flow'
        if n_strong > 1:
            sources = [_far(b, name) for b, s in zip(bonds, states) if s]
            raise BondGraphError(
                f"{kind}-junction '{name}': two bonds impose its {what} "
                f"(from '{sources[0]}' and '{sources[1]}')")
        free = [b for b, s in zip(bonds, states) if s is None]
        if n_strong == 1:
            for b in free:
                self.assign(b, name, kind == '0',
                            f"{kind}-junction '{name}' already has its {what} imposed")
        elif len(free) == 1:
            self.assign(free[0], name, kind != '0',
                        f"{kind}-junction '{name}' needs one bond to impose its {what}")
        elif not free:
            raise BondGraphError(f"{kind}-junction '{name}': no bond imposes its {what}")

    def run(self) -> Causality:
        g = self.g
        order = list(g.elements.values())
        # 1. sources and sensors have fixed causality.
        # All are set before propagating, so two sources on one junction are reported as such.
        sources = [el for el in order if el.kind in ('Se', 'Df', 'Sf', 'De')]
        for el in sources:
            b, = self.bonds_of[el.name]
            side = _side(b, el.name)
            self.effort_by[b.index] = side if el.kind in ('Se', 'Df') else _other(side)
        for el in sources:
            b, = self.bonds_of[el.name]
            self.propagate(_far(b, el.name))
        # 2. storage in preferred integral causality; derivative causality is reported.
        for kind in ('I', 'C'):
            for el in order:
                if el.kind != kind:
                    continue
                b, = self.bonds_of[el.name]
                integral_sets_effort = kind == 'C'
                current = self.sets_effort(b, el.name)
                if current is None:
                    self.assign(b, el.name, integral_sets_effort, '')
                elif current != integral_sets_effort:
                    raise BondGraphError(
                        f"{kind} '{el.name}' is forced into derivative causality by"
                        f" '{_far(b, el.name)}'; merge it with the storage that fixes its"
                        f" {'flow' if kind == 'I' else 'effort'} or add a compliance")
        # 3. resistors: a free choice closes an algebraic loop.
        free = []
        for el in order:
            if el.kind == 'R':
                b, = self.bonds_of[el.name]
                if self.sets_effort(b, el.name) is None:
                    free.append(el.name)
                    # Resistance causality (flow in, effort out) where the law allows it.
                    sets_effort = 'effort_law' in el.params or 'r' in el.params
                    self.assign(b, el.name, sets_effort, '')
        # 4. bonds inside the junction structure still free.
        for b in g.bonds:
            if self.effort_by[b.index] is None:
                self.assign(b, b.tail, True, '')
        return Causality(tuple(self.effort_by), tuple(free))  # type: ignore[arg-type]


def _far(bond: Bond, name: str) -> str:
    return bond.head if bond.tail == name else bond.tail


def assign_causality(graph: BondGraph) -> Causality:
    """
    Run SCAP on a validated graph.

    :raises BondGraphError: on a causal conflict or derivative causality, naming the element.
    """
    graph.validate()
    return _Assigner(graph).run()
