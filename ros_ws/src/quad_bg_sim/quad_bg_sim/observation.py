"""
What the simulator publishes about one plant state, and the sampler that reads it.

:class:`Observation` holds one state's numbers; :class:`StateSampler` reads one from a
:class:`~quad_bg_sim.plant.Plant`; :func:`advance` steps the plant and says why it failed.
"""

from dataclasses import dataclass

import numpy as np

from quad_gait.protocol import ns_of_time

from .plant import SimulationError


@dataclass
class Observation:
    """
    Everything published about one plant state.

    Arrays are in joint order (theta, omega, torque, drive_power), leg order (stance; traction,
    shape (4, legs): rows F_1, F_2, slip_1, slip_2 along the model's traction axes) and
    power-group order (energies). ``pose`` is x, y, z and the quaternion w, x, y, z in
    ``odom``; ``twist`` the body-frame linear and angular velocity; ``body`` the planar summary
    the run record keeps (x, y, ψ, u, v, ω).
    """

    ns: int
    theta: np.ndarray
    omega: np.ndarray
    torque: np.ndarray
    drive_power: np.ndarray
    energies: np.ndarray
    stored_change: float
    residual: float
    body: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    stance: np.ndarray
    traction: np.ndarray

    def is_finite(self) -> bool:
        """Whether every number of the observation is finite (safe to publish)."""
        return bool(np.isfinite(np.concatenate([
            self.theta, self.omega, self.torque, self.drive_power, self.energies, self.body,
            self.pose, self.twist, self.traction.ravel(),
            [self.stored_change, self.residual]])).all())


class StateSampler:
    """
    Reads a :class:`~quad_bg_sim.plant.Plant` into an :class:`Observation`.

    The bond values are evaluated once per observation and every quantity is taken from them
    as the plant's own methods take it (``motor_torques``, ``traction``, ``powers``, which each
    evaluate them again; the residual is the plant's ``power_balance_residual`` of the powers
    at hand): at 1 kHz that saves a tenth of the period.

    :param plant: the plant observed (its model fixes the joints, legs and power groups).
    :param plant_powers: take the group powers (drive powers, residual) from the plant's own
        evaluation of them (its C kernel's sums where it has one), as the offline runner's
        record does, rather than from the bond values at hand, as the sim node's topics do.
        The two agree to rounding, not bit for bit.
    """

    def __init__(self, plant, plant_powers: bool = False) -> None:
        self.plant_powers = bool(plant_powers)
        model = plant.model
        self.model = model
        self.walking = bool(model.walking)
        self.legs = tuple(model.legs) if self.walking else ()
        self.traction_axes = tuple(model.traction_axes)
        graph = model.graph
        self._n_bonds = len(graph.bonds)
        self._torque_bonds = np.array([graph.ports(p.motor)[1].index for p in model.parts])
        self._traction_bonds = np.array(
            [[graph.bonds_of(f'{leg}_traction_{axis}')[0].index for axis in self.traction_axes]
             for leg in self.legs], dtype=int).reshape(len(self.legs), 2)
        names = plant.power_names
        self._drive = np.array([names.index(f'drive_{j}') for j in model.joints])

    def observe(self, plant) -> Observation:
        """Observe the plant's current state."""
        efforts, flows = plant.bond_values()
        if self.plant_powers:
            powers = plant.group_powers()
        else:
            with np.errstate(over='ignore', invalid='ignore'):
                # A diverging state shows as non-finite values (Observation.is_finite), not
                # warnings.
                powers = plant.derived.power_matrix @ (efforts * flows)
        traction = np.zeros((4, len(self.legs)))
        if self.walking:
            b = self._traction_bonds
            # The resistor's effort opposes the slip; the force on the foot is its negative.
            traction[0], traction[1] = -efforts[b[:, 0]], -efforts[b[:, 1]]
            traction[2], traction[3] = flows[b[:, 0]], flows[b[:, 1]]
        pose, twist = plant.pose(), plant.twist()
        return Observation(
            ns=ns_of_time(plant.t), theta=plant.joint_positions(),
            omega=plant.joint_velocities(), torque=efforts[self._torque_bonds],
            drive_power=powers[self._drive], energies=plant.energies.copy(),
            stored_change=plant.stored_energy() - plant.initial_energy,
            residual=plant.power_balance_residual(powers), body=plant.body_state(pose, twist),
            pose=pose, twist=twist,
            stance=np.array([plant.contacts[leg].stance for leg in self.legs], dtype=bool),
            traction=traction)


def advance(plant, n: int) -> str | None:
    """
    Step the plant ``n`` physics steps.

    :return: None, or why the integrator failed (it raised, or the state is not finite).
    """
    try:
        plant.step(n)
    except (SimulationError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return f'{type(exc).__name__}: {exc}'
    if not np.all(np.isfinite(plant.y)):
        return 'the state is not finite'
    return None
