"""
The simulated robot: a model's derived equations under a fixed-step integrator.

Motor currents are held zero-order between :meth:`Plant.set_currents` calls; each leg's contact
state is updated from its Link1 angle after every step (a property of the plant, MODEL.md §8).
Energies are integrated alongside (trapezoidal rule on each step's end-point powers, with the
inputs of that step), grouped as the run metrics need them: the electrical energy each motor
drive delivers (its source bond's e·f), the mechanical work of the motors (τ·ω at the gyrators)
and the energy each class of dissipative element takes (``role`` of the R elements).

The Rosenbrock methods step on the model's C kernel (:mod:`.bondgraph.native`) where it could be
built, and the energy bookkeeping and bond values come from it too; otherwise, and for the
reference methods, the generated Python programs run. Both give the same numbers to rounding.

Nothing here imports rclpy: the offline runner and the simulator node both step this class.
"""

import contextlib
from dataclasses import dataclass
from functools import lru_cache
import math
from typing import Mapping, Sequence

import numpy as np

from .bondgraph.codegen import compile_graph, CompiledEquations
from .bondgraph.equations import equation_layout, EquationLayout
from .bondgraph.integrate import DEFAULT_METHOD, make_solver, METHODS
from .bondgraph.native import kernel_for, NativeKernel
from .contact import LegContact
from .errors import SimulationError
from .models import build_model, Model


_NO_GUARD = contextlib.nullcontext()


