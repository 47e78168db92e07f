"""
Item 5, growth: derive, generation and step cost against model size, and the fitted exponent.

Sizes: the thesis models (leg, biped_single, biped, quad, quad3d) and a synthetic chain of N
actuated links (quad_bg_sim.models.legs.add_actuated_link, the leg's parameters) with a
torsional spring between each pair of neighbours, N = 1 ... 64. Each size is measured in its
own pinned child process (``python -m bench.growth --chain N`` or ``--model ID``) with the code
cache disabled, so derive and generation are both done there:

* derive: causality and state equations (``derive``);
* generation: the generated rate, Jacobian, bond and energy programs (codegen, sympy CSE and
  forward-mode differentiation), then their compilation;
* step: one ros2 step at 1 ms (one Jacobian, one LU, two rates), median of batches; and one
  evaluation of every bond (what ``Plant`` adds per step for the energy bookkeeping).

Cost per simulated second is 1000 steps. Exponents are least-squares slopes of log(time)
against log(number of states) over the chain sizes.
"""

import argparse
import json
import math
import os
import sys
import time

from bench.common import log, pinned, run_json

CHAIN = (1, 2, 4, 8, 16, 32, 64)
QUICK_CHAIN = (1, 2, 4, 8, 16)
MODELS = ('leg', 'biped_single', 'biped', 'quad', 'quad3d')
# The figures whose growth with the number of states is fitted.
FITTED = ('derive_s', 'generate_s', 'c_build_s', 'step_s', 'c_step_s', 'bonds_s', 'c_bonds_s')
LEG_PARAMETERS = {'R_sh': 0.1, 'R_m': 0.1, 'I_m': 1.0, 'I_w': 5.0, 'K_1': 10.0, 'mu': 0.7,
                  'b': 1.0e7}


def chain(n: int):
    """Build a chain of ``n`` actuated links, neighbours joined by torsional springs K_1."""
    from quad_bg_sim.bondgraph import BondGraph
    from quad_bg_sim.models.legs import add_actuated_link
    g = BondGraph(f'chain{n}')
    for key, value in LEG_PARAMETERS.items():
        g.parameter(key, value)
    parts = [add_actuated_link(g, f'j{i}', 'mu', 'b') for i in range(n)]
    for i in range(1, n):
        g.add('0', f'spring_junction{i}')
        g.add('C', f'spring{i}', k='K_1', role='knee_spring')
        g.connect(parts[i - 1].link, f'spring_junction{i}')
        g.connect(f'spring_junction{i}', f'spring{i}')
        g.connect(f'spring_junction{i}', parts[i].link)
    return g


