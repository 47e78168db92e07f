"""Closed forms, invariants and error paths of the fixed-step integrators."""

import math

import numpy as np
import pytest

from quad_bg_sim.bondgraph.integrate import (
    DEFAULT_METHOD, FixedStepSolver, LINEAR_IMPLICIT_EULER, make_solver, METHODS,
    ReferenceSolver, RODAS3, ROS2, RosenbrockSolver)

ROSENBROCK = ['linear_implicit_euler', 'ros2', 'rodas3']
REFERENCE = ['radau', 'bdf']
ORDER = {'linear_implicit_euler': 1, 'ros2': 2, 'rodas3': 3}
TABLEAUX = [LINEAR_IMPLICIT_EULER, ROS2, RODAS3]


def rc_problem(tau: float = 0.1):
    """Return fun and jac of an RC discharge q' = -q/(RC)."""
    def fun(t, y):
        return -y / tau

    def jac(t, y):
        return np.array([[-1.0 / tau]])
    return fun, jac


def oscillator(omega: float, zeta: float):
    """Return fun and jac of x'' + 2 zeta omega x' + omega^2 x = 0 in the state (x, v)."""
    a = np.array([[0.0, 1.0], [-omega ** 2, -2.0 * zeta * omega]])

    def fun(t, y):
        return a @ y

    def jac(t, y):
        return a
    return fun, jac


def run(solver: FixedStepSolver, steps: int) -> FixedStepSolver:
    for _ in range(steps):
        solver.step()
    return solver


# --- The tableaux -------------------------------------------------------------------------


def order_conditions(tab) -> list[list[float]]:
    """Residuals of the Rosenbrock order conditions (Hairer-Wanner Table IV.7.1), by order."""
    alpha, gamma_ij, b = tab.classical()
    g = tab.gamma
    beta = alpha + gamma_ij - np.diag(np.diag(gamma_ij))
    beta_i = beta.sum(axis=1)
    alpha_i = alpha.sum(axis=1)
    return [
        [b.sum() - 1.0],
        [b @ beta_i - (0.5 - g)],
        [b @ alpha_i ** 2 - 1.0 / 3.0, b @ beta @ beta_i - (1.0 / 6.0 - g + g * g)],
        [b @ alpha_i ** 3 - 0.25, b @ (alpha_i * (alpha @ beta_i)) - (1.0 / 8.0 - g / 3.0),
         b @ beta @ alpha_i ** 2 - (1.0 / 12.0 - g / 3.0),
         b @ beta @ beta @ beta_i - (1.0 / 24.0 - g / 2.0 + 1.5 * g * g - g ** 3)],
    ]


@pytest.mark.parametrize('tab', TABLEAUX, ids=lambda tab: tab.name)
def test_tableau_has_exactly_its_order(tab):
    residuals = order_conditions(tab)
    for conditions in residuals[:tab.order]:
        assert np.allclose(conditions, 0.0, atol=1e-14)
    assert np.max(np.abs(residuals[tab.order])) > 1e-3


@pytest.mark.parametrize('tab', TABLEAUX, ids=lambda tab: tab.name)
def test_tableau_is_consistent_in_time(tab):
    # The stage times and dF/dt weights must be the row sums of the classical coefficients,
    # else a time-dependent F loses order even when the autonomous conditions hold.
    alpha, gamma_ij, _ = tab.classical()
    assert np.allclose(alpha.sum(axis=1), tab.alpha, atol=1e-14)
    assert np.allclose(gamma_ij.sum(axis=1), tab.gamma_sum, atol=1e-14)


@pytest.mark.parametrize('tab', TABLEAUX, ids=lambda tab: tab.name)
def test_tableau_is_l_stable(tab):
    # A-stable: |R| <= 1 on the imaginary axis and in the left half-plane ...
    for y in np.logspace(-3, 8, 300):
        assert abs(tab.stability_function(1j * y)) <= 1.0 + 1e-12
    for radius in np.logspace(-2, 8, 40):
        for angle in np.linspace(0.5 * math.pi, 1.5 * math.pi, 25):
            assert abs(tab.stability_function(radius * np.exp(1j * angle))) <= 1.0 + 1e-12
    # ... and R(z) -> 0 like 1/z as z -> -inf.
    assert abs(tab.stability_function(-1e5)) < 3e-5
    assert abs(tab.stability_function(-1e10)) < 3e-10


