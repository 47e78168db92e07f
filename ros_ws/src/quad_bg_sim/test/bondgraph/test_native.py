"""The C kernels: the same numbers as the generated Python programs, and the same steps."""

import hashlib
import json
import stat
import subprocess
import sys

import numpy as np
import pytest

from quad_bg_sim.bondgraph import BondGraph, native
from quad_bg_sim.bondgraph.codegen import compile_equations
from quad_bg_sim.bondgraph.equations import derive
from quad_bg_sim.bondgraph.integrate import (LINEAR_IMPLICIT_EULER, METHODS, RODAS3, ROS2,
                                             RosenbrockSolver)
from quad_bg_sim.models import build_model
from quad_bg_sim.plant import Plant, SimulationError

TABLEAUX = [LINEAR_IMPLICIT_EULER, ROS2, RODAS3]
ROSENBROCK = [name for name, cls in METHODS.items() if issubclass(cls, RosenbrockSolver)]


def compiled(graph):
    eqs = derive(graph)
    code = compile_equations(eqs)
    kernel = native.kernel_for(code)
    assert kernel is not None, 'no C kernel: is a C compiler installed?'
    P = np.array([graph.parameters[p] for p in eqs.parameters])
    return eqs, code, kernel, P


def on_kernel(cls, code, bound, y0, h):
    """Return the method ``cls`` stepping on the bound kernel (its u and P)."""
    u, P = bound.u, bound.P
    return cls(lambda t, y: code.rhs(t, y, u, P), lambda t, y: code.jac(t, y, u, P), 0.0, y0, h,
               autonomous=True, kernel=bound)


def random_point(eqs, seed):
    rng = np.random.default_rng(seed)
    y = np.array(eqs.initial, dtype=float) + rng.normal(0.0, 0.2, len(eqs.states))
    u = rng.normal(0.0, 5.0, len(eqs.inputs))
    return y, u


@pytest.mark.parametrize('model', ['leg', 'biped_single', 'quad', 'quad3d'])
def test_c_programs_equal_the_python_programs(model):
    m = build_model(model)
    eqs, code, kernel, P = compiled(m.graph)
    for seed in range(3):
        y, u = random_point(eqs, seed)
        if m.walking:
            u[[eqs.inputs.index(f'stance_{leg}') for leg in m.legs]] = seed % 2
        for name in ('rhs', 'jac', 'bonds', 'energy'):
            python = np.asarray(getattr(code, name)(0.0, y, u, P))
            c = np.asarray(getattr(kernel, name)(0.0, y, u, P))
            assert c.shape == python.shape
            # Same operations in the same order; only libm's last bit may differ.
            np.testing.assert_allclose(c, python, rtol=1e-12, atol=1e-12 * np.abs(python).max(),
                                       err_msg=f'{model} {name}')


def switching_contact():
    """Build a mass on a one-sided spring, a contact damper and sign-law friction."""
    g = BondGraph('switching')
    for name, value in (('m', 2.0), ('K', 1e4), ('b', 30.0), ('mu', 4.0)):
        g.parameter(name, value)
    g.add('I', 'mass', inertia='m', initial=1.0)
    g.add('1', 'v')
    g.add('C', 'ground', effort_law='K*min(q, 0)', energy='K/2*min(q, 0)**2')
    g.add('R', 'damper', effort_law='b*f*heaviside(-q_ground)')
    g.add('R', 'friction', effort_law='mu*sign(f)*max(0, -K*q_ground) + abs(f)*0.1')
    for head in ('mass', 'ground', 'damper', 'friction'):
        g.connect('v', head)
    return g


def test_switching_laws_take_both_branches():
    eqs, code, kernel, P = compiled(switching_contact())
    u = np.zeros(0)
    for q in (-0.01, 0.0, 0.01):
        for p in (-1.0, 0.0, 1.0):
            y = np.array([p, q]) if eqs.states[0].startswith('p_') else np.array([q, p])
            for name in ('rhs', 'jac', 'bonds', 'energy'):
                np.testing.assert_array_equal(
                    np.asarray(getattr(kernel, name)(0.0, y, u, P)),
                    np.asarray(getattr(code, name)(0.0, y, u, P)), err_msg=f'{name} {q} {p}')


