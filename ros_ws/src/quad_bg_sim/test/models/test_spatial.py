"""The 3D body's Euler junction structure and the standing 3D quadruped."""

import numpy as np
import pytest
import sympy as sp

from quad_bg_sim.bondgraph import BondGraph
from quad_bg_sim.bondgraph.codegen import compile_equations
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.integrate import make_solver
from quad_bg_sim.contact import LegContact
from quad_bg_sim.models import build_model
from quad_bg_sim.models.spatial import add_rigid_body
from quad_bg_sim.plant import Plant
from quad_gait.controller import GaitController, servo_builder
from quad_gait.gaits import load_gaits, resolve_gait
from quad_gait.servo import load_servo

INERTIA = (1.0, 2.0, 3.0)


def _free_body() -> BondGraph:
    g = BondGraph('free_body')
    for name, value in (('M_total', 5.0), ('I_bx', INERTIA[0]), ('I_by', INERTIA[1]),
                        ('I_bz', INERTIA[2]), ('quaternion_gain', 1.0)):
        g.parameter(name, value)
    add_rigid_body(g, gravity=False)
    return g


def test_euler_junction_structure_gives_newton_euler():
    eqs = derive(_free_body())
    s = eqs.symbols
    rate = dict(zip(eqs.states, eqs.rates))
    m = s['M_total']
    v = [s[f'p_body_v{k}_inertia'] / m for k in 'xyz']
    jw = [s['I_bx'], s['I_by'], s['I_bz']]
    w = [s[f'p_body_w{k}_inertia'] / j for k, j in zip('xyz', jw)]
    # Thesis Eq. 4.9-4.14 with no external force or moment.
    assert sp.simplify(rate['p_body_vx_inertia'] + m * (v[2] * w[1] - v[1] * w[2])) == 0
    assert sp.simplify(rate['p_body_vy_inertia'] + m * (v[0] * w[2] - v[2] * w[0])) == 0
    assert sp.simplify(rate['p_body_vz_inertia'] + m * (v[1] * w[0] - v[0] * w[1])) == 0
    assert sp.simplify(rate['p_body_wx_inertia'] - w[1] * w[2] * (jw[1] - jw[2])) == 0
    assert sp.simplify(rate['p_body_wy_inertia'] - w[2] * w[0] * (jw[2] - jw[0])) == 0
    assert sp.simplify(rate['p_body_wz_inertia'] - w[0] * w[1] * (jw[0] - jw[1])) == 0


def test_torque_free_tumbling_conserves_energy_and_momentum():
    eqs = derive(_free_body())
    code = compile_equations(eqs)
    params = np.array([eqs.graph.parameters[p] for p in eqs.parameters])
    u = np.zeros(0)
    y = np.array(eqs.initial, dtype=float)
    idx = {n: i for i, n in enumerate(eqs.states)}
    # Spin about the intermediate axis with a small perturbation: unstable, it flips over.
    omega0 = np.array([1e-3, 2.0, 1e-3])
    for k, wk, jk in zip('xyz', omega0, INERTIA):
        y[idx[f'p_body_w{k}_inertia']] = jk * wk
    solver = make_solver('rodas3', lambda t, yy: code.rhs(t, yy, u, params),
                         lambda t, yy: code.jac(t, yy, u, params), 0.0, y, 1e-3)
    energy0 = code.energy(0.0, y, u, params)[0]
    h0 = np.linalg.norm(omega0 * INERTIA)
    wy = []
    for _ in range(20000):
        solver.step()
        h = np.array([solver.y[idx[f'p_body_w{k}_inertia']] for k in 'xyz'])
        wy.append(h[1] / INERTIA[1])
    assert code.energy(0.0, solver.y, u, params)[0] == pytest.approx(energy0, rel=1e-6)
    assert np.linalg.norm(h) == pytest.approx(h0, rel=1e-6)
    assert min(wy) < -1.5 < 1.5 < max(wy)       # the intermediate-axis flip happened
    quaternion = np.array([solver.y[idx[q]] for q in ('qw', 'qx', 'qy', 'qz')])
    assert np.linalg.norm(quaternion) == pytest.approx(1.0, abs=1e-6)


@pytest.fixture(scope='module')
def standing():
    model = build_model('quad3d')
    angles = np.array([0.1047, 0.1047] * 4)
    plant = Plant(model, physics_step=1e-3, initial_angles=angles)
    servo = load_servo('quad3d', model.joints)
    residual = 0.0
    for _ in range(1500):
        currents = servo.currents(plant.joint_positions(), plant.joint_velocities(), angles,
                                  np.zeros(8), np.zeros(8))
        plant.set_currents(currents)
        plant.step(2)
        residual = max(residual, plant.power_balance_residual())
    return model, plant, residual