# --- Closed forms -----------------------------------------------------------------------------

RC_TOLERANCE = {'linear_implicit_euler': 0.05, 'ros2': 2e-3, 'rodas3': 3e-7,
                'radau': 1e-9, 'bdf': 1e-6}


@pytest.mark.parametrize('method', list(METHODS))
def test_rc_decay_matches_exponential(method):
    tau = 0.1
    fun, jac = rc_problem(tau)
    solver = make_solver(method, fun, jac, 0.0, [1.0], 1e-3)
    assert solver.advance_to(0.5) == 500
    assert solver.t == 0.5
    assert abs(solver.y[0] / math.exp(-0.5 / tau) - 1.0) < RC_TOLERANCE[method]


@pytest.mark.parametrize('method', ROSENBROCK)
def test_rc_decay_is_the_stability_function_to_the_power_n(method):
    tau, h, steps = 0.1, 1e-3, 500
    fun, jac = rc_problem(tau)
    solver = run(make_solver(method, fun, jac, 0.0, [1.0], h, autonomous=True), steps)
    expected = METHODS[method].tableau.stability_function(-h / tau).real ** steps
    assert solver.y[0] == pytest.approx(expected, rel=1e-12)


OSCILLATOR_TOLERANCE = {'linear_implicit_euler': 0.05, 'ros2': 2e-3, 'rodas3': 5e-7,
                        'radau': 1e-9, 'bdf': 1e-6}


@pytest.mark.parametrize('method', list(METHODS))
def test_damped_oscillator_matches_closed_form(method):
    omega, zeta, x0, v0 = 4.0 * math.pi, 0.1, 1.0, 0.5
    fun, jac = oscillator(omega, zeta)
    solver = make_solver(method, fun, jac, 0.0, [x0, v0], 1e-3)
    solver.advance_to(1.0)
    omega_d = omega * math.sqrt(1.0 - zeta ** 2)
    decay = math.exp(-zeta * omega)
    c = (v0 + zeta * omega * x0) / omega_d
    x = decay * (x0 * math.cos(omega_d) + c * math.sin(omega_d))
    v = decay * ((c * omega_d - zeta * omega * x0) * math.cos(omega_d)
                 - (x0 * omega_d + zeta * omega * c) * math.sin(omega_d))
    # Position and velocity over omega: errors in the same units as the amplitude.
    assert max(abs(solver.y[0] - x), abs(solver.y[1] - v) / omega) < OSCILLATOR_TOLERANCE[method]


def energy(y: np.ndarray, omega: float) -> float:
    return 0.5 * (y[1] ** 2 + omega ** 2 * y[0] ** 2)


# On y' = i omega y the energy changes per step by |R(i omega h)|^2 - 1 = O((omega h)^(p+1)) for
# odd p, but O((omega h)^(p+2)) for even p (the leading error term of R is then imaginary there),
# so the drift over a fixed time shrinks like h^p for odd and h^(p+1) for even orders.
ENERGY_ORDER = {'linear_implicit_euler': 1, 'ros2': 3, 'rodas3': 3}
ENERGY_DRIFT_BOUND = {'linear_implicit_euler': 0.03, 'ros2': 2e-5, 'rodas3': 5e-7}


@pytest.mark.parametrize('method', ROSENBROCK)
def test_undamped_oscillator_energy_drift(method):
    omega, duration = 2.0 * math.pi, 2.0
    fun, jac = oscillator(omega, 0.0)
    e0 = energy(np.array([1.0, 0.0]), omega)
    drifts = []
    steps_per_second = (800, 1600, 3200)
    for rate in steps_per_second:
        h = 1.0 / rate
        solver = make_solver(method, fun, jac, 0.0, [1.0, 0.0], h, autonomous=True)
        previous = e0
        for _ in range(int(duration * rate)):
            solver.step()
            e = energy(solver.y, omega)
            # L-stable methods dissipate: the energy never grows.
            assert e <= previous * (1.0 + 1e-13)
            previous = e
        r = METHODS[method].tableau.stability_function(1j * omega * h)
        assert e == pytest.approx(e0 * abs(r) ** (2 * int(duration * rate)), rel=1e-9)
        drifts.append(abs(e / e0 - 1.0))
    assert drifts[-1] < ENERGY_DRIFT_BOUND[method]
    slope = np.polyfit(np.log(1.0 / np.array(steps_per_second)), np.log(drifts), 1)[0]
    assert slope == pytest.approx(ENERGY_ORDER[method], abs=0.3)