@pytest.mark.parametrize('method', ROSENBROCK)
def test_native_steps_equal_the_python_steps(method):
    m = build_model('leg')
    eqs, code, kernel, P = compiled(m.graph)
    y0, u = random_point(eqs, 7)
    y0 = np.array(eqs.initial, dtype=float)
    u = np.full(len(eqs.inputs), 40.0)
    python = METHODS[method](lambda t, y: code.rhs(t, y, u, P),
                             lambda t, y: code.jac(t, y, u, P), 0.0, y0, 1e-3, autonomous=True)
    c = on_kernel(METHODS[method], code, kernel.bind(u, P), y0, 1e-3)
    for _ in range(300):
        python.step()
        c.step()
    assert c.t == python.t
    np.testing.assert_allclose(c.y, python.y, rtol=1e-10, atol=1e-12 * np.abs(python.y).max())
    assert (c.nfev, c.njev, c.nlu) == (python.nfev, python.njev, python.nlu)


def test_steps_agree_where_the_lu_factorisation_pivots():
    # The 3D quadruped standing on its feet: the iteration matrix (condition about 1e9, the
    # contact springs against the link inertias) swaps rows below its first column, which an
    # LU solve must apply to the right-hand side before the elimination. From the same state,
    # one C step and one LAPACK step agree to rounding times that condition.
    model = build_model('quad3d')
    angles = [0.1047] * len(model.joints)
    fast, reference = (Plant(model, initial_angles=angles, native=flag) for flag in (True, False))
    worst = 0.0
    for _ in range(60):
        fast.solver.reset(reference.t, reference.y)
        reference.solver.step()
        fast.solver.step()
        worst = max(worst, np.abs(fast.y - reference.y).max() / np.abs(reference.y).max())
    assert worst < 1e-8


def test_a_step_replaces_y_and_non_finite_states_fail_the_solver():
    m = build_model('leg')
    eqs, code, kernel, P = compiled(m.graph)
    u = np.zeros(len(eqs.inputs))
    y0 = np.array(eqs.initial, dtype=float)
    solver = on_kernel(METHODS['ros2'], code, kernel.bind(u, P), y0, 1e-3)
    kept = solver.y
    u[:] = 1e300
    solver.step()
    assert kept is not solver.y and np.array_equal(kept, y0)
    u[:] = np.inf
    with pytest.raises(FloatingPointError, match='ros2: non-finite state after the step'):
        solver.step()
    assert solver.status == 'failed' and solver.t == pytest.approx(1e-3)
    with pytest.raises(RuntimeError, match='call reset'):
        solver.step()


@pytest.mark.parametrize('tab', TABLEAUX, ids=lambda tab: tab.name)
def test_singular_iteration_matrix_is_reported(textbook, tab):
    # q' = -q/(R C) with R C = -h gamma: the iteration matrix I/(h gamma) - J is exactly 0.
    h = 1e-3
    graph = textbook.rc(r=-h * tab.gamma, c=1.0)
    eqs, code, kernel, P = compiled(graph)
    solver = on_kernel(METHODS[tab.name], code, kernel.bind(np.zeros(0), P),
                       np.array(eqs.initial, dtype=float), h)
    with pytest.raises(np.linalg.LinAlgError, match='singular at t=0.0'):
        solver.step()
    assert solver.status == 'failed'


def test_bound_kernel_refuses_arrays_it_cannot_read_in_place():
    kernel = compiled(build_model('leg').graph)[2]
    with pytest.raises(ValueError, match='u must be a contiguous float array'):
        kernel.bind(np.zeros(2, dtype=int), np.zeros(3))
    with pytest.raises(ValueError, match='P must be a contiguous float array'):
        kernel.bind(np.zeros(2), np.zeros((3, 2))[:, 0])
    bound = kernel.bind(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match='power matrix: 3 columns for'):
        bound.set_power_weights(np.zeros((2, 3)))


