"""
The generated programs compiled to C, with whole Rosenbrock steps for the solver template.

The straight-line Python programs of :mod:`.codegen` are the single source: each is parsed with
:mod:`ast` and printed as a C function with the same operations in the same order (so the two
agree to rounding, and a test checks they do). A small fixed runtime adds what a whole step
needs: the dense Jacobian, an LU factorisation with partial pivoting, the Rosenbrock stages of
any tableau of :mod:`.integrate`, and the group powers of an energy bookkeeping (a sparse
weighting of the bonds' e·f products). One Python call then advances one step: per step of the
planar quadruped about 10 µs instead of about 110 µs of interpreted Python. A bound kernel is a
:class:`.integrate.RosenbrockKernel`: the Rosenbrock methods of :mod:`.integrate` given one as
``kernel`` take their steps on it (:meth:`BoundKernel.rosenbrock_stepper`).

The library is built with the system C compiler (``$CC``, else ``cc``) into the code cache
(:func:`.codegen.cache_dir`, keyed by the graph's structure, so a model compiles once per
machine) and loaded with :mod:`ctypes`: no dependency beyond the standard library. A cached
library is loaded only when it is the user's own file (:mod:`.cache`) and its bytes match the
sha256 in the small JSON file written next to it after the build (``<library>.sha256``);
otherwise it is rebuilt, with one line on stderr. Where no compiler works, or
``QUAD_BG_SIM_NATIVE=0``, :func:`load_kernel` (and :func:`kernel_for`, the same for a
:class:`.codegen.CompiledEquations`) returns ``None`` (after a one-line note on stderr) and the
Python programs are used.
"""

import ast
import ctypes
from functools import partial
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
from typing import Callable, TYPE_CHECKING

import numpy as np

from . import cache
from .integrate import RosenbrockTableau

if TYPE_CHECKING:
    from .codegen import CompiledEquations

# Bump when the generated C changes, so old libraries are not loaded.
NATIVE_VERSION = 2

_C_FUNCTIONS = {'math.sin': 'sin', 'math.cos': 'cos', 'math.tan': 'tan', 'math.sqrt': 'sqrt',
                'math.exp': 'exp', 'math.log': 'log', 'math.tanh': 'tanh',
                'math.atan': 'atan', 'math.atan2': 'atan2', 'math.asin': 'asin',
                'math.acos': 'acos', 'math.sinh': 'sinh', 'math.cosh': 'cosh',
                'math.copysign': 'copysign', 'math.fabs': 'fabs', 'abs': 'fabs',
                'math.floor': 'floor', 'math.ceil': 'ceil'}
_C_OPERATORS = {ast.Add: '+', ast.Sub: '-', ast.Mult: '*', ast.Div: '/'}
_C_COMPARISONS = {ast.Eq: '==', ast.NotEq: '!=', ast.Lt: '<', ast.LtE: '<=', ast.Gt: '>',
                  ast.GtE: '>='}


class TranslationError(ValueError):
    """A generated program uses a construct the C printer does not know."""


class BuildError(OSError):
    """The C compiler is missing or failed."""


def _expr(node: ast.AST) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        # Every literal a double: C's 1/2 is 0.
        return repr(float(node.value))
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        sign = '-' if isinstance(node.op, ast.USub) else '+'
        return f'({sign}{_expr(node.operand)})'
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, ast.Pow):
            return _power(node)
        op = _C_OPERATORS.get(type(node.op))
        if op is not None:
            return f'({_expr(node.left)} {op} {_expr(node.right)})'
    if isinstance(node, ast.IfExp):
        return f'(({_expr(node.test)}) ? {_expr(node.body)} : {_expr(node.orelse)})'
    if isinstance(node, ast.Compare) and len(node.ops) == 1:
        op = _C_COMPARISONS.get(type(node.ops[0]))
        if op is not None:
            return f'({_expr(node.left)} {op} {_expr(node.comparators[0])})'
    if isinstance(node, ast.BoolOp):
        op = ' && ' if isinstance(node.op, ast.And) else ' || '
        return '(' + op.join(_expr(v) for v in node.values) + ')'
    if isinstance(node, ast.Call) and not node.keywords:
        name = ast.unparse(node.func)
        args = [_expr(a) for a in node.args]
        if name in ('min', 'max') and args:
            # Python's min/max of floats; fmin/fmax differ only for NaN, which fails a step
            # either way.
            out = args[0]
            for a in args[1:]:
                out = f'f{name}({out}, {a})'
            return out
        if name in _C_FUNCTIONS:
            return f'{_C_FUNCTIONS[name]}({", ".join(args)})'
    raise TranslationError(f'no C form for the generated expression {ast.unparse(node)!r}')