# --- Convergence order on smooth nonlinear problems ------------------------------------------


def manufactured_exact(t):
    return np.array([1.0 + 0.5 * np.sin(2.0 * t), np.exp(-t) + 0.5 * np.cos(t)])


def manufactured_rate(t):
    return np.array([np.cos(2.0 * t), -np.exp(-t) - 0.5 * np.sin(t)])


def _g(y):
    return np.array([-y[0] * y[1] + np.sin(y[1]), y[0] ** 2 - 2.0 * y[1]])


def manufactured_fun(t, y):
    """Return a nonlinear F(t, y) whose solution from manufactured_exact(0) is known."""
    return _g(y) + manufactured_rate(t) - _g(manufactured_exact(t))


def manufactured_jac(t, y):
    return np.array([[-y[1], -y[0] + np.cos(y[1])], [2.0 * y[0], -2.0]])


def manufactured_dfdt(t, y):
    x = manufactured_exact(t)
    dx = manufactured_rate(t)
    d2x = np.array([-2.0 * np.sin(2.0 * t), np.exp(-t) - 0.5 * np.cos(t)])
    return d2x - manufactured_jac(t, x) @ dx


def spiral_fun(t, y):
    """Return F of r' = -r^3, theta' = 1 in Cartesian coordinates (autonomous)."""
    r2 = y @ y
    return np.array([-r2 * y[0] - y[1], y[0] - r2 * y[1]])


def spiral_jac(t, y):
    x, v = y
    r2 = x * x + v * v
    return np.array([[-r2 - 2.0 * x * x, -2.0 * x * v - 1.0],
                     [1.0 - 2.0 * x * v, -r2 - 2.0 * v * v]])


def spiral_exact(t):
    r = 1.0 / math.sqrt(1.0 + 2.0 * t)
    return np.array([r * math.cos(t), r * math.sin(t)])


PROBLEMS = {
    'time_dependent': (manufactured_fun, manufactured_jac, manufactured_exact, {}),
    'time_dependent_dfdt': (manufactured_fun, manufactured_jac, manufactured_exact,
                            {'dfdt': manufactured_dfdt}),
    'autonomous_spiral': (spiral_fun, spiral_jac, spiral_exact, {'autonomous': True}),
}
STEP_COUNTS = (20, 40, 80, 160)


def global_errors(method, problem, **overrides):
    fun, jac, exact, options = PROBLEMS[problem]
    options = {**options, **overrides}
    errors = []
    for steps in STEP_COUNTS:
        solver = run(make_solver(method, fun, jac, 0.0, exact(0.0), 1.0 / steps, **options),
                     steps)
        assert solver.t == pytest.approx(1.0, abs=1e-12)
        errors.append(np.max(np.abs(solver.y - exact(1.0))))
    return errors


def empirical_order(errors):
    return np.polyfit(np.log(1.0 / np.array(STEP_COUNTS)), np.log(errors), 1)[0]


@pytest.mark.parametrize('problem', list(PROBLEMS))
@pytest.mark.parametrize('method', ROSENBROCK)
def test_empirical_convergence_order(method, problem):
    errors = global_errors(method, problem)
    assert empirical_order(errors) == pytest.approx(ORDER[method], abs=0.3)
    assert errors[-1] < 10.0 * (1.0 / STEP_COUNTS[-1]) ** ORDER[method]


def test_rodas3_needs_the_time_derivative_on_a_time_dependent_f():
    # Why dF/dt is included by default: without it RODAS3 falls to order 1.
    assert empirical_order(global_errors('rodas3', 'time_dependent', autonomous=True)) < 1.3


def test_ros2_keeps_order_2_without_the_time_derivative():
    # ROS2 is a W-method of order 2 (Verwer et al. 1999): any matrix in place of the exact
    # Jacobian of the time-augmented system keeps order 2, so autonomous=True costs it no order.
    errors = global_errors('ros2', 'time_dependent', autonomous=True)
    assert empirical_order(errors) == pytest.approx(2.0, abs=0.3)