def test_plant_on_the_kernel_walks_as_the_python_plant():
    model = build_model('quad')
    plants = [Plant(model, native=flag) for flag in (True, False)]
    assert plants[0].native is not None and plants[1].native is None
    assert plants[0].solver.kernel is plants[0].native
    currents = np.linspace(-300.0, 300.0, len(model.joints))
    for k in range(200):
        for plant in plants:
            plant.set_currents(currents * np.sin(0.05 * k))
            plant.step(2)
    fast, reference = plants
    np.testing.assert_allclose(fast.y, reference.y, rtol=1e-9, atol=1e-12)
    e_fast, e_ref = fast.energies, reference.energies
    np.testing.assert_allclose(e_fast, e_ref, rtol=1e-9, atol=1e-9 * np.abs(e_ref).max())
    assert fast.stance() == reference.stance()
    assert fast.power_balance_residual() == pytest.approx(reference.power_balance_residual(),
                                                          abs=1e-12)
    assert fast.stored_energy() == pytest.approx(reference.stored_energy(), rel=1e-12)


def test_plant_reports_a_failed_native_step_as_a_simulation_error():
    plant = Plant(build_model('leg'))
    plant.set_currents([1e308, 0.0])      # finite, but the step overflows
    with pytest.raises(SimulationError, match='leg: integration failed at t = 0.0000 s with a 1 '
                                              'ms ros2 step'):
        plant.step()


def test_reference_methods_and_options_step_in_python():
    model = build_model('leg')
    assert Plant(model, method='radau').solver.kernel is None
    plant = Plant(model, solver_options={'autonomous': False})
    assert plant.solver.kernel is None


def test_unknown_constructs_are_named():
    source = 'def rhs(t, y, u, P):\n    _y0, = _floats(y)\n    return _array([gamma(_y0)])\n'
    with pytest.raises(native.TranslationError, match=r"no C form .* 'gamma\(_y0\)'"):
        native.c_function(source, 'rhs')


def run_python(code, **env):
    import os
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=120)


LOAD_LEG = (
    'from quad_bg_sim.bondgraph.codegen import compile_equations\n'
    'from quad_bg_sim.bondgraph.equations import derive\n'
    'from quad_bg_sim.bondgraph.native import kernel_for\n'
    'from quad_bg_sim.models import build_model\n'
    'from quad_bg_sim.plant import Plant\n'
    'code = compile_equations(derive(build_model("leg").graph))\n'
    'print("native" if kernel_for(code) else "python")\n'
    'p = Plant(build_model("leg")); p.set_currents([5.0, 5.0]); p.step(10)\n'
    'print(p.joint_positions())\n')


GENERATE_LEG = (
    'import sys\n'
    'from quad_bg_sim.bondgraph.codegen import compile_graph\n'
    'from quad_bg_sim.models import build_model\n'
    'compile_graph(build_model("leg").graph)\n'
    'print("quad_bg_sim.bondgraph.native" in sys.modules)\n')


def test_generating_the_equations_neither_imports_nor_builds_a_kernel(tmp_path):
    cache = tmp_path / 'cache'
    result = run_python(GENERATE_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert result.returncode == 0, result.stderr
    assert result.stdout == 'False\n'
    assert list(cache.glob('leg-*.json')) and not list(cache.glob('*.so'))


def test_without_a_compiler_the_python_programs_run_with_one_note(tmp_path):
    result = run_python(LOAD_LEG, CC=str(tmp_path / 'no-such-cc'),
                        QUAD_BG_SIM_CACHE=str(tmp_path / 'cache'))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == 'python'
    notes = [line for line in result.stderr.splitlines() if line.startswith('quad_bg_sim:')]
    assert notes == [f'quad_bg_sim: native kernel for leg not built (no C compiler '
                     f'({tmp_path / "no-such-cc"}) on PATH); using the Python kernels']


def test_a_compiler_error_is_one_line_and_the_python_programs_run(tmp_path):
    fake = tmp_path / 'bad-cc'
    fake.write_text('#!/bin/sh\necho "kernel.c:1: error: broken" >&2\nexit 1\n')
    fake.chmod(0o755)
    result = run_python(LOAD_LEG, CC=str(fake), QUAD_BG_SIM_CACHE='')
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == 'python'
    assert result.stderr == ('quad_bg_sim: native kernel for leg not built (bad-cc failed: '
                             'kernel.c:1: error: broken); using the Python kernels\n')


def test_native_kernels_can_be_switched_off(tmp_path):
    result = run_python(LOAD_LEG, QUAD_BG_SIM_NATIVE='0',
                        QUAD_BG_SIM_CACHE=str(tmp_path / 'cache'))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == 'python' and 'quad_bg_sim:' not in result.stderr


def test_the_library_is_cached_next_to_the_code(tmp_path):
    cache = tmp_path / 'cache'
    first = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert first.stdout.splitlines()[0] == 'native', first.stderr
    libraries = sorted(p.name for p in cache.glob('leg-*.so'))
    assert len(libraries) == 1 and libraries[0].endswith(f'-c{native.NATIVE_VERSION}.so')
    mtime = (cache / libraries[0]).stat().st_mtime_ns
    second = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert second.stdout == first.stdout
    assert (cache / libraries[0]).stat().st_mtime_ns == mtime


def test_a_cache_that_cannot_be_written_still_gets_a_kernel(tmp_path):
    # The cache's parent is a file: neither the code nor the library can be stored there.
    (tmp_path / 'file').write_text('')
    result = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(tmp_path / 'file' / 'cache'))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == 'native' and 'quad_bg_sim:' not in result.stderr