def _power(node: ast.BinOp) -> str:
    base = _expr(node.left)
    exponent = node.right
    if isinstance(exponent, ast.UnaryOp) and isinstance(exponent.op, ast.USub) \
            and isinstance(exponent.operand, ast.Constant):
        value = -exponent.operand.value
    elif isinstance(exponent, ast.Constant):
        value = exponent.value
    else:
        return f'pow({base}, {_expr(exponent)})'
    if value == 2:
        return f'({base} * {base})'
    if value == 0.5:
        return f'sqrt({base})'
    if value == -1:
        return f'(1.0 / {base})'
    return f'pow({base}, {float(value)!r})'


def c_function(source: str, name: str, outputs: list[str] | None = None) -> str:
    """
    Translate one generated ``def f(t, y, u, P)`` into ``void name(t, y, u, P, out)`` in C.

    :param source: the generated Python program (one function; see :mod:`.codegen`).
    :param outputs: C lvalues for the returned values, default ``out[0]``, ``out[1]``, ...
    :raises TranslationError: for a construct with no C form here.
    """
    function = ast.parse(source).body[0]
    if not isinstance(function, ast.FunctionDef):
        raise TranslationError(f'{name}: the generated program is not a function')
    lines = [f'static void {name}(double t, const double *y, const double *u, '
             'const double *P, double *out)', '{', '    (void)t;']
    for statement in function.body:
        if isinstance(statement, ast.Assign) and len(statement.targets) == 1:
            target, value = statement.targets[0], statement.value
            if isinstance(target, ast.Tuple):    # _y0, _y1 = _floats(y)
                vector = value.args[0].id
                for i, element in enumerate(target.elts):
                    lines.append(f'    const double {element.id} = {vector}[{i}];')
            else:
                lines.append(f'    const double {target.id} = {_expr(value)};')
        elif isinstance(statement, ast.Return):
            value = statement.value
            items = value.args[0].elts if isinstance(value, ast.Call) else value.elts
            targets = outputs or [f'out[{i}]' for i in range(len(items))]
            if len(targets) != len(items):
                raise TranslationError(f'{name}: {len(items)} values for {len(targets)} outputs')
            lines.extend(f'    {lhs} = {_expr(item)};' for lhs, item in zip(targets, items))
        else:
            raise TranslationError(f'{name}: unexpected statement {ast.unparse(statement)!r}')
    lines.append('}')
    return '\n'.join(lines) + '\n'


