"""
Where the time of a run goes: cProfile of the measured loop, and the cost of each primitive.

``python -m bench.profiling --model quad --gait trot --duration 2`` prints one JSON object with
the profile's top entries (by own time), the cumulative time of the loop's parts (the plant's
step, the integrator, the energy bookkeeping, the record, servo and gait), and the per-call
cost, unprofiled, of each primitive of both kernels at the model's size: the generated Python
programs (with LAPACK's LU) and the C kernel (quad_bg_sim.bondgraph.native), each also as a
whole integrator step and a whole ``Plant.step``. The profiled run steps on the C kernel
(``--python``: on the Python programs).
"""

import argparse
import cProfile
import json
import pstats
import sys
import time
import timeit

# Profile entries whose cumulative time splits a run into the parts a proposal would target:
# (file name suffix, function name); the busiest match counts.
PARTS = {
    'plant_step': ('plant.py', 'step'),
    'solver_step': ('integrate.py', 'step'),
    'native_rosenbrock': ('native.py', 'rosenbrock'),
    'native_group_powers': ('native.py', 'group_powers'),
    'native_bonds': ('native.py', 'bonds'),
    'native_energy': ('native.py', 'energy'),
    'rosenbrock_stage_work': ('integrate.py', '_step_impl'),
    'rhs': ('<generated rhs>', 'rhs'),
    'jac_values': ('<generated _jac_values>', '_jac_values'),
    'jac_scatter': ('codegen.py', 'jac'),
    'powers': ('plant.py', 'powers'),
    'bonds': ('<generated bonds>', 'bonds'),
    'contact_update': ('contact.py', 'update'),
    'record_sample': ('record.py', 'sample'),
    'power_balance_residual': ('plant.py', 'power_balance_residual'),
    'traction': ('plant.py', 'traction'),
    'controller': (('runner.py', 'worker.py'), 'command'),
    'servo_currents': ('servo.py', 'currents'),
    'gait_reference': ('gaits.py', 'reference'),
}
# The group powers are also called by the record: their time under Plant.step alone (the
# Python path calls Derived.powers through a lambda of plant.py).
IN_STEP = {'group_powers_in_step': (('native.py', 'group_powers'), ('plant.py', '<lambda>'))}


def _entry_name(key: tuple[str, int, str]) -> str:
    path, line, func = key
    short = path.rsplit('/', 1)[-1]
    return f'{short}:{line}({func})' if line else func


