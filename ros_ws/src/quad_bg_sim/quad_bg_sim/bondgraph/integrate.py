"""
Fixed-step integrators for stiff state equations y' = F(t, y) with an analytic Jacobian.

The bond-graph models are very stiff (a rotor-link damping of 1e6-1e8 N m s/rad between inertias
of 1-5 kg m^2 puts eigenvalues near -1e8) and a real-time loop steps them at a fixed step (about
1 ms) with the inputs held over each step. Explicit methods are unstable there, and Newton
iterations of fully implicit methods cost an unpredictable amount of time. Linearly implicit
(Rosenbrock) methods cost exactly one Jacobian, one LU factorisation and a fixed number of F
evaluations and triangular solves per step, and the ones here are L-stable: the stiff modes are
damped in a single step instead of ringing.

The API follows ``scipy.integrate._ivp``: one class per method, a public :meth:`step` wrapping a
private ``_step_impl``, state in ``t``, ``y`` and ``status``, work counters ``nfev``, ``njev`` and
``nlu``, and a :data:`METHODS` dict that a parameter selects from (see :func:`make_solver`).
A Rosenbrock method can take its whole step on a compiled kernel (a :class:`RosenbrockKernel`,
such as the C kernels of :mod:`.native`): the same class and the same advance loop, with
``_step_impl`` handing the step to the kernel.

Every Rosenbrock method is written in the form that needs no Jacobian-vector product (Hairer and
Wanner, Solving ODEs II, section IV.7, eq. 7.25; the form KPP uses)::

    (I/(h gamma) - J) U_i = F(t + alpha_i h, y + sum_j a_ij U_j) + sum_j (c_ij / h) U_j
                            + h gamma_i dF/dt(t, y)
    y_new = y + sum_i m_i U_i

with J = dF/dy(t, y) evaluated once per step.
"""

from dataclasses import dataclass
import math
from typing import Callable, ClassVar, Mapping, Protocol

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import get_lapack_funcs

RightHandSide = Callable[[float, np.ndarray], np.ndarray]
Jacobian = Callable[[float, np.ndarray], np.ndarray]


class RosenbrockKernel(Protocol):
    """
    Compiled right-hand side and Jacobian that take whole autonomous Rosenbrock steps.

    The inputs and parameters are bound to the kernel (see :meth:`.native.NativeKernel.bind`).
    """

    def rosenbrock_stepper(self, tableau: 'RosenbrockTableau',
                           name: str) -> Callable[[float, float, np.ndarray], np.ndarray]:
        """
        Return ``step(t, h, y) -> y_new``, one step of the method ``tableau`` with F autonomous.

        ``y_new`` is a fresh array. ``step`` raises :class:`numpy.linalg.LinAlgError` for a
        singular iteration matrix and :class:`FloatingPointError` for a non-finite new state
        (naming the method ``name``).
        """


# Relative size of the time increment of the forward difference for dF/dt: the square root of
# the machine epsilon balances truncation against cancellation.
_DT_RELATIVE = math.sqrt(np.finfo(float).eps)