# The fixed part of every library: LU, the Rosenbrock stages and the group powers, written
# against the generated rhs, jac, bonds and energy of the same file.
_RUNTIME = r"""
/* Row-major LU with partial pivoting, in place; 1 when a pivot is exactly zero. */
static int lu_factor(int n, double *a, int *piv)
{
    for (int k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(a[k * n + k]);
        for (int i = k + 1; i < n; ++i) {
            double v = fabs(a[i * n + k]);
            if (v > best) { best = v; p = i; }
        }
        piv[k] = p;
        if (best == 0.0) return 1;
        if (p != k) {
            for (int j = 0; j < n; ++j) {
                double tmp = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = tmp;
            }
        }
        const double inv = 1.0 / a[k * n + k];
        for (int i = k + 1; i < n; ++i) {
            double l = a[i * n + k] * inv;
            if (l == 0.0) continue;
            a[i * n + k] = l;
            for (int j = k + 1; j < n; ++j) a[i * n + j] -= l * a[k * n + j];
        }
    }
    return 0;
}

static void lu_solve(int n, const double *lu, const int *piv, double *b)
{
    /* Every interchange first (L's rows were swapped with them), then L y = P b, U x = y. */
    for (int k = 0; k < n; ++k)
        if (piv[k] != k) { double tmp = b[k]; b[k] = b[piv[k]]; b[piv[k]] = tmp; }
    for (int k = 0; k < n; ++k)
        for (int i = k + 1; i < n; ++i) b[i] -= lu[i * n + k] * b[k];
    for (int i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (int j = i + 1; j < n; ++j) s -= lu[i * n + j] * b[j];
        b[i] = s / lu[i * n + i];
    }
}

int qbg_n_states(void) { return N_STATES; }
int qbg_n_bonds(void) { return N_BONDS; }

void qbg_rhs(double t, const double *y, const double *u, const double *P, double *out)
{ rhs(t, y, u, P, out); }

void qbg_jac(double t, const double *y, const double *u, const double *P, double *out)
{
    memset(out, 0, sizeof(double) * N_STATES * N_STATES);
    jac(t, y, u, P, out);
}

void qbg_bonds(double t, const double *y, const double *u, const double *P, double *out)
{ bonds(t, y, u, P, out); }

void qbg_energy(double t, const double *y, const double *u, const double *P, double *out)
{ energy(t, y, u, P, out); }

/*
 * One step of an autonomous Rosenbrock method in the Jacobian-product-free form of
 * integrate.py: (I/(h g) - J) U_i = F(y + sum a_ij U_j) + sum (c_ij / h) U_j,
 * y_new = y + sum m_i U_i. tab = [g, a (s*s), c (s*s), m (s), alpha (s), new_f (s)].
 * work holds n * n + (s + 2) * n doubles, piv n ints (the caller's: the library keeps no
 * state, so steppers in several threads do not meet). Returns 0, 1 for a singular iteration
 * matrix, 2 for a non-finite new state.
 */
int qbg_rosenbrock(int s, const double *tab, double t, double h, const double *y,
                   const double *u, const double *P, double *y_new, double *work, int *piv)
{
    const int n = N_STATES;
    double *w = work, *stages = w + n * n, *y_stage = stages + s * n, *f = y_stage + n;
    const double g = tab[0], *a = tab + 1, *c = tab + 1 + s * s, *m = tab + 1 + 2 * s * s;
    const double *alpha = m + s, *new_f = alpha + s;
    qbg_jac(t, y, u, P, w);
    for (int k = 0; k < n * n; ++k) w[k] = -w[k];
    for (int k = 0; k < n; ++k) w[k * n + k] += 1.0 / (h * g);
    if (lu_factor(n, w, piv)) return 1;
    rhs(t, y, u, P, f);
    for (int i = 0; i < s; ++i) {
        double *stage = stages + i * n;
        if (i > 0 && new_f[i] != 0.0) {
            for (int k = 0; k < n; ++k) {
                double v = 0.0;
                for (int j = 0; j < i; ++j) v += a[i * s + j] * stages[j * n + k];
                y_stage[k] = v + y[k];
            }
            rhs(t + alpha[i] * h, y_stage, u, P, f);
        }
        for (int k = 0; k < n; ++k) {
            double v = 0.0;
            for (int j = 0; j < i; ++j) v += c[i * s + j] * stages[j * n + k];
            stage[k] = v * (1.0 / h) + f[k];
        }
        lu_solve(n, w, piv, stage);
    }
    int finite = 1;
    for (int k = 0; k < n; ++k) {
        double v = 0.0;
        for (int i = 0; i < s; ++i) v += m[i] * stages[i * n + k];
        y_new[k] = v + y[k];
        finite &= isfinite(y_new[k]);
    }
    return finite ? 0 : 2;
}

/*
 * out[group[k]] += weight[k] * e[bond[k]] * f[bond[k]] over the k terms, out zeroed first;
 * v holds the 2 N_BONDS bond values.
 */
void qbg_powers(double t, const double *y, const double *u, const double *P, int terms,
                const int *group, const int *bond, const double *weight, int groups,
                double *out, double *v)
{
    bonds(t, y, u, P, v);
    for (int k = 0; k < groups; ++k) out[k] = 0.0;
    for (int k = 0; k < terms; ++k)
        out[group[k]] += weight[k] * v[bond[k]] * v[N_BONDS + bond[k]];
}
"""


def c_source(code: dict, n_states: int, n_bonds: int) -> str:
    """
    Write the whole C library for one model's generated programs.

    :param code: the generated programs of :func:`.codegen.compile_equations` (``rhs``, ``jac``,
        ``bonds``, ``energy``) and ``flat``, the Jacobian's non-zero flat indices.
    """
    jac_targets = [f'out[{i}]' for i in code['flat']]
    parts = ['/* Generated by quad_bg_sim.bondgraph.native: do not edit. */',
             '#include <math.h>', '#include <string.h>',
             f'#define N_STATES {n_states}', f'#define N_BONDS {n_bonds}',
             '',
             c_function(code['rhs'], 'rhs'),
             c_function(code['jac'], 'jac', jac_targets),
             c_function(code['bonds'], 'bonds'),
             c_function(code['energy'], 'energy'),
             _RUNTIME]
    return '\n'.join(parts)