@pytest.mark.parametrize('method', ROSENBROCK)
def test_analytic_dfdt_agrees_with_the_difference_and_saves_an_evaluation(method):
    fun, jac, exact, _ = PROBLEMS['time_dependent']
    by_difference = make_solver(method, fun, jac, 0.3, exact(0.3), 0.01)
    analytic = make_solver(method, fun, jac, 0.3, exact(0.3), 0.01, dfdt=manufactured_dfdt)
    run(by_difference, 50)
    run(analytic, 50)
    assert np.allclose(by_difference.y, analytic.y, rtol=0.0, atol=1e-9)
    assert by_difference.nfev - analytic.nfev == 50


# --- Stiffness ------------------------------------------------------------------------------

STIFF_RATE = 1e8


def stiff_fun(t, y):
    """Return y' = -1e8 (y - cos t) - sin t; its slow manifold y = cos t is also its solution."""
    return -STIFF_RATE * (y - np.cos(t)) - np.sin(t)


def stiff_jac(t, y):
    return np.array([[-STIFF_RATE]])


@pytest.mark.parametrize('h', [1e-4, 1e-3, 5e-3])
@pytest.mark.parametrize('method', ROSENBROCK)
def test_stiff_transient_is_damped_in_one_step(method, h):
    # Start 1 off the manifold: exact y = cos t + exp(-1e8 t). An A- but not L-stable method
    # (trapezoidal rule: R(-inf) = -1) would carry that offset on, flipping sign every step.
    solver = make_solver(method, stiff_fun, stiff_jac, 0.0, [2.0], h)
    deviations = []
    for _ in range(100):
        solver.step()
        deviations.append(solver.y[0] - math.cos(solver.t))
    # R(z) = O(1/z): the offset shrinks by a factor of about 1/(1e8 h) in every step, and what
    # remains is the method's error on the slow manifold.
    decay = 3.0 / (STIFF_RATE * h)
    for n, deviation in enumerate(deviations, start=1):
        assert abs(deviation) < decay ** n + h ** 2


@pytest.mark.parametrize('h', [1e-4, 1e-3, 5e-3])
@pytest.mark.parametrize('method', ROSENBROCK)
def test_stiff_rotor_link_coupling(method, h):
    # Rotor (1 kg m^2) and link (5 kg m^2) coupled by a damping of 1e8 N m s/rad, a held motor
    # torque on the rotor; state (p_rotor, p_link, theta_link). Eigenvalue -1.2e8.
    i_m, i_w, b, torque = 1.0, 5.0, 1e8, 2.0
    a = np.array([[-b / i_m, b / i_w, 0.0], [b / i_m, -b / i_w, 0.0], [0.0, 1.0 / i_w, 0.0]])
    u = np.array([torque, 0.0, 0.0])

    def fun(t, y):
        return a @ y + u

    def jac(t, y):
        return a

    y0 = np.array([1.0 * i_m, 0.0, 0.0])  # the rotor spins at 1 rad/s, the link is at rest
    solver = make_solver(method, fun, jac, 0.0, y0, h, autonomous=True)
    slip_steady = torque / (b * i_m * (1.0 / i_m + 1.0 / i_w))
    for _ in range(50):
        solver.step()
        p_m, p_w, _ = solver.y
        # Momentum is a linear invariant, kept by every Rosenbrock method up to rounding
        # (amplified by the condition number of I/(h gamma) - J, about 1e5 here).
        assert p_m + p_w == pytest.approx(y0[0] + torque * solver.t, rel=1e-9)
        slip = p_m / i_m - p_w / i_w
        assert abs(slip - slip_steady) < 3.0 / (1.2e8 * h)
    omega_common = (y0[0] + torque * solver.t) / (i_m + i_w)
    assert solver.y[1] / i_w == pytest.approx(omega_common, rel=1e-6)


# --- Reference solvers ------------------------------------------------------------------------


@pytest.mark.parametrize('rtol', [1e-6, 1e-8])
@pytest.mark.parametrize('method', REFERENCE)
def test_reference_agrees_with_closed_form_to_its_tolerance(method, rtol):
    tau = 0.1
    fun, jac = rc_problem(tau)
    solver = make_solver(method, fun, jac, 0.0, [1.0], 0.5, rtol=rtol, atol=1e-14)
    solver.step()
    assert abs(solver.y[0] / math.exp(-0.5 / tau) - 1.0) < 50.0 * rtol