def _static_loads(model, angles):
    """Foot loads of a rigid body on four springs: force and pitch-moment balance."""
    p = model.parameters
    g, half = p['g'], p['L_leg'] / 2
    mass = p['M_b'] + 8 * p['m_link']
    reach = half * (np.sin(angles[0]) + np.sin(angles[1]))
    front, rear = p['l1'] + reach, -p['l2'] + reach
    # Link weights act at their centres: their moment about the centre of gravity.
    cm1 = half / 2 * np.sin(angles[0])
    cm2 = half * np.sin(angles[0]) + half / 2 * np.sin(angles[1])
    moment = p['m_link'] * g * 2 * ((p['l1'] + cm1) + (p['l1'] + cm2)
                                    + (-p['l2'] + cm1) + (-p['l2'] + cm2))
    # 2 N_f + 2 N_r = m g ; 2 N_f front + 2 N_r rear = moment of the link weights
    a = np.array([[2.0, 2.0], [2 * front, 2 * rear]])
    n_front, n_rear = np.linalg.solve(a, [mass * g, moment])
    return n_front, n_rear, front, rear


def _contact_stiffness(p, spring):
    """Suspension spring in series with the foot pad."""
    return p[spring] * p['K_pad'] / (p[spring] + p['K_pad'])


def _compression(p, spring, load):
    """Compression of the C1 penalty law under ``load``: past its quadratic first pad_depth."""
    return load / _contact_stiffness(p, spring) + p['pad_depth'] / 2


def test_standing_settles_where_the_suspension_stiffnesses_put_it(standing):
    model, plant, _ = standing
    p = model.parameters
    angles = plant.joint_positions()[:2]
    n_front, n_rear, front, rear = _static_loads(model, angles)
    d_front, d_rear = _compression(p, 'K_f1', n_front), _compression(p, 'K_r1', n_rear)
    idx = {n: i for i, n in enumerate(plant.equations.states)}
    deflection = {leg: -plant.y[idx[f'q_{leg}_suspension']] for leg in model.legs}
    # Within the settling of the lightly damped rear suspension (zeta 0.02) after 3 s.
    assert deflection['rear_left'] == pytest.approx(d_rear, rel=5e-3)
    assert deflection['front_left'] == pytest.approx(d_front, rel=5e-3)
    pose = plant.pose()
    pitch = 2 * np.arcsin(pose[5])
    # The rear sinks by d_rear, the front by d_front: the nose rises by their difference.
    assert -pitch == pytest.approx((d_rear - d_front) / (front - rear), rel=0.05)
    assert abs(pose[4]) < 1e-6 and abs(pose[6]) < 1e-6           # no roll, no yaw


def test_standing_is_steady_and_balances_power(standing):
    _, plant, residual = standing
    assert np.abs(plant.twist()).max() < 1e-3
    assert residual < 1e-9


def _suspension(model, leg='front_left'):
    spring = model.graph.elements[f'{leg}_suspension']
    return spring.params['effort_law'], spring.params['energy']


def test_penalty_law_is_c1_and_its_energy_is_the_springs():
    model = build_model('quad3d')
    p = model.parameters
    effort, energy = _suspension(model)
    q = sp.Symbol('q')
    env = {sp.Symbol(k): v for k, v in model.graph.parameters.items()}
    e = sp.lambdify(q, sp.sympify(effort, locals={'q': q}).subs(env), 'math')
    h = sp.lambdify(q, sp.sympify(energy, locals={'q': q}).subs(env), 'math')
    w, k = p['pad_depth'], _contact_stiffness(p, 'K_f1')
    # e = dH/dq everywhere (central differences), no force above the ground.
    dq = 1e-9
    for x in np.linspace(-5 * w, 2 * w, 701):
        assert e(x) == pytest.approx((h(x + dq) - h(x - dq)) / (2 * dq), rel=1e-4, abs=1e-2)
    assert e(1e-3) == 0.0 and h(1e-3) == 0.0
    # Continuous force and stiffness at the ground and at the end of the pad's soft first part.
    for x in (0.0, -w):
        assert e(x + 1e-12) == pytest.approx(e(x - 1e-12), abs=1e-3)
        slope_above = (e(x + 2e-9) - e(x + 1e-9)) / 1e-9
        slope_below = (e(x - 1e-9) - e(x - 2e-9)) / 1e-9
        assert slope_above == pytest.approx(slope_below, abs=1e-3 * k)
    # Past pad_depth the law is the series stiffness, offset by half the soft part.
    assert -e(-3 * w) == pytest.approx(k * 2.5 * w, rel=1e-9)