def _compiler() -> str | None:
    return shutil.which(os.environ.get('CC', 'cc'))


def _checksum_file(library: Path) -> Path:
    return library.with_name(library.name + '.sha256')


def library_problem(library: Path) -> str | None:
    """Why the cached ``library`` may not be loaded, or None when it may."""
    problem = cache.file_problem(library)
    if problem is not None:
        return problem
    checksum = _checksum_file(library)
    if not os.path.lexists(checksum):
        return f'no checksum file {checksum.name}'
    problem = cache.file_problem(checksum)
    if problem is not None:
        return f'checksum file {checksum.name} {problem}'
    try:
        record = json.loads(checksum.read_text(encoding='utf-8'))
        data = library.read_bytes()
    except (OSError, ValueError):
        return f'checksum file {checksum.name} unreadable'
    if not isinstance(record, dict) or record.get('library') != library.name:
        return f'checksum file {checksum.name} is for another library'
    if record.get('sha256') != cache.sha256(data):
        return 'content does not match its sha256'
    return None


def _build(source: str, library: Path) -> None:
    """
    Compile ``source`` into the shared object ``library`` (atomically replaced).

    The library is private (0700) and its sha256 written next to it (:func:`library_problem`).
    """
    compiler = _compiler()
    if compiler is None:
        raise BuildError(f"no C compiler ({os.environ.get('CC', 'cc')}) on PATH")
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        c_file = Path(tmp) / 'kernel.c'
        c_file.write_text(source)
        built = Path(tmp) / 'kernel.so'
        # -O1: the straight-line programs gain little from -O2 but compile several times
        # slower there (quad3d's Jacobian is about 3000 lines).
        result = subprocess.run(
            [compiler, '-O1', '-fPIC', '-shared', '-o', str(built), str(c_file), '-lm'],
            capture_output=True, text=True)
        if result.returncode != 0:
            first = (result.stderr.strip().splitlines() or ['(no output)'])[0]
            raise BuildError(f'{Path(compiler).name} failed: {first}')
        built.chmod(0o700)
        digest = cache.sha256(built.read_bytes())
        built.replace(library)
    record = {'library': library.name, 'sha256': digest}
    cache.write_private(_checksum_file(library), json.dumps(record).encode())


# Every argument a C pointer or number: ctypes converts a Python int to a pointer in about a
# tenth of the time ndarray.ctypes.data_as takes, so the hot calls pass precomputed addresses.
_P = ctypes.c_void_p
_D = ctypes.c_double
_I = ctypes.c_int
_SIGNATURES = {
    'qbg_rhs': [_D, _P, _P, _P, _P], 'qbg_jac': [_D, _P, _P, _P, _P],
    'qbg_bonds': [_D, _P, _P, _P, _P], 'qbg_energy': [_D, _P, _P, _P, _P],
    'qbg_rosenbrock': [_I, _P, _D, _D, _P, _P, _P, _P, _P, _P],
    'qbg_powers': [_D, _P, _P, _P, _I, _P, _P, _P, _I, _P, _P],
}


def _address(array: np.ndarray) -> int:
    return array.ctypes.data


def _buffer(size: int, dtype=float) -> tuple[np.ndarray, int]:
    array = np.zeros(size, dtype=dtype)
    return array, _address(array)


class NativeKernel:
    """
    The compiled programs of one model.

    ``rhs``, ``jac``, ``bonds`` and ``energy`` have the signatures of
    :class:`.codegen.CompiledEquations` (and return fresh arrays); :meth:`bind` gives the fast
    form a plant steps and observes with.
    """

    def __init__(self, library: Path, n_states: int, n_bonds: int) -> None:
        lib = ctypes.CDLL(str(library))
        lib.qbg_n_states.restype = lib.qbg_n_bonds.restype = ctypes.c_int
        if lib.qbg_n_states() != n_states or lib.qbg_n_bonds() != n_bonds:
            raise OSError(f'{library.name}: compiled for another model size')
        for name, argtypes in _SIGNATURES.items():
            function = getattr(lib, name)
            function.argtypes = argtypes
            function.restype = ctypes.c_int if name == 'qbg_rosenbrock' else None
        self.library = library
        self.n_states, self.n_bonds = n_states, n_bonds
        self.lib = lib

    def _vector(self, function, size: int, t, y, u, P) -> np.ndarray:
        out = np.empty(size)
        arrays = [np.ascontiguousarray(v, dtype=float) for v in (y, u, P)]
        function(float(t), *(_address(a) for a in arrays), _address(out))
        return out

    def rhs(self, t, y, u, P) -> np.ndarray:
        """State rates, shape (n,)."""
        return self._vector(self.lib.qbg_rhs, self.n_states, t, y, u, P)

    def jac(self, t, y, u, P) -> np.ndarray:
        """Dense Jacobian of the rates, shape (n, n)."""
        n = self.n_states
        return self._vector(self.lib.qbg_jac, n * n, t, y, u, P).reshape(n, n)

    def bonds(self, t, y, u, P) -> np.ndarray:
        """Efforts then flows of every bond, shape (2 m,)."""
        return self._vector(self.lib.qbg_bonds, 2 * self.n_bonds, t, y, u, P)

    def energy(self, t, y, u, P) -> list[float]:
        """Return the stored energy, as a one-element list."""
        return self._vector(self.lib.qbg_energy, 1, t, y, u, P).tolist()

    def bind(self, u: np.ndarray, P: np.ndarray) -> 'BoundKernel':
        """Bind the kernel to inputs ``u`` and parameters ``P`` the caller updates in place."""
        return BoundKernel(self, u, P)


