"""The 3D body's Euler junction structure and the standing 3D quadruped."""

import numpy as np
import pytest
import sympy as sp

from quad_bg_sim.bondgraph import BondGraph
from quad_bg_sim.bondgraph.codegen import compile_equations
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.integrate import make_solver
from quad_bg_sim.models import build_model
from quad_bg_sim.models.spatial import add_rigid_body
from quad_bg_sim.plant import Plant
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
    plant = Plant(model, step=1e-3, initial_angles=angles)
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


def test_standing_settles_where_the_suspension_stiffnesses_put_it(standing):
    model, plant, _ = standing
    p = model.parameters
    angles = plant.joint_positions()[:2]
    n_front, n_rear, front, rear = _static_loads(model, angles)
    d_front, d_rear = n_front / p['K_f1'], n_rear / p['K_r1']
    idx = {n: i for i, n in enumerate(plant.equations.states)}
    deflection = {leg: -plant.y[idx[f'q_{leg}_suspension']] for leg in model.legs}
    assert deflection['rear_left'] == pytest.approx(d_rear, rel=0.02)
    assert deflection['front_left'] == pytest.approx(d_front, abs=1e-6)
    pose = plant.pose()
    pitch = 2 * np.arcsin(pose[5])
    # The rear sinks by d_rear, the front by d_front: the nose rises by their difference.
    assert -pitch == pytest.approx((d_rear - d_front) / (front - rear), rel=0.05)
    assert abs(pose[4]) < 1e-6 and abs(pose[6]) < 1e-6           # no roll, no yaw


def test_standing_is_steady_and_balances_power(standing):
    _, plant, residual = standing
    assert np.abs(plant.twist()).max() < 1e-3
    assert residual < 1e-9