@pytest.mark.parametrize('method', REFERENCE)
def test_reference_solver_passes_jacobian_and_counts_work(method):
    calls = {'jac': 0}
    fun, jac = oscillator(2.0 * math.pi, 0.05)

    def counted_jac(t, y):
        calls['jac'] += 1
        return jac(t, y)

    solver = make_solver(method, fun, counted_jac, 0.0, [1.0, 0.0], 1e-3)
    before = (solver.nfev, solver.njev, solver.nlu)
    run(solver, 3)
    assert solver.nfev > before[0] and solver.nlu > before[2]
    assert solver.njev > before[1]
    assert calls['jac'] == solver.njev


def test_reference_solver_accepts_bdf_by_name():
    fun, jac = rc_problem()
    solver = ReferenceSolver(fun, jac, 0.0, [1.0], 1e-3, method='BDF')
    assert solver.method == 'BDF'
    solver.step()
    assert solver.y[0] == pytest.approx(math.exp(-0.01), rel=1e-6)


# --- The step API ---------------------------------------------------------------------------


def test_methods_and_default():
    assert DEFAULT_METHOD == 'ros2'
    assert set(METHODS) == {'ros2', 'linear_implicit_euler', 'rodas3', 'radau', 'bdf'}
    fun, jac = rc_problem()
    for name, cls in METHODS.items():
        solver = make_solver(name, fun, jac, 0.0, [1.0], 1e-3)
        assert type(solver) is cls and solver.name == name
        assert isinstance(solver, FixedStepSolver)
    for name in ROSENBROCK:
        assert issubclass(METHODS[name], RosenbrockSolver)
        assert METHODS[name].order == METHODS[name].tableau.order == ORDER[name]


@pytest.mark.parametrize('method, autonomous, per_step', [
    ('linear_implicit_euler', True, 1), ('linear_implicit_euler', False, 2),
    ('ros2', True, 2), ('ros2', False, 3), ('rodas3', True, 3), ('rodas3', False, 4)])
def test_rosenbrock_work_per_step(method, autonomous, per_step):
    fun, jac = oscillator(1.0, 0.1)
    solver = make_solver(method, fun, jac, 0.0, [1.0, 0.0], 1e-3, autonomous=autonomous)
    assert (solver.nfev, solver.njev, solver.nlu) == (1, 1, 0)  # the shape check
    run(solver, 10)
    assert (solver.nfev, solver.njev, solver.nlu) == (1 + 10 * per_step, 11, 10)


@pytest.mark.parametrize('method', list(METHODS))
def test_step_replaces_y_and_advance_to_lands_exactly(method):
    fun, jac = rc_problem(0.1)
    solver = make_solver(method, fun, jac, 0.0, [1.0], 3e-4)
    kept = solver.y
    solver.step()
    assert kept[0] == 1.0 and solver.y is not kept
    assert solver.advance_to(1e-3) == 3  # two full steps and one of 1e-4 s
    assert solver.t == 1e-3
    assert solver.h == 3e-4
    assert solver.advance_to(1e-3) == 0
    by_hand = run(make_solver(method, fun, jac, 0.0, [1.0], 3e-4), 3)
    by_hand.h = 1e-4
    by_hand.step()
    assert solver.y[0] == pytest.approx(by_hand.y[0], rel=1e-12)
    assert solver.y[0] == pytest.approx(math.exp(-1e-2), rel=RC_TOLERANCE[method])


def test_h_is_settable():
    fun, jac = rc_problem()
    solver = make_solver('ros2', fun, jac, 0.0, [1.0], 1e-3)
    solver.h = 2e-3
    solver.step()
    assert solver.t == 2e-3
    for bad in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match='step h'):
            solver.h = bad
    assert solver.h == 2e-3


def test_reset_restarts_from_the_given_state():
    fun, jac = rc_problem()
    solver = run(make_solver('rodas3', fun, jac, 0.0, [1.0], 1e-3), 5)
    solver.reset(10.0, [2.0])
    assert (solver.t, solver.y[0], solver.status) == (10.0, 2.0, 'running')
    solver.step()
    assert solver.t == pytest.approx(10.001)
    with pytest.raises(ValueError, match='y must have 1 elements'):
        solver.reset(0.0, [1.0, 2.0])
    with pytest.raises(ValueError, match='y must be finite'):
        solver.reset(0.0, [math.nan])
    with pytest.raises(ValueError, match='t must be finite'):
        solver.reset(math.inf, [1.0])


