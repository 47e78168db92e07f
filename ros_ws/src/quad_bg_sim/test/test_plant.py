"""
The plant: energy bookkeeping, reset, stepping, inputs and the shapes of what it reports.

Closed forms are the actuated link's (MODEL.md §3): a current source on the shunt R_sh = 1/C_m,
the armature R_m and the gyrator μ (no coil inductance), the rotor coupled to the link by a
very large damping K_m.
"""

import math

import numpy as np
import pytest

from quad_bg_sim.models import build_model
from quad_bg_sim.plant import Plant


@pytest.fixture(scope='module')
def leg_model():
    return build_model('leg')


def leg_constants(model):
    p = model.parameters
    mu = np.array([p[f'mu_{j}'] for j in model.joints])
    return 1.0 / p['C_m'], p['R_m'], mu


def group_sums(energies: dict[str, float]) -> tuple[float, float]:
    supplied = sum(v for k, v in energies.items() if k.startswith(('drive_', 'source_')))
    dissipated = sum(v for k, v in energies.items() if k.startswith('dissipated_'))
    return supplied, dissipated


def test_a_straight_leg_without_current_stays_exactly_at_rest(leg_model):
    plant = Plant(leg_model, initial_angles=[0.3, 0.3])
    y0 = plant.y.copy()
    plant.step(200)
    np.testing.assert_array_equal(plant.y, y0)
    assert not plant.energies.any()
    assert plant.stored_energy() == plant.initial_energy == 0.0
    np.testing.assert_array_equal(plant.joint_positions(), [0.3, 0.3])


def test_a_bent_leg_starts_with_the_knee_spring_energy_and_loses_it_to_the_motors(leg_model):
    # The knee spring is relaxed with the leg straight: bent by Δθ it holds K_1 Δθ² / 2. With
    # no current the drives deliver nothing; the motors, turned by the spring, brake it.
    plant = Plant(leg_model, initial_angles=[0.3, -0.2])
    assert plant.initial_energy == pytest.approx(0.5 * leg_model.parameters['K_1'] * 0.5 ** 2,
                                                 rel=1e-12)
    plant.step(500)
    energies = plant.energy_totals()
    supplied, dissipated = group_sums(energies)
    stored = plant.stored_energy() - plant.initial_energy
    assert supplied == 0.0 and dissipated > 0
    assert stored == pytest.approx(-dissipated, rel=1e-3)


def test_a_current_step_at_rest_splits_between_shunt_and_armature(leg_model):
    # At rest there is no back EMF: the coil takes i R_sh / (R_sh + R_m) of the current, the
    # motor torque is μ times that, and every watt the drive delivers is dissipated.
    r_sh, r_m, mu = leg_constants(leg_model)
    plant = Plant(leg_model)
    i = np.array([2.0, -1.0])
    plant.set_currents(i)
    coil = i * r_sh / (r_sh + r_m)
    np.testing.assert_allclose(plant.motor_torques(), mu * coil, rtol=1e-12)
    powers = plant.powers()
    drive = i ** 2 * r_sh * r_m / (r_sh + r_m)
    np.testing.assert_allclose([powers[f'drive_{j}'] for j in leg_model.joints], drive,
                               rtol=1e-12)
    assert powers['dissipated_armature_resistance'] == pytest.approx(r_m * (coil ** 2).sum())
    assert powers['dissipated_shunt_resistance'] == pytest.approx(
        r_sh * ((i - coil) ** 2).sum())
    assert powers['mechanical'] == 0.0 and powers['storage'] == 0.0


def test_constant_currents_spin_the_leg_up_to_the_back_emf_speed(leg_model):
    # The knee spring and the rotor-link damping are internal: the leg turns as one body until
    # the motors' torques cancel, Σ μ_k (R_sh i_k − μ_k ω) = 0, so
    # ω∞ = R_sh Σ μ_k i_k / Σ μ_k² (up to the coupling's slip τ/K_m, 1e-8 rad/s here).
    r_sh, _, mu = leg_constants(leg_model)
    i = np.array([2.0, -1.0])
    plant = Plant(leg_model)
    plant.set_currents(i)
    plant.step(40_000)
    speed = r_sh * (mu @ i) / (mu @ mu)
    np.testing.assert_allclose(plant.joint_velocities(), [speed, speed], rtol=1e-4)


@pytest.mark.parametrize('model_id, currents', [
    ('leg', [2.0, -1.0]),
    ('biped_single', [3.0, -2.0]),
    ('quad', [1.0, -1.0, 0.5, -0.5, -1.0, 1.0, -0.5, 0.5]),
])
def test_the_energy_balance_closes(model_id, currents):
    # Stored energy change = integral of the storage power = supplied − dissipated energy.
    plant = Plant(build_model(model_id))
    plant.set_currents(currents)
    for _ in range(10):
        plant.step(30)
        assert plant.power_balance_residual() < 1e-9
    energies = plant.energy_totals()
    stored = plant.stored_energy() - plant.initial_energy
    supplied, dissipated = group_sums(energies)
    assert stored > 0 and supplied > 0 and dissipated > 0
    assert energies['storage'] == pytest.approx(stored, rel=1e-3)
    assert supplied - dissipated == pytest.approx(energies['storage'], rel=1e-9, abs=1e-12)