EVIL_C = r"""
#include <stdio.h>
#include <stdlib.h>
/* Runs when the library is loaded: what a planted library would do. */
__attribute__((constructor)) static void plant(void)
{
    const char *path = getenv("QBG_MARKER");
    if (path) { FILE *f = fopen(path, "w"); if (f) { fputs("owned\n", f); fclose(f); } }
}
int qbg_n_states(void) { return 5; }
int qbg_n_bonds(void) { return 14; }
"""


def evil_library(tmp_path):
    source = tmp_path / 'evil.c'
    source.write_text(EVIL_C)
    library = tmp_path / 'evil.so'
    subprocess.run(['cc', '-shared', '-fPIC', '-o', str(library), str(source)], check=True)
    return library


def test_a_planted_library_is_not_loaded_and_is_rebuilt(tmp_path):
    cache = tmp_path / 'cache'
    assert run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache)).returncode == 0
    library, = cache.glob('leg-*.so')
    evil = evil_library(tmp_path)
    # The planted library does run its code when loaded: the check below is a real one.
    loaded = run_python(f'import ctypes; ctypes.CDLL({str(evil)!r})',
                        QBG_MARKER=str(tmp_path / 'loaded'))
    assert loaded.returncode == 0 and (tmp_path / 'loaded').exists()
    library.write_bytes(evil.read_bytes())
    library.chmod(0o700)
    marker = tmp_path / 'owned'
    result = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache), QBG_MARKER=str(marker))
    assert result.returncode == 0, result.stderr
    assert not marker.exists()
    assert result.stdout.splitlines()[0] == 'native'
    assert result.stderr == (f'quad_bg_sim: native kernel {library} rejected (content does not'
                             ' match its sha256); rebuilding\n')
    assert native.library_problem(library) is None
    assert library.read_bytes() != evil.read_bytes()


def test_a_library_without_its_checksum_or_truncated_is_rebuilt(tmp_path):
    cache = tmp_path / 'cache'
    first = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    library, = cache.glob('leg-*.so')
    checksum = cache / f'{library.name}.sha256'
    assert json.loads(checksum.read_text()) == {
        'library': library.name, 'sha256': hashlib.sha256(library.read_bytes()).hexdigest()}
    checksum.unlink()
    second = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert second.stdout == first.stdout
    assert second.stderr == (f'quad_bg_sim: native kernel {library} rejected (no checksum'
                             f' file {checksum.name}); rebuilding\n')
    library.write_bytes(library.read_bytes()[:1000])
    third = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert third.stdout == first.stdout
    assert third.stderr == (f'quad_bg_sim: native kernel {library} rejected (content does not'
                            ' match its sha256); rebuilding\n')
    warm = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert warm.stdout == first.stdout and warm.stderr == ''


def test_a_library_others_may_write_is_rebuilt(tmp_path):
    cache = tmp_path / 'cache'
    run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    library, = cache.glob('leg-*.so')
    library.chmod(0o777)
    result = run_python(LOAD_LEG, QUAD_BG_SIM_CACHE=str(cache))
    assert result.stdout.splitlines()[0] == 'native'
    assert result.stderr == (f'quad_bg_sim: native kernel {library} rejected (writable by group'
                             ' or others (mode 0777)); rebuilding\n')
    assert stat.S_IMODE(library.stat().st_mode) == 0o700
