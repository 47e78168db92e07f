"""
The simulated robot: a model's derived equations under a fixed-step integrator.

Motor currents are held zero-order between :meth:`Plant.set_currents` calls; each leg's contact
state is updated from its Link1 angle after every step (a property of the plant, MODEL.md §8).
Energies are integrated alongside (trapezoidal rule on each step's end-point powers, with the
inputs of that step), grouped as the run metrics need them: the electrical energy each motor
drive delivers (its source bond's e·f), the mechanical work of the motors (τ·ω at the gyrators)
and the energy each class of dissipative element takes (``role`` of the R elements).

Nothing here imports rclpy: the offline runner and the simulator node both step this class.
"""

from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping, Sequence

import numpy as np
import sympy as sp

from .bondgraph.codegen import compile_equations, compile_source, generate_source
from .bondgraph.equations import derive, StateEquations
from .bondgraph.integrate import DEFAULT_METHOD, make_solver, METHODS, ReferenceSolver
from .contact import LegContact
from .models import build_model, Model


REFERENCE_METHODS = {name for name, cls in METHODS.items() if issubclass(cls, ReferenceSolver)}


@dataclass(frozen=True)
class Derived:
    """A model structure's equations and generated code (shared by plants of one model id)."""

    equations: StateEquations
    rhs: object
    jac: object
    bonds: object
    energy: object
    powers: object
    power_names: tuple[str, ...]


def _power_groups(model: Model, eqs: StateEquations) -> dict[str, sp.Expr]:
    groups: dict[str, sp.Expr] = {}
    for part in model.parts:
        groups[f'drive_{part.joint}'] = -eqs.power_in[part.source]
    mech = sp.Integer(0)
    for part in model.parts:
        _, out = model.graph.ports(part.motor)
        mech += eqs.efforts[out.index] * eqs.flows[out.index]
    groups['mechanical'] = mech
    for el in model.graph.elements.values():
        if el.kind == 'R':
            key = f'dissipated_{el.role}'
            groups[key] = groups.get(key, sp.Integer(0)) + eqs.power_in[el.name]
    groups['storage'] = sp.Add(*[eqs.power_in[el.name] for el in model.graph.elements.values()
                                 if el.kind in ('I', 'C')])
    return groups


@lru_cache(maxsize=None)
def derived_for(model_id: str, structure: tuple[str, ...]) -> Derived:
    """Derive and generate code once per model structure (parameters stay symbolic)."""
    model = build_model(model_id)
    eqs = derive(model.graph)
    code = compile_equations(eqs)
    groups = _power_groups(model, eqs)
    powers = compile_source(generate_source(eqs, 'powers', list(groups.values()),
                                            result='array'), 'powers')
    return Derived(eqs, code.rhs, code.jac, code.bonds, code.energy, powers, tuple(groups))


def _structure(model: Model) -> tuple[str, ...]:
    return tuple(model.graph.elements) + tuple(model.graph.parameters)