# --- Failures and bad input ---------------------------------------------------------------


@pytest.mark.parametrize('method', list(METHODS))
def test_non_finite_state_fails_the_solver(method):
    poisoned = {'on': False}

    def fun(t, y):
        return np.full_like(y, math.nan) if poisoned['on'] else -y

    def jac(t, y):
        return -np.eye(y.size)

    solver = run(make_solver(method, fun, jac, 0.0, [1.0, 2.0], 1e-3), 2)
    t_before, y_before = solver.t, solver.y.copy()
    poisoned['on'] = True
    with pytest.raises(FloatingPointError, match='non-finite|solve_ivp failed') as info:
        solver.step()
    assert f't={t_before!r}' in str(info.value) and 'h=0.001' in str(info.value)
    assert solver.status == 'failed'
    assert solver.t == t_before and np.array_equal(solver.y, y_before)
    with pytest.raises(RuntimeError, match='call reset'):
        solver.step()
    poisoned['on'] = False
    solver.reset(solver.t, solver.y)
    solver.step()
    assert solver.status == 'running' and solver.t == pytest.approx(t_before + 1e-3)


@pytest.mark.parametrize('method', ROSENBROCK)
def test_overflow_fails_the_solver(method):
    def fun(t, y):
        return y ** 3

    def jac(t, y):
        return np.diag(3.0 * y ** 2)

    with np.errstate(over='ignore', invalid='ignore'):
        solver = make_solver(method, fun, jac, 0.0, [1e110], 1e-3, autonomous=True)
        with pytest.raises(FloatingPointError, match='non-finite state'):
            solver.step()
    assert solver.status == 'failed'


@pytest.mark.parametrize('tab', TABLEAUX, ids=lambda tab: tab.name)
def test_singular_iteration_matrix_is_reported(tab):
    h = 1e-3
    rate = 1.0 / (h * tab.gamma)

    def fun(t, y):
        return rate * y

    def jac(t, y):
        return rate * np.eye(1)

    solver = make_solver(tab.name, fun, jac, 0.0, [1.0], h, autonomous=True)
    with pytest.raises(np.linalg.LinAlgError, match='singular at t=0.0'):
        solver.step()
    assert solver.status == 'failed'


def test_unknown_method_lists_the_valid_ones():
    fun, jac = rc_problem()
    for bad in ('rk45', 'ROS2', None):
        with pytest.raises(ValueError, match='unknown integration method') as info:
            make_solver(bad, fun, jac, 0.0, [1.0], 1e-3)
        for name in METHODS:
            assert repr(name) in str(info.value)


@pytest.mark.parametrize('method', list(METHODS))
@pytest.mark.parametrize('y0, t0, h, message', [
    ([[1.0]], 0.0, 1e-3, 'y0 must be a non-empty 1-D array'),
    ([], 0.0, 1e-3, 'y0 must be a non-empty 1-D array'),
    ([math.nan], 0.0, 1e-3, 'y0 must be finite'),
    ([1.0], math.nan, 1e-3, 't0 must be finite'),
    ([1.0], 0.0, 0.0, 'step h'),
    ([1.0], 0.0, -1e-3, 'step h'),
    ([1.0], 0.0, math.inf, 'step h'),
])
def test_bad_initial_values(method, y0, t0, h, message):
    fun, jac = rc_problem()
    with pytest.raises(ValueError, match=message):
        make_solver(method, fun, jac, t0, y0, h)


@pytest.mark.parametrize('method', list(METHODS))
def test_wrong_shapes_of_fun_and_jac(method):
    fun, jac = rc_problem()
    with pytest.raises(ValueError, match=r'fun\(t0, y0\) must have shape \(2,\), got \(\)'):
        make_solver(method, lambda t, y: 0.0, jac, 0.0, [1.0, 2.0], 1e-3)
    with pytest.raises(ValueError, match=r'jac\(t0, y0\) must have shape \(1, 1\), got \(1,\)'):
        make_solver(method, fun, lambda t, y: np.ones(1), 0.0, [1.0], 1e-3)