class BoundKernel:
    """
    A kernel's functions of (t, y) for fixed input and parameter arrays.

    Owns its buffers (one per instance, so plants in different threads do not meet). Every
    result is a fresh array.

    :raises ValueError: ``u`` or ``P`` is not a contiguous float array of the model's size.
    """

    def __init__(self, kernel: NativeKernel, u: np.ndarray, P: np.ndarray) -> None:
        for what, array in (('u', u), ('P', P)):
            if array.dtype != float or not array.flags.c_contiguous:
                raise ValueError(f'{what} must be a contiguous float array (it is read in place)')
        self.kernel = kernel
        self.lib = kernel.lib
        self.n_states, self.n_bonds = kernel.n_states, kernel.n_bonds
        self.u, self.P = u, P
        self._u, self._P = _address(u), _address(P)
        self._y, self._y_p = _buffer(self.n_states)
        self._y_new, self._y_new_p = _buffer(self.n_states)
        self._bonds, self._bonds_p = _buffer(2 * self.n_bonds)
        self._energy, self._energy_p = _buffer(1)
        self._weights = None

    def _load(self, y: np.ndarray) -> int:
        self._y[:] = y
        return self._y_p

    def bonds(self, t: float, y: np.ndarray) -> np.ndarray:
        """Efforts then flows of every bond, shape (2 m,)."""
        self.lib.qbg_bonds(t, self._load(y), self._u, self._P, self._bonds_p)
        return self._bonds.copy()

    def energy(self, t: float, y: np.ndarray) -> float:
        """Return the stored energy [J]."""
        self.lib.qbg_energy(t, self._load(y), self._u, self._P, self._energy_p)
        return float(self._energy[0])

    def set_power_weights(self, matrix: np.ndarray) -> None:
        """Take the groups × bonds weighting of the e·f products :meth:`group_powers` sums."""
        if matrix.shape[1] != self.n_bonds:
            raise ValueError(f'power matrix: {matrix.shape[1]} columns for {self.n_bonds} bonds')
        groups, bonds = np.nonzero(matrix)
        self._weights = [np.ascontiguousarray(groups, dtype=np.intc),
                         np.ascontiguousarray(bonds, dtype=np.intc),
                         np.ascontiguousarray(matrix[groups, bonds], dtype=float)]
        self._terms, self._groups = int(groups.size), int(matrix.shape[0])
        self._weight_p = [_address(a) for a in self._weights]
        self._powers, self._powers_p = _buffer(self._groups)

    def group_powers(self, t: float, y: np.ndarray) -> np.ndarray:
        """``matrix @ (e * f)`` for the matrix of :meth:`set_power_weights`, in one call."""
        group, bond, weight = self._weight_p
        self.lib.qbg_powers(t, self._load(y), self._u, self._P, self._terms, group, bond, weight,
                            self._groups, self._powers_p, self._bonds_p)
        return self._powers.copy()

    def rosenbrock_stepper(self, tableau: RosenbrockTableau,
                           name: str) -> Callable[[float, float, np.ndarray], np.ndarray]:
        """
        Return ``step(t, h, y) -> y_new``: :meth:`rosenbrock` with a workspace of its own.

        :param tableau: the method.
        :param name: the method's name, for the error messages.
        """
        return partial(self.rosenbrock, RosenbrockWorkspace(tableau, name, self.n_states))

    def rosenbrock(self, stepper: 'RosenbrockWorkspace', t: float, h: float,
                   y: np.ndarray) -> np.ndarray:
        """
        One autonomous Rosenbrock step of ``stepper``'s method, with its workspace.

        :raises np.linalg.LinAlgError: singular iteration matrix.
        :raises FloatingPointError: non-finite new state.
        """
        status = self.lib.qbg_rosenbrock(
            stepper.n_stages, stepper.tableau_p, t, h, self._load(y), self._u, self._P,
            self._y_new_p, stepper.work_p, stepper.pivots_p)
        if status == 1:
            raise np.linalg.LinAlgError(
                f'the iteration matrix I/(h*gamma) - J is singular at t={t!r} s with h={h!r} s')
        if status != 0:
            raise FloatingPointError(
                f'{stepper.name}: non-finite state after the step from t={t!r} s with '
                f'h={h!r} s; t and y keep their values before the step')
        return self._y_new.copy()