class Plant:
    """
    One simulated robot.

    :param model: a built model (see :func:`~quad_bg_sim.models.build_model`).
    :param step: physics step [s].
    :param method: integrator (a key of :data:`~quad_bg_sim.bondgraph.integrate.METHODS`).
    :param initial_angles: joint angles at t = 0 [rad], shape (n_joints,); default 0.
    """

    def __init__(self, model: Model, step: float = 1e-3, method: str = DEFAULT_METHOD,
                 initial_angles: Sequence[float] | None = None,
                 solver_options: Mapping[str, object] | None = None) -> None:
        self.model = model
        self.derived = derived_for(model.id, _structure(model))
        eqs = self.derived.equations
        self.equations = eqs
        self.P = np.array([model.graph.parameters[p] for p in eqs.parameters])
        self.u = np.zeros(len(eqs.inputs))
        idx_in = {name: i for i, name in enumerate(eqs.inputs)}
        idx_st = {name: i for i, name in enumerate(eqs.states)}
        self._current_idx = np.array([idx_in[p.current] for p in model.parts])
        self._angle_idx = np.array([idx_st[p.angle] for p in model.parts])
        self._link_p_idx = np.array([idx_st[f'p_{p.joint}_link_inertia'] for p in model.parts])
        self._link_inertia = np.array([model.parameters['I_w'] for _ in model.parts])
        self._knee_idx = {leg: idx_st[f'q_{spring}'] for leg, spring in model.knees.items()}
        self._torque_bond = np.array([model.graph.ports(p.motor)[1].index for p in model.parts])
        self._n_bonds = len(model.graph.bonds)
        self.legs = model.legs
        self.contacts: dict[str, LegContact] = {}
        self._stance_idx: dict[str, int] = {}
        self._upper_idx: dict[str, int] = {}
        if model.walking:
            h = model.parameters['hysteresis']
            for leg in model.legs:
                self.contacts[leg] = LegContact(h)
                self._stance_idx[leg] = idx_in[f'stance_{leg}']
                upper = next(p for p in model.parts if model.leg_of(p.joint) == leg)
                self._upper_idx[leg] = idx_st[upper.angle]
            self._body_idx = [idx_st[n] for n in ('x', 'y', 'psi', 'p_body_u_inertia',
                                                  'p_body_v_inertia', 'p_body_w_inertia')]
        self._traction_bonds = {
            leg: tuple(model.graph.bonds_of(f'{leg}_traction_{axis}')[0].index
                       for axis in ('t', 'n')) for leg in self.contacts}
        self.power_names = self.derived.power_names
        self.method = method
        self._solver_options = dict(solver_options or {})
        self._step = float(step)
        self.reset(initial_angles)

    # -- control --------------------------------------------------------------------------
    def reset(self, initial_angles: Sequence[float] | None = None) -> None:
        """Return to t = 0: at rest, joints at ``initial_angles``, all feet in stance."""
        eqs = self.equations
        y = np.array(eqs.initial, dtype=float)
        angles = np.zeros(len(self.model.parts)) if initial_angles is None \
            else np.asarray(initial_angles, dtype=float)
        if angles.shape != (len(self.model.parts),) or not np.isfinite(angles).all():
            raise ValueError(f'initial_angles: expected {len(self.model.parts)} finite angles')
        y[self._angle_idx] = angles
        for leg, k in self._knee_idx.items():
            # The knee spring is relaxed with the leg straight: q = θ1 − θ2.
            upper, lower = (i for i, p in enumerate(self.model.parts)
                            if self.model.leg_of(p.joint) == leg)
            y[k] = angles[upper] - angles[lower]
        self.u[:] = 0.0
        for leg, contact in self.contacts.items():
            contact.reset(y[self._upper_idx[leg]], stance=True)
            self.u[self._stance_idx[leg]] = 1.0
        rhs, jac, P = self.derived.rhs, self.derived.jac, self.P
        u = self.u
        options = dict(self._solver_options)
        if self.method not in REFERENCE_METHODS:
            # Inputs are held over each step and no model element reads t: F is autonomous.
            options.setdefault('autonomous', True)
        self.solver = make_solver(self.method, lambda t, yy: rhs(t, yy, u, P),
                                  lambda t, yy: jac(t, yy, u, P), 0.0, y, self._step, **options)
        self.energies = np.zeros(len(self.power_names))
        self._powers = self.derived.powers(0.0, y, u, P)
        self._powers_fresh = True
        self.initial_energy = self.stored_energy()
        self.contact_switches = 0

    @property
    def t(self) -> float:
        return self.solver.t

    @property
    def y(self) -> np.ndarray:
        return self.solver.y

    @property
    def step_size(self) -> float:
        return self._step

    def set_currents(self, currents: Sequence[float]) -> None:
        """Hold these motor currents [A] (joint order) from now on."""
        self.u[self._current_idx] = currents
        self._powers_fresh = False

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, updating contact and energies after each."""
        solver, powers, u, P = self.solver, self.derived.powers, self.u, self.P
        h = self._step
        for _ in range(n):
            if not self._powers_fresh:
                self._powers = powers(solver.t, solver.y, u, P)
            solver.step()
            new = powers(solver.t, solver.y, u, P)
            self.energies += 0.5 * h * (self._powers + new)
            self._powers = new
            self._powers_fresh = True
            if self.contacts:
                y = solver.y
                for leg, contact in self.contacts.items():
                    if contact.update(y[self._upper_idx[leg]]):
                        u[self._stance_idx[leg]] = 1.0 if contact.stance else 0.0
                        self._powers_fresh = False
                        self.contact_switches += 1

    # -- observation ------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """Link angles from the vertical [rad], joint order."""
        return self.solver.y[self._angle_idx].copy()

    def joint_velocities(self) -> np.ndarray:
        """Link angular velocities [rad/s], joint order."""
        return self.solver.y[self._link_p_idx] / self._link_inertia

    def bond_values(self) -> tuple[np.ndarray, np.ndarray]:
        """Every bond's effort and flow at the current state and inputs."""
        v = self.derived.bonds(self.solver.t, self.solver.y, self.u, self.P)
        return v[:self._n_bonds], v[self._n_bonds:]

    def motor_torques(self) -> np.ndarray:
        """Motor torques [N m] at the gyrators' mechanical ports, joint order."""
        efforts, _ = self.bond_values()
        return efforts[self._torque_bond]

    def powers(self) -> dict[str, float]:
        """Return the grouped powers [W] at the current state (drive_<joint>, mechanical, ...)."""
        values = self.derived.powers(self.solver.t, self.solver.y, self.u, self.P)
        return dict(zip(self.power_names, values.tolist()))

    def energy_totals(self) -> dict[str, float]:
        """Energies [J] integrated since the last reset, by group."""
        return dict(zip(self.power_names, self.energies.tolist()))

    def stored_energy(self) -> float:
        """Kinetic and spring energy [J] at the current state."""
        return float(self.derived.energy(self.solver.t, self.solver.y, self.u, self.P)[0])

    def stance(self) -> dict[str, bool]:
        """Each leg's contact state."""
        return {leg: c.stance for leg, c in self.contacts.items()}

    def body_state(self) -> np.ndarray:
        """World pose x, y, ψ and body-frame velocities u, v, ω; shape (6,)."""
        if not self.model.walking:
            return np.zeros(6)
        s = self.solver.y[self._body_idx]
        mass, yaw = self.model.parameters['M_b'], self.model.parameters['I_b']
        return np.array([s[0], s[1], s[2], s[3] / mass, s[4] / mass, s[5] / yaw])

    def traction(self) -> dict[str, tuple[float, float, float, float]]:
        """Per leg: traction force on the foot (tangential, normal) [N] and slip (t, n) [m/s]."""
        efforts, flows = self.bond_values()
        out = {}
        for leg, (bt, bn) in self._traction_bonds.items():
            # The resistor's effort opposes the slip; the force on the foot is its negative.
            out[leg] = (-efforts[bt], -efforts[bn], flows[bt], flows[bn])
        return out

    def power_balance_residual(self) -> float:
        """
        Relative power-balance residual at the current instant.

        |Σ source power − d(stored)/dt − Σ dissipation| / (largest of the three), from every
        element's own port power; zero up to rounding when the junction structure conserves
        power.
        """
        p = self.powers()
        source = sum(v for k, v in p.items() if k.startswith('drive_'))
        dissipated = sum(v for k, v in p.items() if k.startswith('dissipated_'))
        scale = max(abs(source), abs(p['storage']), abs(dissipated), 1e-12)
        return abs(source - p['storage'] - dissipated) / scale