def test_swing_lift_is_the_range_of_the_schedules_vertical_reach():
    model = build_model('quad3d')
    p = model.parameters
    gait = load_gaits()['trot']
    t = np.arange(0.0, 2.0, 1e-3)
    angles = np.array([gait.reference(x, model.joints)[0] for x in t])
    reach = p['L_leg'] / 2 * (np.cos(angles[:, ::2]) + np.cos(angles[:, 1::2]))
    spread = reach.max() - reach.min()
    # A swinging foot clears the lowest stance foot of a level body, with no more than 5 mm
    # to spare: the lift is the schedules' number, not a tuned one.
    assert spread <= p['swing_lift'] < spread + 5e-3


@pytest.fixture(scope='module')
def lifted():
    """Stand for 1 s, then switch the front-left leg to swing for 0.1 s."""
    model = build_model('quad3d')
    angles = np.array([0.1047, 0.1047] * 4)
    plant = Plant(model, physics_step=1e-3, initial_angles=angles)
    servo = load_servo('quad3d', model.joints)

    def hold(n):
        residual = 0.0
        for _ in range(n):
            currents = servo.currents(plant.joint_positions(), plant.joint_velocities(),
                                      angles, np.zeros(8), np.zeros(8))
            plant.set_currents(currents)
            plant.step(2)
            residual = max(residual, plant.power_balance_residual())
        return residual

    hold(500)
    # The plant's contact rule keeps a leg that does not move in its state: set swing directly.
    plant.u[plant.equations.inputs.index('stance_front_left')] = 0.0
    t0, e0, stored0 = plant.t, plant.energy_totals(), plant.stored_energy()
    residual = hold(50)
    return model, plant, plant.t - t0, e0, stored0, residual


def test_lift_follows_the_swing_with_its_time_constant(lifted):
    model, plant, elapsed, _, _, _ = lifted
    p = model.parameters
    idx = plant._state_index
    expected = p['swing_lift'] * (1 - np.exp(-elapsed / p['lift_time']))
    assert plant.y[idx['lift_front_left']] == pytest.approx(expected, rel=1e-3)
    assert plant.y[idx['lift_rear_left']] == 0.0
    # The foot is off the ground (no spring force); the other three carry the body.
    assert plant.y[idx['q_front_left_suspension']] > 0.0
    assert np.isfinite(plant.y).all()


def test_lifting_balances_power_and_energy(lifted):
    _, plant, _, e0, stored0, residual = lifted
    assert residual < 1e-9
    e1 = plant.energy_totals()
    delta = {k: e1[k] - e0[k] for k in e1}
    sources = sum(v for k, v in delta.items() if k.startswith(('drive_', 'source_')))
    dissipated = sum(v for k, v in delta.items() if k.startswith('dissipated_'))
    stored = plant.stored_energy() - stored0
    throughput = max(abs(sources), abs(dissipated), abs(stored))
    assert abs(delta['source_suspension_lift']) > 0.0          # the lift's actuator works
    # Integration accuracy, not structure: the lift's rate steps at the switch and the foot
    # unloads within a fraction of a step (0.2 % at 1 ms, 0.03 % at 0.25 ms).
    assert abs(sources - stored - dissipated) < 5e-3 * throughput


def _walk(model_id: str, gait: str, seconds: float):
    """Run a gait through the runner's loop; return the plant, start, max |rpy|, residual."""
    model = build_model(model_id)
    gait, _ = resolve_gait(gait, model.name, model.legs)
    controller = GaitController(gait, servo_builder(model.name), joints=model.joints)
    plant = Plant(model, physics_step=1e-3,
                  initial_angles=controller.gait.reference(0.0, model.joints)[0])
    attitude, residual, start = [], 0.0, plant.pose()[:3].copy()
    for k in range(int(round(seconds / 2e-3))):
        _, _, currents = controller.command(round(k * 2e-3, 9), plant.joint_positions(),
                                            plant.joint_velocities())
        plant.set_currents(currents)
        plant.step(2)
        qw, qx, qy, qz = plant.pose()[3:]
        attitude.append((np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy)),
                         np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1.0, 1.0)),
                         np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))))
        residual = max(residual, plant.power_balance_residual())
    return plant, start, np.abs(np.array(attitude)).max(axis=0), residual


@pytest.mark.parametrize('gait', ['trot', 'pace', 'bound', 'amble'])
def test_touchdowns_integrate_with_the_thesis_stiffness(gait):
    # Feet lift off and touch down in the first 1.1 s; the front suspension has the thesis'
    # K_f1 = 1e10 N/m, in series with the pad.
    assert build_model('quad3d').parameters['K_f1'] == 1e10
    plant, _, _, residual = _walk('quad3d', gait, 1.1)
    assert np.isfinite(plant.y).all()
    assert plant.contact_switches >= 2
    assert residual < 1e-9