def packed_tableau(tableau: RosenbrockTableau) -> np.ndarray:
    """``[gamma, a, c, m, alpha, new_f]`` as ``qbg_rosenbrock`` reads it."""
    return np.ascontiguousarray(np.concatenate(
        [[tableau.gamma], tableau.a.ravel(), tableau.c.ravel(), tableau.m, tableau.alpha,
         np.array(tableau.new_evaluations, dtype=float)]), dtype=float)


class RosenbrockWorkspace:
    """
    The packed tableau and the buffers of one stepper's ``qbg_rosenbrock`` calls.

    One per stepper, so steppers in several threads do not meet.
    """

    def __init__(self, tableau: RosenbrockTableau, name: str, n_states: int) -> None:
        self.name = name
        self.n_stages = tableau.stages
        self._tableau = packed_tableau(tableau)
        self.tableau_p = _address(self._tableau)
        n = n_states
        self._work, self.work_p = _buffer(n * n + (tableau.stages + 2) * n)
        self._pivots, self.pivots_p = _buffer(n, np.intc)


_notes: set[str] = set()


def _note(message: str) -> None:
    # One line per process and cause: the Python programs still run, only slower.
    if message not in _notes:
        _notes.add(message)
        print(f'quad_bg_sim: {message}; using the Python kernels', file=sys.stderr)


def enabled() -> bool:
    """Whether native kernels may be used (``QUAD_BG_SIM_NATIVE`` is not ``0``)."""
    return os.environ.get('QUAD_BG_SIM_NATIVE', '1') != '0'


def load_kernel(code: dict, n_states: int, n_bonds: int, folder: Path | None,
                stem: str) -> NativeKernel | None:
    """
    Load the compiled kernel of generated ``code`` from ``folder``, building it there first.

    :param folder: the code cache (None, or a cache that cannot be written: build in a
        temporary directory, used once).
    :param stem: the cache file name without suffix (model name and structure key).
    :return: the kernel, or None when native kernels are disabled or cannot be built.
    """
    if not enabled():
        return None
    name = f'{stem}-c{NATIVE_VERSION}.so'
    try:
        if folder is not None:
            library = folder / name
            if os.path.lexists(library):
                problem = library_problem(library)
                if problem is None:
                    return NativeKernel(library, n_states, n_bonds)
                cache.warn(f'native kernel {library} rejected ({problem}); rebuilding')
            try:
                _build(c_source(code, n_states, n_bonds), library)
                return NativeKernel(library, n_states, n_bonds)
            except BuildError:
                raise
            except OSError:
                pass    # a cache that cannot be written: build for this process only, below
        with tempfile.TemporaryDirectory(prefix='quad_bg_sim-') as temporary:
            # Loaded before the directory goes: the process keeps the mapped library.
            library = Path(temporary) / name
            _build(c_source(code, n_states, n_bonds), library)
            return NativeKernel(library, n_states, n_bonds)
    except (OSError, TranslationError) as exc:
        _note(f'native kernel for {stem.split("-")[0]} not built ({exc})')
        return None


def kernel_for(compiled: 'CompiledEquations') -> NativeKernel | None:
    """
    :func:`load_kernel` of a model's generated programs, in the code cache they came from.

    :param compiled: the programs (:func:`.codegen.compile_equations` or
        :func:`.codegen.compile_graph`).
    :return: the kernel, or None when native kernels are disabled or cannot be built.
    """
    return load_kernel(compiled.programs, compiled.n_states, compiled.n_bonds,
                       compiled.cache_folder, compiled.stem)
