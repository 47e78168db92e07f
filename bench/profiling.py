"""
Where the time of a run goes: cProfile of the measured loop, and the cost of each primitive.

``python -m bench.profiling --model quad --gait trot --duration 2`` prints one JSON object with
the profile's top entries (by own time), the shares of ``Plant.step`` that the integrator, the
energy bookkeeping and the contact updates take, and the per-call cost of the generated
functions and of the LU factorisation and solves at the model's size.
"""

import argparse
import cProfile
import json
import pstats
import sys
import time
import timeit

# Profile entries whose cumulative time splits a run into the parts a proposal would target.
PARTS = {
    'plant_step': ('plant.py', 'step'),
    'solver_step': ('integrate.py', 'step'),
    'rosenbrock_stage_work': ('integrate.py', '_step_impl'),
    'rhs': ('<generated rhs>', 'rhs'),
    'jac_values': ('<generated _jac_values>', '_jac_values'),
    'jac_scatter': ('codegen.py', 'jac'),
    'powers': ('plant.py', 'powers'),
    'bonds': ('<generated bonds>', 'bonds'),
    'contact_update': ('contact.py', 'update'),
    'record_sample': ('record.py', 'sample'),
    'servo_currents': ('servo.py', 'currents'),
    'gait_reference': ('gaits.py', 'reference'),
}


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
    for k, v in raw.items():
        if k[0] == '~' and ('getrf' in k[2] or 'getrs' in k[2]):
            name = 'lapack_getrf' if 'getrf' in k[2] else 'lapack_getrs'
            parts[name] = {'cumulative_s': v[3], 'calls': v[1]}
    return {'argv': argv, 'run': session.summary(), 'setup_total_s': setup_total,
            'setup_top': setup_top, 'loop_total_s': total, 'top': entries, 'parts': parts}


def primitives(model_id: str, number: int = 2000) -> dict:
    """Per-call cost [us] of the generated functions and the dense LU at a model's size."""
    import numpy as np
    from scipy.linalg import get_lapack_funcs

    from quad_bg_sim.models import build_model
    from quad_bg_sim.plant import Plant

    model = build_model(model_id)
    plant = Plant(model, step=1e-3)
    d, y, u, P = plant.derived, plant.y.copy(), plant.u.copy(), plant.P
    n = len(y)
    jac = d.jac(0.0, y, u, P)
    w = np.asfortranarray(np.eye(n) * 1e3 - jac)
    getrf, getrs = get_lapack_funcs(('getrf', 'getrs'), (w,))
    lu, piv, _ = getrf(w)
    b = np.ones(n)

    def per_call(fn) -> float:
        best = min(timeit.repeat(fn, number=number, repeat=5))
        return best / number * 1e6

    out = {
        'n_states': n, 'n_bonds': len(model.graph.bonds),
        'jacobian_nonzeros': int(np.count_nonzero(jac)),
        'rhs_us': per_call(lambda: d.rhs(0.0, y, u, P)),
        'jac_us': per_call(lambda: d.jac(0.0, y, u, P)),
        'bonds_us': per_call(lambda: d.bonds(0.0, y, u, P)),
        'powers_us': per_call(lambda: d.powers(0.0, y, u, P)),
        'getrf_us': per_call(lambda: getrf(w)),
        'getrs_us': per_call(lambda: getrs(lu, piv, b)),
    }
    start = time.perf_counter()
    steps = 1000
    plant.step(steps)
    out['plant_step_us'] = (time.perf_counter() - start) / steps * 1e6
    start = time.perf_counter()
    for _ in range(steps):
        plant.solver.step()
    out['solver_step_us'] = (time.perf_counter() - start) / steps * 1e6
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m bench.profiling')
    p.add_argument('--model', required=True)
    p.add_argument('--gait', default=None)
    p.add_argument('--duration', type=float, default=2.0)
    args = p.parse_args(argv)
    worker_argv = ['--model', args.model, '--duration', str(args.duration)]
    if args.gait:
        worker_argv += ['--gait', args.gait]
    out = profile_run(worker_argv)
    out['primitives'] = primitives(args.model)
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
