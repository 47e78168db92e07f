"""
The thesis models as bond graphs, built with the engine's Python API from the parameter tables.

``build_model(id)`` returns a :class:`Model`: the graph plus what the simulator needs to drive
and observe it (joint order, current inputs, angle states, contact inputs, body states).
"""

from dataclasses import dataclass, field
from functools import partial
import math
from pathlib import Path
from typing import Callable, Mapping

import sympy as sp

from .legs import add_two_link_leg, JointParts
from .parameters import check_parameters, load_table, merge_tables, ParameterError
from .planar import build_planar
from .spatial import build_spatial, QUAD3D_LEGS
from ..bondgraph import BondGraph

# Parameters of the tables that are data for the record or for the plant, not graph symbols.
_NOT_IN_GRAPH = {'C_m', 'lambda', 'hysteresis', 'I_leg_xx', 'I_leg_zz'}


@dataclass
class Model:
    """
    A model ready to derive and simulate.

    :param joints: joint names in motor order (``<leg>_link1``, ``<leg>_link2`` or
        ``<leg>_link``); the order of ``motor_currents`` and ``joint_states``.
    :param parts: element names of each joint's actuated link, in joint order.
    :param legs: leg names; ``walking`` is True when the legs touch the ground.
    :param hips: each leg's hip position (x, y) in the body frame, metres.
    :param link_lengths: each joint's link length, metres.
    :param parameters: every table value (graph parameters and the rest).
    """

    name: str
    graph: BondGraph
    legs: tuple[str, ...]
    parts: tuple[JointParts, ...]
    walking: bool
    hips: dict[str, tuple[float, float]] = field(default_factory=dict)
    link_lengths: dict[str, float] = field(default_factory=dict)
    knees: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    tables: tuple[str, ...] = ()
    spatial: bool = False
    # Axes of the feet's traction resistors: the leg plane (tangential, normal) of the planar
    # models, the world's x and y for the 3D one.
    traction_axes: tuple[str, str] = ('t', 'n')
    initial_states: Callable[['Model', Mapping[str, float]], dict[str, float]] | None = None

    def initial_values(self, angles: Mapping[str, float]) -> dict[str, float]:
        """Return the initial values of the states that depend on the initial joint angles."""
        return self.initial_states(self, angles) if self.initial_states else {}

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(p.joint for p in self.parts)

    def leg_of(self, joint: str) -> str:
        """Return the leg a joint belongs to."""
        return joint.rsplit('_link', 1)[0]


def _graph_with(name: str, description: str, params: Mapping[str, float]) -> BondGraph:
    g = BondGraph(name)
    g.description = description
    for key, value in params.items():
        if key not in _NOT_IN_GRAPH:
            g.parameter(key, value)
    # The thesis' capacitor with a differentiator acts as a shunt resistance (MODEL.md §3).
    g.parameter('R_sh', 1.0 / params['C_m'])
    return g


def _leg(params: Mapping[str, float]) -> Model:
    g = _graph_with('leg', 'One complete leg on a fixed hip, no ground (thesis §3.2-3.3)',
                    params)
    upper, lower = add_two_link_leg(g, 'leg', 'leg')
    half = params['L_leg'] / 2
    return Model('leg', g, ('leg',), (upper, lower), walking=False,
                 hips={'leg': (0.0, 0.0)}, link_lengths={upper.joint: half, lower.joint: half},
                 knees={'leg': 'leg_knee_spring'})


def _planar(model_id: str, legs: dict, links_per_leg: int, description: str):
    def build(params: Mapping[str, float]) -> Model:
        g = _graph_with(model_id, description, params)
        parts = build_planar(g, legs, links_per_leg)
        hips, lengths, knees = {}, {}, {}
        env = dict(params)
        for leg, (_, (xh, yh), _) in legs.items():
            hips[leg] = (float(sp.sympify(xh).subs(env)), float(sp.sympify(yh).subs(env)))
            for p in parts[leg]:
                lengths[p.joint] = params['L_leg'] / links_per_leg
            if links_per_leg == 2:
                knees[leg] = f'{leg}_knee_spring'
        ordered = tuple(p for leg in legs for p in parts[leg])
        return Model(model_id, g, tuple(legs), ordered, walking=True, hips=hips,
                     link_lengths=lengths, knees=knees)
    return build


def _standing_on_longest_legs(model: Model, angles: Mapping[str, float],
                              held: bool = False) -> dict[str, float]:
    # The body starts level, as high as its longest leg reaches: that foot touches the ground,
    # the others hang above it (their heights are the suspensions' initial states). A held
    # suspension starts undeflected: it holds the hip where it starts.
    p = model.parameters
    half = p['L_leg'] / 2
    reach = {leg: half * (math.cos(angles[f'{leg}_link1']) + math.cos(angles[f'{leg}_link2']))
             for leg in model.legs}
    z0 = p['h'] + max(reach.values())
    values = {'z': z0}
    for leg in model.legs:
        values[f'q_{leg}_suspension'] = 0.0 if held else z0 - p['h'] - reach[leg]
    return values


