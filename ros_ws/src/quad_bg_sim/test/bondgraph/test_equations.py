"""Derived equations of textbook graphs against hand derivations and closed forms."""

import numpy as np
import pytest
import sympy as sp

from quad_bg_sim.bondgraph.codegen import compile_equations
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.integrate import make_solver


def _numeric(graph, inputs=()):
    eqs = derive(graph)
    code = compile_equations(eqs)
    params = np.array([graph.parameters[p] for p in eqs.parameters])
    u = np.array(inputs, dtype=float)
    return eqs, code, params, u


def _integrate(graph, inputs, t_end, method='ros2', h=1e-3):
    eqs, code, params, u = _numeric(graph, inputs)
    solver = make_solver(method, lambda t, y: code.rhs(t, y, u, params),
                         lambda t, y: code.jac(t, y, u, params), 0.0,
                         np.array(eqs.initial, dtype=float), h)
    solver.advance_to(t_end)
    return eqs, code, params, u, solver.y


def test_mass_spring_damper_matches_hand_derivation(textbook):
    eqs = derive(textbook.mass_spring_damper())
    s = eqs.symbols
    p, q, m, k, b, force = (s[n] for n in ('p_mass', 'q_spring', 'm', 'k', 'b', 'F'))
    assert eqs.states == ['p_mass', 'q_spring']
    assert sp.simplify(eqs.rates[0] - (force - k * q - b * p / m)) == 0
    assert sp.simplify(eqs.rates[1] - p / m) == 0
    assert sp.simplify(eqs.energy - (p ** 2 / (2 * m) + k * q ** 2 / 2)) == 0


def test_mass_spring_damper_eigenvalues(textbook):
    m, k, b = 2.0, 50.0, 3.0
    _, code, params, u = _numeric(textbook.mass_spring_damper(m, k, b), [0.0])
    jac = code.jac(0.0, np.zeros(2), u, params)
    expected = np.roots([m, b, k])
    assert np.allclose(sorted(np.linalg.eigvals(jac), key=np.imag),
                       sorted(expected, key=np.imag), rtol=1e-12)


@pytest.mark.parametrize('method', ['ros2', 'rodas3', 'radau'])
def test_rc_decay_is_exponential(textbook, method):
    r, c, q0 = 2.0, 0.5, 1.0
    *_, y = _integrate(textbook.rc(r, c, q0), [], 1.0, method=method, h=1e-3)
    tol = {'ros2': 1e-6, 'rodas3': 1e-8, 'radau': 1e-8}[method]
    assert y[0] == pytest.approx(q0 * np.exp(-1.0 / (r * c)), abs=tol)


def test_rl_step_response(textbook):
    r, ind, v = 4.0, 0.5, 2.0
    *_, y = _integrate(textbook.rl(r, ind), [v], 0.3, method='rodas3', h=1e-4)
    current = y[0] / ind
    assert current == pytest.approx(v / r * (1 - np.exp(-r / ind * 0.3)), rel=1e-7)


def test_dc_motor_reaches_its_steady_speed(textbook):
    r, ind, k, j, b, v = 1.0, 0.5, 0.1, 0.01, 0.001, 12.0
    eqs, *_, y = _integrate(textbook.dc_motor(r, ind, k, j, b), [v], 30.0, h=1e-2)
    speed = y[eqs.states.index('p_rotor')] / j
    assert speed == pytest.approx(k * v / (r * b + k * k), rel=1e-6)


def test_undamped_oscillator_conserves_energy(textbook):
    m, k, x0 = 1.5, 20.0, 0.1
    eqs, code, params, u, y = _integrate(textbook.oscillator(m, k, x0), [], 10.0,
                                         method='radau', h=0.01)
    e0 = 0.5 * k * x0 ** 2
    assert code.energy(0.0, y, u, params)[0] == pytest.approx(e0, rel=1e-8)
    # The fixed-step stiff method damps slightly (it is L-stable); for ros2 the energy error of
    # an oscillator shrinks as h^3 (one order above the method's, as for every even order).
    *_, y_coarse = _integrate(textbook.oscillator(m, k, x0), [], 10.0, h=2e-3)
    *_, y_fine = _integrate(textbook.oscillator(m, k, x0), [], 10.0, h=1e-3)
    drift_coarse = e0 - code.energy(0.0, y_coarse, u, params)[0]
    drift_fine = e0 - code.energy(0.0, y_fine, u, params)[0]
    assert 0 <= drift_fine < drift_coarse < 1e-3 * e0
    assert 2 ** 2.7 < drift_coarse / drift_fine < 2 ** 3.3


def test_linear_algebraic_loop_is_solved(textbook):
    r1, r2 = 0.1, 0.3
    g = textbook.current_driven_resistors(r1, r2)
    eqs = derive(g)
    assert eqs.loops == [('series', 'shunt')]
    s = eqs.symbols
    i, p, mu, jr = s['i'], s['p_rotor'], s['mu'], s['J']
    omega = p / jr
    # Current divider with back-EMF: the branch current is (R1 i − μ ω) / (R1 + R2).
    torque = mu * (s['R1'] * i - mu * omega) / (s['R1'] + s['R2'])
    assert sp.simplify(eqs.rates[0] - torque) == 0


def test_power_balance_is_an_identity_of_the_junction_structure(textbook):
    for graph in (textbook.mass_spring_damper(), textbook.dc_motor(),
                  textbook.current_driven_resistors()):
        eqs = derive(graph)
        assert sp.simplify(sp.Add(*eqs.power_in.values())) == 0


def test_modulated_transformer_follows_its_state(textbook):
    from quad_bg_sim.bondgraph import BondGraph
    # A pendulum-like link: force at the tip of a lever L cos(theta) on a rotating inertia.
    g = BondGraph('lever')
    g.parameter('L', 0.3)
    g.parameter('J', 2.0)
    g.add_input('F')
    g.add('Se', 'push', effort='F')
    g.add('1', 'tip')
    g.add('MTF', 'lever', modulus='L*cos(theta)')
    g.add('1', 'shaft')
    g.add('I', 'rotor', inertia='J')
    g.add('Df', 'rate', integral='theta')
    g.connect('push', 'tip')
    g.connect('shaft', 'lever')
    g.connect('lever', 'tip')
    g.connect('shaft', 'rotor')
    g.connect('shaft', 'rate')
    eqs = derive(g)
    s = eqs.symbols
    assert sp.simplify(eqs.rates[0] - s['F'] * s['L'] * sp.cos(s['theta'])) == 0


def test_nonlinear_resistor_law(textbook):
    from quad_bg_sim.bondgraph import BondGraph
    g = BondGraph('friction')
    g.parameter('m', 3.0)
    g.add('I', 'mass', inertia='m', initial=6.0)
    g.add('1', 'v')
    g.add('R', 'coulomb', effort_law='0.5*tanh(f/0.01)')
    g.connect('mass', 'v')
    g.connect('v', 'coulomb')
    eqs, code, params, u, y = _integrate(g, [], 0.5, h=1e-3)
    # Saturated Coulomb friction decelerates uniformly: p = p0 − 0.5 t while v > 0.
    assert y[0] == pytest.approx(6.0 - 0.5 * 0.5, rel=1e-6)