@dataclass(frozen=True)
class RosenbrockTableau:
    """
    Coefficients of an s-stage Rosenbrock method in the Jacobian-product-free form.

    :param name: the method's key in :data:`METHODS`.
    :param order: classical order of convergence.
    :param gamma: diagonal coefficient; the iteration matrix is ``I/(h*gamma) - J``.
    :param a: stage coefficients, shape (s, s), strictly lower triangular.
    :param c: coupling coefficients, shape (s, s), strictly lower triangular.
    :param m: solution weights, shape (s,).
    :param alpha: stage times as fractions of the step, shape (s,).
    :param gamma_sum: weights of the dF/dt term, ``sum_j gamma_ij``, shape (s,).
    """

    name: str
    order: int
    gamma: float
    a: np.ndarray
    c: np.ndarray
    m: np.ndarray
    alpha: np.ndarray
    gamma_sum: np.ndarray

    @property
    def stages(self) -> int:
        """Return the number of stages s."""
        return len(self.m)

    @property
    def new_evaluations(self) -> list[bool]:
        """
        Return, per stage, whether it needs an F evaluation of its own.

        A stage evaluated at the same point as the one before reuses its F (RODAS3's stage 2).
        """
        return [i == 0 or not (np.array_equal(self.a[i], self.a[i - 1])
                               and self.alpha[i] == self.alpha[i - 1])
                for i in range(self.stages)]

    def classical(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the method in the classical form of Hairer and Wanner (eq. IV.7.4).

        :return: ``(alpha_ij, gamma_ij, b)``; ``alpha_ij`` strictly lower triangular,
            ``gamma_ij`` lower triangular with ``gamma`` on the diagonal, both shape (s, s),
            ``b`` shape (s,).
        """
        gamma_inv = np.eye(self.stages) / self.gamma - self.c
        gamma_ij = np.linalg.inv(gamma_inv)
        return self.a @ gamma_ij, gamma_ij, self.m @ gamma_ij

    def stability_function(self, z: complex) -> complex:
        """
        Return R(z), the factor the method multiplies y by on y' = lambda y with z = h lambda.

        :param z: the product of step and eigenvalue.
        :return: R(z) = 1 + z b^T (I - z (alpha_ij + gamma_ij))^-1 1.
        """
        alpha_ij, gamma_ij, b = self.classical()
        ones = np.ones(self.stages)
        stages = np.linalg.solve(np.eye(self.stages) - z * (alpha_ij + gamma_ij), ones)
        return complex(1.0 + z * (b @ stages))


def _tableau(name: str, order: int, gamma: float, a: list[list[float]], c: list[list[float]],
             m: list[float], alpha: list[float], gamma_sum: list[float]) -> RosenbrockTableau:
    return RosenbrockTableau(
        name=name, order=order, gamma=gamma, a=np.array(a, dtype=float),
        c=np.array(c, dtype=float), m=np.array(m, dtype=float),
        alpha=np.array(alpha, dtype=float), gamma_sum=np.array(gamma_sum, dtype=float))


# Linearly implicit Euler: (I - h J) k = h F(t, y) + h^2 dF/dt, y_new = y + k. R(z) = 1/(1 - z).
LINEAR_IMPLICIT_EULER = _tableau(
    'linear_implicit_euler', order=1, gamma=1.0, a=[[0.0]], c=[[0.0]], m=[1.0], alpha=[0.0],
    gamma_sum=[1.0])

# ROS2: J. G. Verwer, E. J. Spee, J. G. Blom, W. Hundsdorfer, "A second-order Rosenbrock method
# applied to photochemical dispersion problems", SIAM J. Sci. Comput. 20(4), 1456-1480 (1999):
#   (I - g h J) k1 = F(t, y) + g h F_t,  (I - g h J) k2 = F(t + h, y + h k1) - 2 k1 - g h F_t,
#   y_new = y + 3/2 h k1 + 1/2 h k2,  g = 1 + 1/sqrt(2).
# With U_i = g h k_i that is the table below. R(z) -> 0 as z -> -inf (L-stable).
_G_ROS2 = 1.0 + 1.0 / math.sqrt(2.0)
ROS2 = _tableau(
    'ros2', order=2, gamma=_G_ROS2,
    a=[[0.0, 0.0], [1.0 / _G_ROS2, 0.0]],
    c=[[0.0, 0.0], [-2.0 / _G_ROS2, 0.0]],
    m=[1.5 / _G_ROS2, 0.5 / _G_ROS2],
    alpha=[0.0, 1.0],
    gamma_sum=[_G_ROS2, -_G_ROS2])

# RODAS3: A. Sandu, J. G. Verwer, J. G. Blom, E. J. Spee, G. R. Carmichael, F. A. Potra,
# "Benchmarking stiff ODE solvers for atmospheric chemistry problems II: Rosenbrock solvers",
# Atmospheric Environment 31(20), 3459-3472 (1997); coefficients as tabulated in KPP's
# Rosenbrock integrator. 4 stages, order 3, stiffly accurate (y_new is the last stage value plus
# its correction), hence L-stable; stage 2 reuses stage 1's F, so 3 F evaluations per step.
# The order conditions and R(-inf) = 0 are checked in test_integrate.py.
RODAS3 = _tableau(
    'rodas3', order=3, gamma=0.5,
    a=[[0.0, 0.0, 0.0, 0.0],
       [0.0, 0.0, 0.0, 0.0],
       [2.0, 0.0, 0.0, 0.0],
       [2.0, 0.0, 1.0, 0.0]],
    c=[[0.0, 0.0, 0.0, 0.0],
       [4.0, 0.0, 0.0, 0.0],
       [1.0, -1.0, 0.0, 0.0],
       [1.0, -1.0, -8.0 / 3.0, 0.0]],
    m=[2.0, 0.0, 1.0, 1.0],
    alpha=[0.0, 0.0, 1.0, 1.0],
    gamma_sum=[0.5, 1.5, 0.0, 0.0])


def _as_state(y: object, what: str, n: int | None = None) -> np.ndarray:
    arr = np.array(y, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f'{what} must be a non-empty 1-D array, got shape {arr.shape}')
    if n is not None and arr.size != n:
        raise ValueError(f'{what} must have {n} elements (the state size), got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} must be finite, got {arr}')
    return arr


def _check_shape(value: np.ndarray, shape: tuple[int, ...], what: str) -> None:
    got = np.shape(value)
    if got != shape:
        raise ValueError(f'{what} must have shape {shape}, got {got}')


def _as_time(t: float, what: str) -> float:
    value = float(t)
    if not math.isfinite(value):
        raise ValueError(f'{what} must be finite, got {t!r}')
    return value


def _as_step(h: float) -> float:
    value = float(h)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'step h must be a positive finite number of seconds, got {h!r}')
    return value


class FixedStepSolver:
    """
    Base class of the fixed-step steppers: each :meth:`step` advances ``t`` by exactly ``h``.

    ``y`` is replaced, never modified in place, by a step, so an array the caller keeps stays
    valid. After a failure ``status`` is ``'failed'`` and ``t`` and ``y`` keep the last good
    values; :meth:`reset` resumes. The counters accumulate over resets.

    Subclasses implement ``_step_impl(t, y, h) -> y_new``; the one advance loop around it
    (``_advance``) checks the status, marks a failure, rejects a non-finite new state (unless
    ``_step_impl`` checks that itself: ``_checks_finite``) and moves ``t`` and ``y``.

    :param fun: right-hand side ``fun(t, y) -> ndarray, shape (n,)``.
    :param jac: Jacobian ``jac(t, y) -> ndarray, shape (n, n)``, ``d fun / d y``.
    :param t0: initial time [s].
    :param y0: initial state, shape (n,).
    :param h: step [s], positive.
    :raises ValueError: on a bad ``t0``, ``y0`` or ``h``, or if ``fun`` or ``jac`` return the
        wrong shape at ``(t0, y0)``.
    """

    name: ClassVar[str] = ''
    order: ClassVar[int] = 0
    # Whether the ``autonomous`` option changes the steps (the reference methods accept it only
    # so that every method takes the same options).
    autonomous_option: ClassVar[bool] = False
    # The compiled kernel the steps run on, or None: they run on ``fun`` and ``jac``.
    kernel: RosenbrockKernel | None = None
    # True when ``_step_impl`` raises FloatingPointError for a non-finite new state itself.
    _checks_finite: bool = False

    def __init__(self, fun: RightHandSide, jac: Jacobian, t0: float, y0: np.ndarray,
                 h: float) -> None:
        self.fun = fun
        self.jac = jac
        self.t = _as_time(t0, 't0')
        self.y = _as_state(y0, 'y0')
        self.n = self.y.size
        self._h = _as_step(h)
        self.status = 'running'
        self.nfev = 0
        self.njev = 0
        self.nlu = 0
        # One call of each at the start turns a wrong shape into a clear error here rather than
        # a broadcasting error (or a silent broadcast) deep inside a step.
        _check_shape(fun(self.t, self.y), (self.n,), 'fun(t0, y0)')
        self.nfev += 1
        _check_shape(jac(self.t, self.y), (self.n, self.n), 'jac(t0, y0)')
        self.njev += 1

    @classmethod
    def steps_on_kernel(cls, options: Mapping[str, object]) -> bool:
        """
        Whether the method with these options takes its steps on a compiled kernel.

        :param options: the keyword options the method would be built with (see
            :func:`make_solver`).
        """
        return False

    @property
    def h(self) -> float:
        """Step [s]; setting it validates it and takes effect at the next step."""
        return self._h

    @h.setter
    def h(self, value: float) -> None:
        self._h = _as_step(value)

    def step(self) -> None:
        """
        Advance ``t`` by ``h`` and replace ``y`` with the state there.

        :raises FloatingPointError: if the new state is not finite (``status`` becomes
            ``'failed'``).
        :raises RuntimeError: if the solver has failed and was not reset.
        """
        self._advance(self._h)

    def advance_to(self, t_end: float) -> int:
        """
        Step until ``t`` equals ``t_end``; the last step is shortened to land on it exactly.

        :param t_end: target time [s], not before ``t``.
        :return: the number of steps taken.
        :raises ValueError: if ``t_end`` lies before ``t``.
        """
        t_end = _as_time(t_end, 't_end')
        # Steps accumulate rounding in t; a remainder this small is that, not a step to take.
        slack = 1e-9 * self._h
        if t_end < self.t - slack:
            raise ValueError(f't_end={t_end!r} lies before the current time t={self.t!r}')
        steps = 0
        while t_end - self.t > slack:
            remaining = t_end - self.t
            if remaining <= self._h + slack:
                self._advance(remaining)
                self.t = t_end
            else:
                self._advance(self._h)
            steps += 1
        return steps

    def reset(self, t: float, y: np.ndarray) -> None:
        """
        Restart from state ``y`` at time ``t`` (for instance after a failure or a model event).

        :param t: time [s].
        :param y: state, shape (n,) with the solver's n.
        :raises ValueError: on a bad ``t`` or ``y``.
        """
        self.t = _as_time(t, 't')
        self.y = _as_state(y, 'y', self.n)
        self.status = 'running'

    def _advance(self, h: float) -> None:
        if self.status != 'running':
            raise RuntimeError(
                f'{self.name} solver failed at t={self.t!r}; call reset() before stepping')
        try:
            y_new = self._step_impl(self.t, self.y, h)
        except Exception:
            self.status = 'failed'
            raise
        if not self._checks_finite and not np.isfinite(y_new).all():
            self.status = 'failed'
            raise FloatingPointError(
                f'{self.name}: non-finite state after the step from t={self.t!r} s with '
                f'h={h!r} s; t and y keep their values before the step')
        self.t += h
        self.y = y_new

    def _step_impl(self, t: float, y: np.ndarray, h: float) -> np.ndarray:
        raise NotImplementedError


class RosenbrockSolver(FixedStepSolver):
    """
    Linearly implicit Rosenbrock stepper; subclasses choose the ``tableau``.

    The dF/dt term is included: from ``dfdt`` if given, else by a forward difference in t (one
    more F evaluation per step). With ``autonomous=True`` it is left out, which is exact when F
    does not depend on t, as for a model whose inputs are held constant over each step. With a
    ``kernel`` (autonomous F only, no ``dfdt``) each step is the kernel's: the same operations
    in compiled code; ``fun`` and ``jac`` are then only checked at ``(t0, y0)``.

    :param fun: right-hand side ``fun(t, y) -> ndarray, shape (n,)``.
    :param jac: Jacobian ``jac(t, y) -> ndarray, shape (n, n)``.
    :param t0: initial time [s].
    :param y0: initial state, shape (n,).
    :param h: step [s], positive.
    :param autonomous: F does not depend on t: skip the dF/dt term.
    :param dfdt: optional ``dfdt(t, y) -> ndarray, shape (n,)``, the partial derivative of F
        in t.
    :param kernel: optional compiled kernel of the same F and Jacobian to step on (see
        :meth:`steps_on_kernel`).
    :raises ValueError: on a bad ``t0``, ``y0`` or ``h``, if ``fun``, ``jac`` or ``dfdt``
        return the wrong shape at ``(t0, y0)``, or for a ``kernel`` with a non-autonomous F or
        a ``dfdt``.
    """

    tableau: ClassVar[RosenbrockTableau]
    autonomous_option = True

    def __init__(self, fun: RightHandSide, jac: Jacobian, t0: float, y0: np.ndarray,
                 h: float, *, autonomous: bool = False,
                 dfdt: RightHandSide | None = None,
                 kernel: RosenbrockKernel | None = None) -> None:
        super().__init__(fun, jac, t0, y0, h)
        if autonomous and dfdt is not None:
            raise ValueError('dfdt is given but autonomous=True says F does not depend on t')
        if kernel is not None and not autonomous:
            raise ValueError('a compiled kernel steps an autonomous F only (autonomous=True)')
        self.autonomous = bool(autonomous)
        self.dfdt = dfdt
        n = self.n
        if dfdt is not None:
            _check_shape(dfdt(self.t, self.y), (n,), 'dfdt(t0, y0)')

        tab = self.tableau
        s = tab.stages
        # Rows of the tableau as Python data so the step loop does no numpy indexing of them.
        self._a_rows = [np.ascontiguousarray(tab.a[i, :i]) for i in range(s)]
        self._c_rows = [np.ascontiguousarray(tab.c[i, :i]) for i in range(s)]
        self._new_f = tab.new_evaluations
        self._alpha = [float(x) for x in tab.alpha]
        self._gamma_sum = [float(x) for x in tab.gamma_sum]
        self._m = np.ascontiguousarray(tab.m)
        # Buffers reused by every step; the iteration matrix is Fortran-ordered so LAPACK
        # factorises it in place without a copy.
        self._w = np.empty((n, n), order='F')
        self._w_diag = self._w.T.reshape(-1)[::n + 1]
        self._stages = np.zeros((s, n))
        self._y_stage = np.empty(n)
        self._ft = np.zeros(n)
        # LAPACK getrf/getrs called directly: lu_factor/lu_solve add about 8 us per call of
        # argument checking, which at 1 kHz is a large share of the step.
        self._getrf, self._getrs = get_lapack_funcs(('getrf', 'getrs'), (self._w,))
        self.kernel = kernel
        self._kernel_step = None
        if kernel is not None:
            self._kernel_step = kernel.rosenbrock_stepper(tab, self.name)
            self._checks_finite = True
            # F evaluations per step: a stage at the same point as the one before reuses its F.
            self._kernel_nfev = sum(self._new_f)

    @classmethod
    def steps_on_kernel(cls, options: Mapping[str, object]) -> bool:
        """
        Whether the method with these options takes its steps on a compiled kernel.

        A kernel steps the autonomous form with no other option: ``{'autonomous': True}``.

        :param options: the keyword options the method would be built with.
        """
        return dict(options) == {'autonomous': True}

    def _step_impl(self, t: float, y: np.ndarray, h: float) -> np.ndarray:
        if self._kernel_step is not None:
            y_new = self._kernel_step(t, h, y)
            self.njev += 1
            self.nlu += 1
            self.nfev += self._kernel_nfev
            return y_new
        w = self._w
        np.negative(self.jac(t, y), out=w)
        self.njev += 1
        self._w_diag += 1.0 / (h * self.tableau.gamma)
        lu, piv, info = self._getrf(w, overwrite_a=True)
        self.nlu += 1
        if info > 0:
            raise np.linalg.LinAlgError(
                f'{self.name}: the iteration matrix I/(h*gamma) - J is singular at t={t!r} s '
                f'with h={h!r} s')

        f = self.fun(t, y)
        self.nfev += 1
        ft = None
        if self.dfdt is not None:
            ft = self.dfdt(t, y)
        elif not self.autonomous:
            # Difference over the representable increment, not the requested one.
            t_shift = t + _DT_RELATIVE * max(1.0, abs(t))
            ft = self._ft
            np.subtract(self.fun(t_shift, y), f, out=ft)
            ft /= t_shift - t
            self.nfev += 1

        stages = self._stages
        y_stage = self._y_stage
        getrs = self._getrs
        for i, new_f in enumerate(self._new_f):
            if i > 0:
                if new_f:
                    np.dot(self._a_rows[i], stages[:i], out=y_stage)
                    y_stage += y
                    f = self.fun(t + self._alpha[i] * h, y_stage)
                    self.nfev += 1
                rhs = stages[i]
                np.dot(self._c_rows[i], stages[:i], out=rhs)
                rhs *= 1.0 / h
                rhs += f
            else:
                rhs = stages[0]
                rhs[:] = f
            if ft is not None and self._gamma_sum[i] != 0.0:
                rhs += (h * self._gamma_sum[i]) * ft
            getrs(lu, piv, rhs, overwrite_b=True)
        y_new = self._m @ stages
        y_new += y
        return y_new


class LinearImplicitEuler(RosenbrockSolver):
    """Linearly implicit Euler: one stage, order 1, L-stable (R(z) = 1/(1 - z))."""

    name = 'linear_implicit_euler'
    order = 1
    tableau = LINEAR_IMPLICIT_EULER


class Ros2(RosenbrockSolver):
    """ROS2 of Verwer et al. (1999): two stages, order 2, L-stable, gamma = 1 + 1/sqrt(2)."""

    name = 'ros2'
    order = 2
    tableau = ROS2


class Rodas3(RosenbrockSolver):
    """RODAS3 of Sandu et al. (1997): four stages, order 3, stiffly accurate, L-stable."""

    name = 'rodas3'
    order = 3
    tableau = RODAS3


class ReferenceSolver(FixedStepSolver):
    """
    Reference stepper: scipy's adaptive implicit ``solve_ivp`` over [t, t + h] at each step.

    Restarting the adaptive method at every step is deliberate: the inputs change between steps,
    and a restart does not carry a step-size history across that discontinuity.

    :param fun: right-hand side ``fun(t, y) -> ndarray, shape (n,)``.
    :param jac: Jacobian ``jac(t, y) -> ndarray, shape (n, n)``, passed to ``solve_ivp``.
    :param t0: initial time [s].
    :param y0: initial state, shape (n,).
    :param h: step [s], positive.
    :param method: ``'Radau'`` or ``'BDF'``.
    :param rtol: relative tolerance of ``solve_ivp``.
    :param atol: absolute tolerance of ``solve_ivp``.
    :param autonomous: accepted so that every method takes the same options; unused, since
        ``solve_ivp`` samples F in t itself.
    :raises ValueError: on a bad argument.
    """

    name = 'reference'
    order = 0  # adaptive: no fixed order
    ivp_method: ClassVar[str] = 'Radau'

    def __init__(self, fun: RightHandSide, jac: Jacobian, t0: float, y0: np.ndarray,
                 h: float, *, method: str | None = None, rtol: float = 1e-10,
                 atol: float = 1e-12, autonomous: bool = False) -> None:
        super().__init__(fun, jac, t0, y0, h)
        method = self.ivp_method if method is None else method
        if method not in ('Radau', 'BDF'):
            raise ValueError(f"method must be 'Radau' or 'BDF', got {method!r}")
        for what, tol in (('rtol', rtol), ('atol', atol)):
            if not (math.isfinite(tol) and tol > 0.0):
                raise ValueError(f'{what} must be a positive finite number, got {tol!r}')
        self.method = method
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.autonomous = bool(autonomous)

    def _step_impl(self, t: float, y: np.ndarray, h: float) -> np.ndarray:
        try:
            sol = solve_ivp(self.fun, (t, t + h), y, method=self.method, jac=self.jac,
                            rtol=self.rtol, atol=self.atol)
        except ValueError as exc:
            # Shapes were checked at construction; what remains is scipy's check_finite.
            raise FloatingPointError(
                f'{self.name} ({self.method}): solve_ivp failed on the step from t={t!r} s '
                f'with h={h!r} s: {exc}') from exc
        self.nfev += sol.nfev
        self.njev += sol.njev
        self.nlu += sol.nlu
        if sol.status != 0:
            raise FloatingPointError(
                f'{self.name} ({self.method}): solve_ivp failed on the step from t={t!r} s with '
                f'h={h!r} s: {sol.message}')
        return sol.y[:, -1].copy()


class RadauReference(ReferenceSolver):
    """Reference stepper on scipy's Radau IIA (order 5)."""

    name = 'radau'
    ivp_method = 'Radau'


class BDFReference(ReferenceSolver):
    """Reference stepper on scipy's variable-order BDF."""

    name = 'bdf'
    ivp_method = 'BDF'


METHODS: dict[str, type[FixedStepSolver]] = {
    'ros2': Ros2,
    'linear_implicit_euler': LinearImplicitEuler,
    'rodas3': Rodas3,
    'radau': RadauReference,
    'bdf': BDFReference,
}

DEFAULT_METHOD = 'ros2'


def make_solver(method: str, fun: RightHandSide, jac: Jacobian, t0: float, y0: np.ndarray,
                h: float, kernel: RosenbrockKernel | None = None,
                **options: object) -> FixedStepSolver:
    """
    Build the stepper that ``method`` names, on a compiled kernel where the method can use one.

    :param method: a key of :data:`METHODS`.
    :param fun: right-hand side ``fun(t, y) -> ndarray, shape (n,)``.
    :param jac: Jacobian ``jac(t, y) -> ndarray, shape (n, n)``.
    :param t0: initial time [s].
    :param y0: initial state, shape (n,).
    :param h: step [s], positive.
    :param kernel: optional compiled kernel of ``fun`` and ``jac``: the steps run on it when
        the method's :meth:`~FixedStepSolver.steps_on_kernel` accepts ``options``, else on
        ``fun`` and ``jac``.
    :param options: keyword options of the method's class (``autonomous``, ``dfdt`` for the
        Rosenbrock methods; ``rtol``, ``atol`` for the reference ones).
    :return: the stepper, positioned at ``(t0, y0)``.
    :raises ValueError: if ``method`` is unknown or an argument is bad.
    """
    try:
        cls = METHODS[method]
    except (KeyError, TypeError):
        valid = ', '.join(repr(name) for name in METHODS)
        raise ValueError(
            f'unknown integration method {method!r}; valid methods: {valid}') from None
    if kernel is not None and cls.steps_on_kernel(options):
        return cls(fun, jac, t0, y0, h, kernel=kernel, **options)
    return cls(fun, jac, t0, y0, h, **options)