def _spatial(model_id: str, title: str, held: bool) -> Callable[[Mapping[str, float]], Model]:
    def build(params: Mapping[str, float]) -> Model:
        derived = {**params, 'M_total': params['M_b'] + 8 * params['m_link']}
        g = _graph_with(model_id, title, derived)
        parts = build_spatial(g, held)
        hips, lengths = {}, {}
        for leg, (_, (xh, yh, zh), _) in QUAD3D_LEGS.items():
            hips[leg] = tuple(float(sp.sympify(e).subs(params)) for e in (xh, yh, zh))
            for p in parts[leg]:
                lengths[p.joint] = params['L_leg'] / 2
        ordered = tuple(p for leg in QUAD3D_LEGS for p in parts[leg])
        return Model(model_id, g, tuple(QUAD3D_LEGS), ordered, walking=True, hips=hips,
                     link_lengths=lengths,
                     knees={leg: f'{leg}_knee_spring' for leg in QUAD3D_LEGS}, spatial=True,
                     initial_states=partial(_standing_on_longest_legs, held=held),
                     traction_axes=('x', 'y'))
    return build


_BIPED_LEGS = {'front': ('front', ('l1', '0'), True), 'rear': ('rear', ('-l2', '0'), False)}
_QUAD_LEGS = {
    'front_left': ('front', ('l1', 'c'), True), 'front_right': ('front', ('l1', '-c'), True),
    'rear_left': ('rear', ('-l2', 'c'), False), 'rear_right': ('rear', ('-l2', '-c'), False),
}

# id → (builder, parameter tables)
MODELS: dict[str, tuple[Callable[[Mapping[str, float]], Model], tuple[str, ...]]] = {
    'leg': (_leg, ('table_3_2_leg.yaml',)),
    'biped_single': (_planar('biped_single', _BIPED_LEGS, 1,
                             'Planar biped, one link per leg (thesis §3.4.2)'),
                     ('table_3_3_planar.yaml', 'planar_contact.yaml')),
    'biped': (_planar('biped', _BIPED_LEGS, 2, 'Planar biped, two-link legs (thesis §3.4.3)'),
              ('table_3_3_planar.yaml', 'planar_contact.yaml')),
    'quad': (_planar('quad', _QUAD_LEGS, 2, 'Planar quadruped (thesis §4.2)'),
             ('table_3_3_planar.yaml', 'planar_contact.yaml')),
    'quad3d': (_spatial('quad3d', 'Three-dimensional quadruped (thesis §4.3)', held=False),
               ('table_4_6_quad3d.yaml', 'quad3d_contact.yaml')),
    'quad3d_held': (_spatial('quad3d_held', 'Three-dimensional quadruped, hips held by their'
                             ' suspensions (thesis §4.3)', held=True),
                    ('table_4_6_quad3d.yaml', 'quad3d_contact.yaml')),
}


def model_parameter_names(model_id: str) -> frozenset[str]:
    """Return the names of the parameters of a model: those of its own tables."""
    names: set[str] = set()
    for table in MODELS[model_id][1]:
        names.update(load_table(table))
    return frozenset(names)


def build_model(model_id: str, tables: tuple[str | Path, ...] | None = None,
                overrides: Mapping[str, float] | None = None,
                overrides_source: str = '--set') -> Model:
    """
    Build a thesis model.

    :param tables: parameter files replacing the model's default tables; they may name only
        the parameters of the model's own tables.
    :param overrides: single values replacing table values (names must exist).
    :param overrides_source: where the overrides come from (``--set``, a node parameter), for
        the messages.
    :raises ValueError: unknown model id; :class:`ParameterError` for bad parameters (unknown
        name, value outside its physical range), naming the file or the override source.
    """
    if model_id not in MODELS:
        raise ValueError(f"unknown model '{model_id}' (valid: {', '.join(MODELS)})")
    builder, default_tables = MODELS[model_id]
    names = tuple(str(t) for t in (tables or default_tables))
    loaded = [load_table(t) for t in names]
    if tables:
        known = model_parameter_names(model_id)
        for name, table in zip(names, loaded):
            check_parameters(table, f'{name} (model {model_id})', known)
    params = merge_tables(*loaded, overrides=overrides, overrides_source=overrides_source)
    try:
        model = builder(params)
    except KeyError as exc:
        raise ParameterError(f"model '{model_id}': parameter {exc} missing from"
                             f" {', '.join(names)}") from None
    model.parameters = params
    model.tables = names
    return model


__all__ = ['build_model', 'Model', 'model_parameter_names', 'MODELS', 'ParameterError']