def _median_batch(fn, steps: int, batches: int = 5, before=None) -> float:
    """Median over ``batches`` of the time per call of ``fn`` in a batch of ``steps`` calls."""
    times = []
    for _ in range(batches):
        if before is not None:
            before()
        s = time.perf_counter()
        for _ in range(steps):
            fn()
        times.append((time.perf_counter() - s) / steps)
    return sorted(times)[len(times) // 2]


def measure(graph, steps: int = 200, model=None) -> dict:
    """
    Derive, generate, compile and step ``graph`` in this process, on both kernels.

    The code cache is a fresh temporary folder: the programs are generated (the cache is
    empty), then the C library is built into it (``c_build_s``: translation and ``cc``, the
    time of a kernel built from cached programs less that of loading it once built).

    :param model: the thesis model the graph is of: its plant's initial state and inputs
        (standing, motors off) are stepped instead of constant currents from rest.
    """
    import shutil
    import tempfile
    cache = tempfile.mkdtemp(prefix='bench-growth-')
    os.environ['QUAD_BG_SIM_CACHE'] = cache
    try:
        return _measure(graph, steps, model)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def _measure(graph, steps: int, model) -> dict:
    import numpy as np

    from quad_bg_sim.bondgraph import codegen
    from quad_bg_sim.bondgraph.equations import derive
    from quad_bg_sim.bondgraph.integrate import make_solver
    from quad_bg_sim.bondgraph.native import kernel_for
    t0 = time.perf_counter()
    eqs = derive(graph)
    t1 = time.perf_counter()
    code = codegen.compile_equations(eqs)
    t2 = time.perf_counter()
    built = kernel_for(codegen.compile_equations(eqs))
    t3 = time.perf_counter()
    loaded = kernel_for(codegen.compile_equations(eqs))
    t4 = time.perf_counter()
    kernel = loaded if built is not None else None
    P = np.array([graph.parameters[p] for p in eqs.parameters])
    u = np.zeros(len(eqs.inputs))
    for i, name in enumerate(eqs.inputs):
        if name.startswith('i_'):
            u[i] = 1.0 if i % 2 == 0 else 0.5
        elif name.startswith('stance_'):
            u[i] = 1.0
    y0 = np.array(eqs.initial, dtype=float)
    if model is not None:
        from quad_bg_sim.plant import Plant
        plant = Plant(model, initial_angles=[0.1047] * len(model.joints), native=False)
        y0, u = plant.y.copy(), plant.u.copy()
    solver = make_solver('ros2', lambda t, y: code.rhs(t, y, u, P),
                         lambda t, y: code.jac(t, y, u, P), 0.0, y0, 1e-3, autonomous=True)
    # Each batch restarts from the initial state: a step costs the same wherever it is, and
    # an unactuated model would otherwise drift (or fall) out of its valid range.
    step_s = _median_batch(solver.step, steps, before=lambda: solver.reset(0.0, y0))
    y = solver.y
    bonds_s = _median_batch(lambda: code.bonds(0.0, y, u, P), steps)
    jac = code.jac(0.0, y, u, P)
    lines = sum(src.count('\n') for src in code.sources.values())
    out = {'n_states': len(eqs.states), 'n_bonds': len(graph.bonds),
           'n_elements': len(graph.elements), 'jacobian_nonzeros': int(np.count_nonzero(jac)),
           'generated_lines': lines, 'derive_s': t1 - t0, 'generate_s': t2 - t1,
           'step_s': step_s, 'bonds_s': bonds_s, 'finite': bool(np.isfinite(y).all()),
           'kernel': 'python' if kernel is None else 'c', 'c_build_s': None,
           'c_load_s': None, 'c_step_s': None, 'c_bonds_s': None, 'c_finite': None}
    if kernel is None:
        return out
    bound = kernel.bind(np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(P))
    native = make_solver('ros2', lambda t, y: code.rhs(t, y, u, P),
                         lambda t, y: code.jac(t, y, u, P), 0.0, y0, 1e-3, kernel=bound,
                         autonomous=True)
    out['c_step_s'] = _median_batch(native.step, steps, before=lambda: native.reset(0.0, y0))
    y = native.y
    out['c_bonds_s'] = _median_batch(lambda: bound.bonds(0.0, y), steps)
    out['c_finite'] = bool(np.isfinite(y).all())
    out['c_load_s'] = t4 - t3
    out['c_build_s'] = max((t3 - t2) - (t4 - t3), 0.0)
    return out


def fit_exponent(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of log y against log x."""
    pts = [(math.log(x), math.log(y)) for x, y in zip(xs, ys) if x > 0 and y and y > 0]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx if sxx else None


def _child(kind: str, value: str) -> dict:
    cmd = pinned([sys.executable, '-m', 'bench.growth', kind, value])
    return run_json(cmd, timeout=1500)


def run(quick: bool = False, repeats: int | None = None) -> dict:
    """Measure every size in its own process; fit the exponents over the chain."""
    models = []
    for m in (MODELS if not quick else ('leg', 'quad')):
        log(f'growth: {m}')
        models.append({'model': m, **_child('--model', m)})
    chains = []
    for n in (QUICK_CHAIN if quick else CHAIN):
        log(f'growth: chain of {n} links')
        chains.append({'links': n, **_child('--chain', str(n))})
    good = [c for c in chains if not c.get('error')]
    xs = [c['n_states'] for c in good]
    exponents = {key: fit_exponent(xs, [c.get(key) for c in good]) for key in FITTED}
    # The large sizes show the asymptote; the small ones are dominated by fixed costs.
    big = [c for c in good if c['links'] >= 8]
    exponents_large = {key: fit_exponent([c['n_states'] for c in big], [c.get(key) for c in big])
                       for key in FITTED}
    return {'models': models, 'chain': chains, 'exponents': exponents,
            'exponents_from_8_links': exponents_large}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m bench.growth')
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument('--chain', type=int, help='a chain of N actuated links')
    group.add_argument('--model', help='a thesis model id')
    args = p.parse_args(argv)
    if args.chain is not None:
        if args.chain < 1:
            p.error(f'--chain must be at least 1, got {args.chain}')
        graph = chain(args.chain)
    else:
        from quad_bg_sim.models import build_model
        model = build_model(args.model)
        print(json.dumps(measure(model.graph, model=model)))
        return 0
    print(json.dumps(measure(graph)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