def _inside_margin(points: np.ndarray) -> float:
    """Signed distance [m] of the origin inside the convex polygon ``points`` (any order)."""
    centre = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    ring = points[order]
    margins = []
    for a, b in zip(ring, np.roll(ring, -1, axis=0)):
        edge = b - a
        inward = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
        margins.append(float(np.dot(-a, inward)))
    return min(margins)


def test_amble_leaves_the_centre_of_mass_outside_when_a_rear_leg_swings():
    # Why the 3D amble tips (docs/model.md §9): the schedules keep every foot ahead of its hip.
    model = build_model('quad3d')
    p = model.parameters
    gait = load_gaits()['amble']
    half = p['L_leg'] / 2
    contacts = {leg: LegContact(p['hysteresis']) for leg in model.legs}
    t = np.arange(0.0, 4.0, 1e-3)
    angles = np.array([gait.reference(x, model.joints)[0] for x in t])
    for i, leg in enumerate(model.legs):
        contacts[leg].reset(angles[0, 2 * i])
    worst = {}
    for k in range(len(t)):
        for i, leg in enumerate(model.legs):
            contacts[leg].update(angles[k, 2 * i])
        stance = [contacts[leg].stance for leg in model.legs]
        if sum(stance) != 3:
            continue
        feet = np.array([[model.hips[leg][0] + half * (np.sin(angles[k, 2 * i])
                                                       + np.sin(angles[k, 2 * i + 1])),
                          model.hips[leg][1]]
                         for i, leg in enumerate(model.legs) if stance[i]])
        swinging = model.legs[stance.index(False)]
        worst[swinging] = min(worst.get(swinging, np.inf), _inside_margin(feet))
    assert set(worst) == set(model.legs)
    assert worst['front_left'] > 0.02 and worst['front_right'] > 0.02
    assert worst['rear_left'] < -0.02 and worst['rear_right'] < -0.02


# -- quad3d_held: the hips held by their suspensions (the thesis' reading) ---------------------
def test_held_hips_rest_on_the_suspensions_at_the_static_deflection():
    # Standing, each hip sinks until its suspension carries its share: total spring force =
    # total weight, and the springs' moments about the centre of mass balance.
    model = build_model('quad3d_held')
    p = model.parameters
    plant = Plant(model, physics_step=1e-3, initial_angles=[0.1047] * len(model.joints))
    servo = load_servo('quad3d_held', model.joints)
    hold = np.full(len(model.joints), 0.1047)
    zero = np.zeros(len(model.joints))
    for _ in range(1500):
        plant.set_currents(servo.currents(plant.joint_positions(), plant.joint_velocities(),
                                          hold, zero, zero))
        plant.step(2)
    idx = {n: i for i, n in enumerate(plant.equations.states)}
    springs = {leg: (p['K_f1'] if leg.startswith('front') else p['K_r1']) for leg in model.legs}
    forces = {leg: -k * p['K_pad'] / (k + p['K_pad']) * plant.y[idx[f'q_{leg}_suspension']]
              for leg, k in springs.items()}
    weight = (p['M_b'] + 8 * p['m_link']) * p['g']
    assert sum(forces.values()) == pytest.approx(weight, rel=2e-3)
    assert all(f > 0 for f in forces.values())
    moment_y = sum(f * model.hips[leg][0] for leg, f in forces.items())
    assert abs(moment_y) < 0.01 * weight * p['l1']     # links' weights ahead of the hips


@pytest.mark.parametrize('gait', ['trot', 'pace', 'bound'])
def test_held_model_walks_forward_with_small_attitude(gait):
    plant, start, (roll, pitch, yaw), residual = _walk('quad3d_held', gait, 4.0)
    assert np.isfinite(plant.y).all()
    assert plant.pose()[0] - start[0] > 0.5, 'the gait carries the body forward'
    # The body rests on its four suspensions: it neither rolls nor pitches by more than a
    # hundredth of a radian (measured over 10 s: 0.004 and 0.007 rad at most).
    assert roll < 0.01 and pitch < 0.01
    assert residual < 1e-9
    if gait == 'bound':
        # Left and right legs move together: the run is mirror-symmetric, no yaw at all.
        assert yaw < 1e-6 and abs(plant.pose()[1] - start[1]) < 1e-5
    elif gait == 'trot':
        # Diagonals with front and rear loads that differ (K_f1 is not K_r1): a slow turn,
        # 0.12 rad in 10 s.
        assert yaw < 0.1


def test_held_amble_is_statically_stable_and_barely_moves():
    plant, start, (roll, pitch, yaw), residual = _walk('quad3d_held', 'amble', 4.0)
    assert roll < 0.005 and pitch < 0.005 and yaw < 0.005
    assert abs(plant.pose()[0] - start[0]) < 0.05
    assert residual < 1e-9