def test_bad_dfdt():
    fun, jac = rc_problem()
    with pytest.raises(ValueError, match=r'dfdt\(t0, y0\) must have shape'):
        make_solver('ros2', fun, jac, 0.0, [1.0], 1e-3, dfdt=lambda t, y: np.zeros(3))
    with pytest.raises(ValueError, match='autonomous=True'):
        make_solver('ros2', fun, jac, 0.0, [1.0], 1e-3, autonomous=True,
                    dfdt=lambda t, y: np.zeros(1))


def test_advance_to_the_past_is_refused():
    fun, jac = rc_problem()
    solver = make_solver('ros2', fun, jac, 1.0, [1.0], 1e-3)
    with pytest.raises(ValueError, match='lies before the current time'):
        solver.advance_to(0.5)
    with pytest.raises(ValueError, match='t_end must be finite'):
        solver.advance_to(math.nan)


def test_bad_reference_options():
    fun, jac = rc_problem()
    with pytest.raises(ValueError, match="'Radau' or 'BDF'"):
        ReferenceSolver(fun, jac, 0.0, [1.0], 1e-3, method='LSODA')
    for option in ('rtol', 'atol'):
        for bad in (0.0, -1e-6, math.nan):
            with pytest.raises(ValueError, match=f'{option} must be a positive'):
                make_solver('radau', fun, jac, 0.0, [1.0], 1e-3, **{option: bad})


# --- Steps on a compiled kernel -------------------------------------------------------------


class PythonKernel:
    """A RosenbrockKernel written in Python: the reference method's step, or a planted one."""

    def __init__(self, fun, jac, planted=None):
        self.fun, self.jac, self.planted = fun, jac, planted
        self.built = []

    def rosenbrock_stepper(self, tableau, name):
        self.built.append((tableau.name, name))
        if self.planted is not None:
            return self.planted
        reference = make_solver(tableau.name, self.fun, self.jac, 0.0, [1.0, 0.0], 1e-3,
                                autonomous=True)
        return lambda t, h, y: reference._step_impl(t, y, h)


@pytest.mark.parametrize('method', ROSENBROCK)
def test_a_kernel_takes_the_steps_of_the_same_advance_loop(method):
    fun, jac = oscillator(3.0, 0.2)
    kernel = PythonKernel(fun, jac)
    on_kernel = make_solver(method, fun, jac, 0.0, [1.0, 0.0], 1e-3, kernel=kernel,
                            autonomous=True)
    plain = make_solver(method, fun, jac, 0.0, [1.0, 0.0], 1e-3, autonomous=True)
    assert on_kernel.kernel is kernel and plain.kernel is None
    assert kernel.built == [(method, method)]
    run(on_kernel, 20)
    run(plain, 20)
    assert on_kernel.advance_to(0.0205) == plain.advance_to(0.0205) == 1
    assert on_kernel.t == plain.t and np.array_equal(on_kernel.y, plain.y)
    assert (on_kernel.nfev, on_kernel.njev, on_kernel.nlu) == \
        (plain.nfev, plain.njev, plain.nlu)


def test_a_failing_kernel_step_fails_the_solver():
    fun, jac = rc_problem()

    def planted(t, h, y):
        raise FloatingPointError('planted: non-finite state')
    solver = make_solver('ros2', fun, jac, 0.0, [1.0], 1e-3, autonomous=True,
                         kernel=PythonKernel(fun, jac, planted))
    with pytest.raises(FloatingPointError, match='planted'):
        solver.step()
    assert solver.status == 'failed' and solver.t == 0.0 and solver.nfev == 1
    with pytest.raises(RuntimeError, match='call reset'):
        solver.step()


def test_only_the_autonomous_rosenbrock_methods_step_on_a_kernel():
    fun, jac = rc_problem()
    for name, cls in METHODS.items():
        assert cls.steps_on_kernel({'autonomous': True}) == (name in ROSENBROCK)
        assert not cls.steps_on_kernel({})
        assert not cls.steps_on_kernel({'autonomous': False})
        assert cls.autonomous_option == (name in ROSENBROCK)
    kernel = PythonKernel(fun, jac)
    assert make_solver('radau', fun, jac, 0.0, [1.0], 1e-3, kernel=kernel).kernel is None
    assert make_solver('ros2', fun, jac, 0.0, [1.0], 1e-3, kernel=kernel).kernel is None
    assert kernel.built == []
    with pytest.raises(ValueError, match='autonomous F only'):
        METHODS['ros2'](fun, jac, 0.0, [1.0], 1e-3, kernel=kernel)