def _table(prof: cProfile.Profile, top: int) -> tuple[dict, float, list[dict]]:
    raw = pstats.Stats(prof).stats  # {(file, line, func): (cc, nc, tottime, cumtime, callers)}
    total = sum(v[2] for v in raw.values())
    rows = sorted(raw.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    entries = [{'function': _entry_name(k), 'calls': v[1], 'own_s': v[2], 'cumulative_s': v[3],
                'own_share': v[2] / total if total else 0.0} for k, v in rows]
    return raw, total, entries


def profile_run(argv: list[str], top: int = 16) -> dict:
    """
    Profile a ``bench.worker`` run in this process (cProfile): set-up and loop separately.

    :param argv: the worker's arguments.
    :return: ``run`` (the worker's summary, timings inflated by the profiler), ``setup`` and
        ``loop`` (top entries by own time), ``parts`` (cumulative time of the loop's parts).
    """
    from bench import worker
    args = worker.parse_args(argv)
    setup_prof = cProfile.Profile()
    session = setup_prof.runcall(worker.Session, args)
    _, setup_total, setup_top = _table(setup_prof, top)
    prof = cProfile.Profile()
    prof.runcall(session.loop)
    raw, total, entries = _table(prof, top)
    parts = {}
    for part, (file_suffix, func) in PARTS.items():
        hits = [v for k, v in raw.items() if k[0].endswith(file_suffix) and k[2] == func]
        if hits:
            best = max(hits, key=lambda v: v[3])
            parts[part] = {'cumulative_s': best[3], 'calls': best[1]}
    steps = [k for k in raw if k[0].endswith('plant.py') and k[2] == 'step']
    for part, callees in IN_STEP.items():
        cumulative, calls = 0.0, 0
        for k, v in raw.items():
            if any(k[0].endswith(f) and k[2] == fn for f, fn in callees):
                for caller, c in v[4].items():
                    if caller in steps:
                        cumulative += c[3]
                        calls += c[1]
        if calls:
            parts[part] = {'cumulative_s': cumulative, 'calls': calls}
    for k, v in raw.items():
        if k[0] == '~' and ('getrf' in k[2] or 'getrs' in k[2]):
            name = 'lapack_getrf' if 'getrf' in k[2] else 'lapack_getrs'
            parts[name] = {'cumulative_s': v[3], 'calls': v[1]}
    return {'argv': argv, 'run': session.summary(), 'setup_total_s': setup_total,
            'setup_top': setup_top, 'loop_total_s': total, 'top': entries, 'parts': parts}


def _per_call(fn, number: int) -> float:
    """Best of five timeit runs of ``number`` calls, per call [us]."""
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def _per_step(plant, solver_only: bool, steps: int = 100, batches: int = 5) -> float:
    """
    Best per-step time [us] over batches of ``steps`` from the initial state.

    Each batch restarts the plant (motors off), so a model that falls or diverges when left
    alone is timed where it is valid.
    """
    best = float('inf')
    for _ in range(batches):
        plant.reset()
        if solver_only:
            step = plant.solver.step
            start = time.perf_counter()
            for _ in range(steps):
                step()
        else:
            start = time.perf_counter()
            plant.step(steps)
        best = min(best, time.perf_counter() - start)
    return best / steps * 1e6


def _guarded(fn) -> float | str:
    """``fn()``, or the one-line error it raised (a primitive that fails is reported)."""
    try:
        return fn()
    except Exception as exc:  # any failure of a primitive is a result
        return f'{type(exc).__name__}: {exc}'.splitlines()[0]


def primitives(model_id: str, number: int = 2000) -> dict:
    """
    Per-call cost [us] of each kernel's primitives at a model's size.

    :return: sizes; ``python``: the generated programs (rhs, Jacobian, all bonds, the group
        powers of ``Derived.powers``, the stored energy), LAPACK's LU factorisation and
        solve, a whole ros2 step and a whole ``Plant.step`` of a ``Plant(native=False)``;
        ``c`` (None when no kernel was built): the C kernel's rhs, Jacobian and bonds
        (``NativeKernel``, fresh arrays), the bound kernel's bonds, group powers and stored
        energy (``BoundKernel``, what a plant calls), a whole ros2 step on the kernel and a
        whole ``Plant.step`` of a native plant. A figure that could not be taken is its error
        line.
    """
    import numpy as np
    from scipy.linalg import get_lapack_funcs

    from quad_bg_sim.models import build_model
    from quad_bg_sim.plant import Plant

    model = build_model(model_id)
    plant = Plant(model, physics_step=1e-3, native=False)
    d, y, u, P = plant.derived, plant.y.copy(), plant.u.copy(), plant.P
    code = d.code
    n = len(y)
    jac = code.jac(0.0, y, u, P)
    w = np.asfortranarray(np.eye(n) * 1e3 - jac)
    getrf, getrs = get_lapack_funcs(('getrf', 'getrs'), (w,))
    lu, piv, _ = getrf(w)
    b = np.ones(n)
    out = {
        'n_states': n, 'n_bonds': len(model.graph.bonds),
        'jacobian_nonzeros': int(np.count_nonzero(jac)),
        'python': {
            'rhs_us': _per_call(lambda: code.rhs(0.0, y, u, P), number),
            'jac_us': _per_call(lambda: code.jac(0.0, y, u, P), number),
            'bonds_us': _per_call(lambda: code.bonds(0.0, y, u, P), number),
            'powers_us': _per_call(lambda: d.powers(0.0, y, u, P), number),
            'energy_us': _per_call(lambda: code.energy(0.0, y, u, P), number),
            'getrf_us': _per_call(lambda: getrf(w), number),
            'getrs_us': _per_call(lambda: getrs(lu, piv, b), number),
            'solver_step_us': _guarded(lambda: _per_step(plant, True)),
            'plant_step_us': _guarded(lambda: _per_step(plant, False)),
        },
        'c': None,
    }
    kernel = d.kernel
    if kernel is None:
        return out
    native = Plant(model, physics_step=1e-3)
    bound = native.native
    out['c'] = {
        'solver': f'{type(native.solver).__name__} on the C kernel'
        if native.solver.kernel is not None else type(native.solver).__name__,
        'rhs_us': _per_call(lambda: kernel.rhs(0.0, y, u, P), number),
        'jac_us': _per_call(lambda: kernel.jac(0.0, y, u, P), number),
        'bonds_us': _per_call(lambda: kernel.bonds(0.0, y, u, P), number),
        'bound_bonds_us': _per_call(lambda: bound.bonds(0.0, y), number),
        'group_powers_us': _per_call(lambda: bound.group_powers(0.0, y), number),
        'energy_us': _per_call(lambda: bound.energy(0.0, y), number),
        'solver_step_us': _guarded(lambda: _per_step(native, True)),
        'plant_step_us': _guarded(lambda: _per_step(native, False)),
    }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m bench.profiling')
    p.add_argument('--model', required=True)
    p.add_argument('--gait', default=None)
    p.add_argument('--duration', type=float, default=2.0)
    p.add_argument('--python', action='store_true',
                   help='profile the run on the Python programs (the primitives: both)')
    args = p.parse_args(argv)
    worker_argv = ['--model', args.model, '--duration', str(args.duration)]
    if args.gait:
        worker_argv += ['--gait', args.gait]
    if args.python:
        worker_argv.append('--python')
    out = profile_run(worker_argv)
    out['primitives'] = primitives(args.model)
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
