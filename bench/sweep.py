"""
Sweep throughput: 10 s quad trots through the local process pool and through Ray, 1 and 2 cores.

Measured in this process (the backends start their own workers; nothing is pinned, the point is
to use the cores):

* throughput, runs per minute: a grid of ``runs`` 10 s quad trots (``mu_f`` varied around the
  table value, so no two runs are the same) through ``LocalBackend(workers)`` and through a
  private local Ray (``RayBackend(start_local=True, workers=...)``: 127.0.0.1, no dashboard),
  chunked as ``sweep`` chunks them (``default_chunk_size``); the clock runs from the first chunk
  submitted to the last row back, after a warm-up chunk per worker (processes started, the
  kernel loaded from the code cache); the start-up (backend and warm-up) is given apart;
* scaling efficiency: throughput on 2 cores / (2 x throughput on 1 core), per backend;
* overhead per task: ``n_empty`` empty tasks (``abs`` of an int: the round trip through the
  scheduler and back) on 2 workers, and ``n_short`` tasks of one 1 s trot each on 1 worker
  through both backends: (Ray's time - local's) / tasks is what Ray adds to a task that
  does work;
* the in-process baseline: the same runs with ``run_point`` in this process, one after another.
"""

import argparse
from functools import partial
import os
import shutil
import statistics
import sys
import tempfile
import time

from bench.common import log

MODEL, GAIT, DURATION = 'quad', 'trot', 10.0
SHORT_DURATION = 1.0
WORKERS = (1, 2)


def _study(duration: float, runs: int):
    from quad_bg_sim.sweep.study import parse_study
    values = [round(0.45 + 0.1 * k / max(1, runs - 1), 6) for k in range(runs)]
    doc = {'name': 'bench_sweep', 'model': MODEL, 'gait': GAIT, 'duration': duration,
           'parameters': {'mu_f': values}, 'design': 'grid',
           'metrics': ['distance_x_m', 'energy_J.positive']}
    return parse_study(doc, 'bench/sweep.py')


def _points(study):
    from quad_bg_sim.sweep.study import design_points
    return list(enumerate(design_points(study)))


def _drain(backend, fn, chunks) -> tuple[float, int]:
    start = time.perf_counter()
    n = 0
    for result in backend.imap_unordered(fn, chunks):
        n += len(result) if isinstance(result, list) else 1
    return time.perf_counter() - start, n


def _warm(backend, workers: int) -> None:
    from quad_bg_sim.sweep.backends import chunked
    from quad_bg_sim.sweep.worker import run_chunk
    warm = _study(0.1, 2 * workers)
    _drain(backend, partial(run_chunk, warm), chunked(_points(warm), 1))


def _backend(kind: str, workers: int, temp: str):
    if kind == 'ray':
        from quad_bg_sim.sweep.ray_backend import RayBackend
        return RayBackend(start_local=True, workers=workers, temp_dir=temp)
    from quad_bg_sim.sweep.backends import LocalBackend
    return LocalBackend(workers)


def _throughput(kind: str, workers: int, study, repeats: int, temp: str) -> dict:
    from quad_bg_sim.sweep.backends import chunked, default_chunk_size
    from quad_bg_sim.sweep.worker import run_chunk
    points = _points(study)
    size = default_chunk_size(len(points), workers)
    start = time.perf_counter()
    with _backend(kind, workers, temp) as backend:
        _warm(backend, workers)
        startup = time.perf_counter() - start
        walls, errors = [], 0
        for _ in range(repeats):
            t0 = time.perf_counter()
            for rows in backend.imap_unordered(partial(run_chunk, study), chunked(points, size)):
                errors += sum(1 for r in rows if r['error'])
            walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    entry = {'backend': kind, 'workers': workers, 'runs': len(points), 'chunk_size': size,
             'wall_s': walls, 'wall_median_s': wall, 'runs_per_min': 60 * len(points) / wall,
             'startup_s': startup, 'errors': errors}
    log(f'sweep: {kind} x{workers}: {entry["runs_per_min"]:.1f} runs/min '
        f'({len(points)} runs of {study.duration:g} s, chunks of {size}, start-up '
        f'{startup:.1f} s)')
    return entry


def _overheads(repeats: int, n_empty: int, n_short: int, temp: str) -> dict:
    from quad_bg_sim.sweep.backends import chunked
    from quad_bg_sim.sweep.worker import run_chunk
    out: dict = {'n_empty': n_empty, 'n_short': n_short, 'short_duration_s': SHORT_DURATION}
    short = _study(SHORT_DURATION, n_short)
    for kind in ('local', 'ray'):
        with _backend(kind, 2, temp) as backend:
            _warm(backend, 2)
            empty = [_drain(backend, abs, range(-n_empty, 0))[0] for _ in range(repeats)]
        with _backend(kind, 1, temp) as backend:
            _warm(backend, 1)
            runs = [_drain(backend, partial(run_chunk, short), chunked(_points(short), 1))[0]
                    for _ in range(repeats)]
        out[kind] = {'empty_task_s': statistics.median(empty) / n_empty,
                     'short_task_s': statistics.median(runs) / n_short,
                     'empty_wall_s': empty, 'short_wall_s': runs}
        log(f'sweep: {kind}: empty task {1e3 * out[kind]["empty_task_s"]:.2f} ms, one 1 s '
            f'trot per task {1e3 * out[kind]["short_task_s"]:.0f} ms')
    out['ray_extra_per_short_task_s'] = out['ray']['short_task_s'] - out['local']['short_task_s']
    return out


def _in_process(study, repeats: int) -> dict:
    from quad_bg_sim.sweep.worker import run_point
    points = _points(study)
    run_point(study, points[0][1], 0)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i, p in points:
            run_point(study, p, i)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    return {'runs': len(points), 'wall_s': walls, 'runs_per_min': 60 * len(points) / wall}


def run(quick: bool = False, repeats: int | None = None, runs: int | None = None) -> dict:
    """Measure (module docstring); the results of bench/results/sweep.json."""
    from quad_bg_sim.sweep.worker import prepare
    repeats = repeats or (1 if quick else 3)
    duration = 2.0 if quick else DURATION
    runs = runs or (4 if quick else 12)
    study = _study(duration, runs)
    prepare(study)
    temp = tempfile.mkdtemp(prefix='qbs', dir='/tmp')
    try:
        cases = [_throughput(kind, w, study, repeats, temp)
                 for kind in ('local', 'ray') for w in WORKERS]
        baseline = _in_process(study, repeats)
        overheads = _overheads(repeats, 40 if quick else 200, 4 if quick else 12, temp)
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    rate = {(c['backend'], c['workers']): c['runs_per_min'] for c in cases}
    scaling = {kind: rate[(kind, 2)] / (2 * rate[(kind, 1)]) for kind in ('local', 'ray')}
    return {'model': MODEL, 'gait': GAIT, 'duration_s': duration, 'runs': runs,
            'repeats': repeats, 'cores': os.cpu_count(), 'cases': cases,
            'in_process': baseline, 'scaling_efficiency': scaling, 'overheads': overheads}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m bench.sweep', description=__doc__.split('\n')[1])
    p.add_argument('--quick', action='store_true')
    p.add_argument('--repeats', type=int)
    p.add_argument('--runs', type=int)
    args = p.parse_args(argv)
    import json
    json.dump(run(args.quick, args.repeats, args.runs), sys.stdout, indent=1)
    print()
    return 0


if __name__ == '__main__':
    sys.exit(main())