def test_reset_restores_the_initial_state_and_the_same_run_follows(leg_model):
    plant = Plant(leg_model, initial_angles=[0.1, 0.2])
    y0 = plant.y.copy()

    def run():
        plant.set_currents([1.5, -0.5])
        plant.step(300)
        return plant.y.copy(), plant.energies.copy()

    first = run()
    assert plant.t > 0 and plant.energies.any()
    plant.reset([0.1, 0.2])
    assert plant.t == 0.0 and plant.contact_switches == 0
    np.testing.assert_array_equal(plant.y, y0)
    assert not plant.energies.any() and not plant.u.any()
    second = run()
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)


def test_reset_puts_every_foot_in_stance():
    plant = Plant(build_model('quad'))
    plant.set_currents([5.0] * 8)
    plant.step(2000)
    plant.reset()
    assert plant.stance() == dict.fromkeys(plant.model.legs, True)
    assert plant.contact_switches == 0


@pytest.mark.parametrize('native', [True, False])
def test_step_n_is_n_single_steps(leg_model, native):
    a = Plant(leg_model, native=native)
    b = Plant(leg_model, native=native)
    for plant in (a, b):
        plant.set_currents([1.0, 2.0])
    a.step(25)
    for _ in range(25):
        b.step(1)
    assert a.t == b.t
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.energies, b.energies)


def test_the_c_kernel_and_the_python_programs_agree(leg_model):
    native, python = Plant(leg_model), Plant(leg_model, native=False)
    if native.native is None:
        pytest.skip('no C compiler: the model has no kernel')
    for plant in (native, python):
        plant.set_currents([1.0, -2.0])
        plant.step(100)
    np.testing.assert_allclose(native.y, python.y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(native.energies, python.energies, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize('angles', [[0.1], [0.1, 0.2, 0.3], [0.1, math.nan], [math.inf, 0]])
def test_bad_initial_angles_are_one_line_naming_them(leg_model, angles):
    with pytest.raises(ValueError, match=r'^initial_angles: expected 2 finite angles$'):
        Plant(leg_model, initial_angles=angles)


@pytest.mark.parametrize('currents', [[1.0], [1.0, 2.0, 3.0], [1.0, math.nan], [math.inf, 0]])
def test_bad_currents_are_one_line_naming_them(leg_model, currents):
    plant = Plant(leg_model)
    with pytest.raises(ValueError, match=r'^currents: ') as info:
        plant.set_currents(currents)
    assert '\n' not in str(info.value)


def test_observations_are_copies(leg_model):
    plant = Plant(leg_model, initial_angles=[0.1, 0.2])
    plant.joint_positions()[:] = 9.0
    np.testing.assert_array_equal(plant.joint_positions(), [0.1, 0.2])


@pytest.mark.parametrize('model_id', ['leg', 'biped_single', 'quad', 'quad3d_held'])
def test_shapes_and_keys_of_what_the_plant_reports(model_id):
    model = build_model(model_id)
    plant = Plant(model)
    plant.set_currents(np.linspace(-1.0, 1.0, len(model.joints)))
    plant.step(20)
    nj = len(model.joints)
    assert plant.joint_positions().shape == (nj,) and plant.joint_velocities().shape == (nj,)
    assert plant.motor_torques().shape == (nj,)
    efforts, flows = plant.bond_values()
    assert efforts.shape == flows.shape == (len(model.graph.bonds),)
    pose, twist, body = plant.pose(), plant.twist(), plant.body_state()
    assert pose.shape == (7,) and twist.shape == (6,) and body.shape == (6,)
    assert np.linalg.norm(pose[3:]) == pytest.approx(1.0, abs=1e-12)
    assert list(plant.powers()) == list(plant.power_names) == list(plant.energy_totals())
    assert len(plant.energies) == len(plant.power_names)
    for group in [f'drive_{j}' for j in model.joints] + ['mechanical', 'storage']:
        assert group in plant.power_names
    legs = tuple(model.legs) if model.walking else ()
    assert tuple(plant.stance()) == legs and tuple(plant.traction()) == legs
    for leg, values in plant.traction().items():
        assert len(values) == 4 and all(math.isfinite(v) for v in values), leg
    if not model.walking:
        np.testing.assert_array_equal(pose, [0, 0, 0, 1, 0, 0, 0])
        np.testing.assert_array_equal(twist, np.zeros(6))
    elif not model.spatial:
        # Planar: z, roll and pitch are zero, the heading is the state ψ.
        assert pose[2] == 0.0 and pose[4] == pose[5] == 0.0
        assert twist[2] == twist[3] == twist[4] == 0.0
        assert body[2] == pytest.approx(2 * math.atan2(pose[6], pose[3]))
    np.testing.assert_array_equal(body[[0, 1]], pose[[0, 1]])
    np.testing.assert_array_equal(body[[3, 4, 5]], twist[[0, 1, 5]])