@dataclass(frozen=True)
class Derived:
    """
    A model structure's equations and generated code (shared by plants of one model id).

    ``power_matrix`` (groups × bonds) maps the bonds' e·f products to the group powers.
    ``code`` holds the generated Python programs and ``kernel``, where it was built, their C
    kernel.
    """

    equations: EquationLayout
    code: CompiledEquations
    power_matrix: np.ndarray
    power_names: tuple[str, ...]
    kernel: NativeKernel | None

    def powers(self, t: float, y: np.ndarray, u: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Group powers [W] at a state, in the order of ``power_names`` (Python programs)."""
        v = self.code.bonds(t, y, u, P)
        n = self.power_matrix.shape[1]
        return self.power_matrix @ (v[:n] * v[n:])


def _power_groups(model: Model) -> tuple[tuple[str, ...], np.ndarray]:
    g = model.graph
    rows: dict[str, dict[int, float]] = {}

    def add(group: str, bond: int, weight: float) -> None:
        row = rows.setdefault(group, {})
        row[bond] = row.get(bond, 0.0) + weight

    def into(name: str) -> tuple[int, float]:
        # A one-port's power in is e·f when it is the bond's head, −e·f when it is the tail.
        b, = g.bonds_of(name)
        return b.index, (1.0 if b.head == name else -1.0)

    for part in model.parts:
        add(f'drive_{part.joint}', *_negated(into(part.source)))
    for part in model.parts:
        add('mechanical', g.ports(part.motor)[1].index, 1.0)
    drives = {part.source for part in model.parts}
    for el in g.elements.values():
        if el.kind == 'R':
            add(f'dissipated_{el.role}', *into(el.name))
        elif el.kind in ('Se', 'Sf') and el.name not in drives:
            # Other sources (gravity): the power they deliver.
            add(f'source_{el.role}', *_negated(into(el.name)))
    for el in g.elements.values():
        if el.kind in ('I', 'C'):
            add('storage', *into(el.name))
    matrix = np.zeros((len(rows), len(g.bonds)))
    for i, row in enumerate(rows.values()):
        for bond, weight in row.items():
            matrix[i, bond] = weight
    return tuple(rows), matrix


def _negated(pair: tuple[int, float]) -> tuple[int, float]:
    return pair[0], -pair[1]


@lru_cache(maxsize=None)
def derived_for(model_id: str, structure: tuple[str, ...]) -> Derived:
    """Load (or derive and generate) the code once per model structure; parameters stay symbols."""
    model = build_model(model_id)
    names, matrix = _power_groups(model)
    code = compile_graph(model.graph)
    return Derived(equation_layout(model.graph), code, matrix, names, kernel_for(code))


def _structure(model: Model) -> tuple[str, ...]:
    return tuple(model.graph.elements) + tuple(model.graph.parameters)


class Plant:
    """
    One simulated robot.

    :param model: a built model (see :func:`~quad_bg_sim.models.build_model`).
    :param physics_step: the integrator's fixed step [s] (:meth:`step` takes a number of them).
    :param method: integrator (a key of :data:`~quad_bg_sim.bondgraph.integrate.METHODS`).
    :param initial_angles: joint angles at t = 0 [rad], shape (n_joints,); default 0.
    :param solver_options: keyword options of the method (see
        :func:`~quad_bg_sim.bondgraph.integrate.make_solver`).
    :param native: step and observe on the C kernel where there is one (False: always the
        Python programs, the reference implementation).
    """

    def __init__(self, model: Model, physics_step: float = 1e-3, method: str = DEFAULT_METHOD,
                 initial_angles: Sequence[float] | None = None,
                 solver_options: Mapping[str, object] | None = None,
                 native: bool = True) -> None:
        self.model = model
        self.derived = derived_for(model.name, _structure(model))
        eqs = self.derived.equations
        self.equations = eqs
        self.P = np.array([model.graph.parameters[p] for p in eqs.parameters])
        self.u = np.zeros(len(eqs.inputs))
        code, kernel, u, P = self.derived.code, self.derived.kernel, self.u, self.P
        # Functions of (t, y) with this plant's inputs and parameters.
        self.native = kernel.bind(u, P) if native and kernel is not None else None
        if self.native is not None:
            self.native.set_power_weights(self.derived.power_matrix)
            self._bonds, self._group_powers = self.native.bonds, self.native.group_powers
            self._energy = self.native.energy
        else:
            powers = self.derived.powers
            self._bonds = lambda t, y: code.bonds(t, y, u, P)
            self._group_powers = lambda t, y: powers(t, y, u, P)
            self._energy = lambda t, y: code.energy(t, y, u, P)[0]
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
        gp = model.graph.parameters
        if model.spatial:
            self._pose_idx = [idx_st[n] for n in ('x', 'y', 'z', 'qw', 'qx', 'qy', 'qz')]
            self._twist_idx = [idx_st[f'p_body_{k}_inertia'] for k in
                               ('vx', 'vy', 'vz', 'wx', 'wy', 'wz')]
            self._twist_scale = 1.0 / np.array([gp['M_total']] * 3 + [gp['I_bx'], gp['I_by'],
                                                                      gp['I_bz']])
        elif model.walking:
            self._pose_idx = [idx_st[n] for n in ('x', 'y', 'psi')]
            self._twist_idx = [idx_st[f'p_body_{k}_inertia'] for k in ('u', 'v', 'w')]
            self._twist_scale = 1.0 / np.array([gp['M_b'], gp['M_b'], gp['I_b']])
        self._state_index = idx_st
        self._traction_bonds = {
            leg: tuple(model.graph.bonds_of(f'{leg}_traction_{axis}')[0].index
                       for axis in model.traction_axes) for leg in self.contacts}
        self.power_names = self.derived.power_names
        names = self.power_names
        sources = ('drive_', 'source_')
        self._source_groups = [i for i, k in enumerate(names) if k.startswith(sources)]
        self._dissipated_groups = [i for i, k in enumerate(names) if k.startswith('dissipated_')]
        self._storage_group = names.index('storage')
        self.method = method
        self._solver_options = dict(solver_options or {})
        self._step = float(physics_step)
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
        by_joint = dict(zip(self.model.joints, angles.tolist()))
        for name, value in self.model.initial_values(by_joint).items():
            y[self._state_index[name]] = value
        self.u[:] = 0.0
        for leg, contact in self.contacts.items():
            contact.reset(y[self._upper_idx[leg]], stance=True)
            self.u[self._stance_idx[leg]] = 1.0
        code, P, u = self.derived.code, self.P, self.u
        options = dict(self._solver_options)
        method = METHODS.get(self.method)
        if method is None or method.autonomous_option:
            # Inputs are held over each step and no model element reads t: F is autonomous.
            options.setdefault('autonomous', True)
        # The method steps on the C kernel where it can with these options (see
        # FixedStepSolver.steps_on_kernel), else on the Python programs.
        rhs, jac = code.rhs, code.jac
        self.solver = make_solver(self.method, lambda t, yy: rhs(t, yy, u, P),
                                  lambda t, yy: jac(t, yy, u, P), 0.0, y, self._step,
                                  kernel=self.native, **options)
        self.energies = np.zeros(len(self.power_names))
        self._powers = self._group_powers(0.0, y)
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
    def physics_step(self) -> float:
        """The integrator's fixed step [s]."""
        return self._step

    def set_currents(self, currents: Sequence[float]) -> None:
        """
        Hold these motor currents [A] (joint order) from now on.

        :raises ValueError: unless ``currents`` holds one finite number per motor.
        """
        values = np.asarray(currents, dtype=float)
        if (values.shape != self._current_idx.shape
                or not all(map(math.isfinite, values.tolist()))):
            raise ValueError(f'currents: expected {len(self._current_idx)} finite values, got '
                             f'{np.array2string(values.ravel(), threshold=8)}')
        self.u[self._current_idx] = values
        self._powers_fresh = False

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, updating contact and energies after each."""
        solver, powers, u = self.solver, self._group_powers, self.u
        h = self._step
        for _ in range(n):
            try:
                # The Python programs' overflows raise here; the C kernel reports its own.
                with (np.errstate(over='raise', invalid='raise', divide='raise')
                      if self.native is None else _NO_GUARD):
                    if not self._powers_fresh:
                        self._powers = powers(solver.t, solver.y)
                    solver.step()
                    new = powers(solver.t, solver.y)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
                raise SimulationError(
                    f'{self.model.name}: integration failed at t = {solver.t:.4f} s with a'
                    f' {self._step * 1e3:g} ms {self.method} step ({exc})') from None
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
        v = self._bonds(self.solver.t, self.solver.y)
        return v[:self._n_bonds], v[self._n_bonds:]

    def motor_torques(self) -> np.ndarray:
        """Motor torques [N m] at the gyrators' mechanical ports, joint order."""
        efforts, _ = self.bond_values()
        return efforts[self._torque_bond]

    def powers(self) -> dict[str, float]:
        """Return the grouped powers [W] at the current state (drive_<joint>, mechanical, ...)."""
        return dict(zip(self.power_names, self.group_powers().tolist()))

    def group_powers(self) -> np.ndarray:
        """Return the grouped powers [W] at the current state, in the order of ``power_names``."""
        return self._group_powers(self.solver.t, self.solver.y)

    def energy_totals(self) -> dict[str, float]:
        """Energies [J] integrated since the last reset, by group."""
        return dict(zip(self.power_names, self.energies.tolist()))

    def stored_energy(self) -> float:
        """Kinetic and spring energy [J] at the current state."""
        return float(self._energy(self.solver.t, self.solver.y))

    def stance(self) -> dict[str, bool]:
        """Each leg's contact state."""
        return {leg: c.stance for leg, c in self.contacts.items()}

    def pose(self) -> np.ndarray:
        """Body pose in ``odom``: x, y, z [m] and orientation quaternion w, x, y, z; shape (7,)."""
        if not self.model.walking:
            return np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        s = self.solver.y[self._pose_idx]
        if self.model.spatial:
            return s / np.r_[1.0, 1.0, 1.0, np.full(4, np.linalg.norm(s[3:]))]
        half = 0.5 * s[2]
        return np.array([s[0], s[1], 0.0, math.cos(half), 0.0, 0.0, math.sin(half)])

    def twist(self) -> np.ndarray:
        """Body-frame linear [m/s] and angular [rad/s] velocity (x, y, z each); shape (6,)."""
        if not self.model.walking:
            return np.zeros(6)
        v = self.solver.y[self._twist_idx] * self._twist_scale
        if self.model.spatial:
            return v
        return np.array([v[0], v[1], 0.0, 0.0, 0.0, v[2]])

    def body_state(self, pose: np.ndarray | None = None,
                   twist: np.ndarray | None = None) -> np.ndarray:
        """
        Planar summary: world x, y, heading ψ and body-frame u, v, yaw rate; shape (6,).

        :param pose: :meth:`pose` and :meth:`twist` at the current state, when the caller has
            them at hand (default: evaluated now).
        """
        p = self.pose() if pose is None else pose
        tw = self.twist() if twist is None else twist
        qw, qx, qy, qz = p[3:]
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        if not self.model.spatial:
            yaw = float(self.solver.y[self._pose_idx[2]]) if self.model.walking else 0.0
        return np.array([p[0], p[1], yaw, tw[0], tw[1], tw[5]])

    def traction(self) -> dict[str, tuple[float, float, float, float]]:
        """
        Return, per leg, the traction force on the foot [N] and the slip [m/s].

        Each along the model's two traction axes (the leg plane's tangential and normal axes;
        world x and y in 3D): (F_1, F_2, slip_1, slip_2).
        """
        efforts, flows = self.bond_values()
        out = {}
        for leg, (bt, bn) in self._traction_bonds.items():
            # The resistor's effort opposes the slip; the force on the foot is its negative.
            out[leg] = (-efforts[bt], -efforts[bn], flows[bt], flows[bn])
        return out

    def power_balance_residual(self, powers: np.ndarray | None = None) -> float:
        """
        Relative power-balance residual at the current instant.

        |Σ source power − d(stored)/dt − Σ dissipation| / (largest of the three), from every
        element's own port power; zero up to rounding when the junction structure conserves
        power.

        :param powers: the group powers at the current state [W], in the order of
            ``power_names``, when the caller has them at hand (default: evaluated now).
        """
        p = (self.group_powers() if powers is None else powers).tolist()
        source = sum(p[i] for i in self._source_groups)
        dissipated = sum(p[i] for i in self._dissipated_groups)
        storage = p[self._storage_group]
        scale = max(abs(source), abs(storage), abs(dissipated), 1e-12)
        return abs(source - storage - dissipated) / scale
