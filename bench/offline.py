"""
Item 1, offline speed: real-time factor of every model and gait on one core, and peak memory.

Three figures per run, from the outside in:

* end to end: ``simulate`` from process start to exit (interpreter, imports, model, equations,
  generated code, the run, the metrics), measured by the parent with ``wait4``;
* loop: ``RunRecord.meta['wall_s']`` as ``simulate --json`` prints it (the control loop: servo,
  gait, record sampling and the plant);
* step: the time inside ``Plant.step`` alone (bench.worker, the runner's loop line for line),
  with the controller's and the record's time beside it.

Every run uses the default kernel (C where it could be built; the worker reports which). For
the cases of ``PYTHON_CASES`` the worker also runs on the generated Python programs
(``--python``), interleaved with the C runs, for the C/Python ratio of the loop and the step.

Start-up is end to end minus loop, cold (``QUAD_BG_SIM_CACHE=''``: equations derived and code
generated in the process) and warm (the on-disk cache filled by a discarded first run).
quad3d also runs standing (constant reference, as test_spatial.py: ``simulate`` has no such
gait); its pace runs and tips the body over, quad3d_held walks.
"""

import sys
from typing import Any

from bench.common import (display, log, median, pinned, run_process, SIMULATE, spread)

CASES = (('leg', 'swing'), ('biped_single', 'walk'), ('biped', 'walk'), ('quad', 'trot'),
         ('quad', 'pace'), ('quad', 'bound'), ('quad', 'amble'), ('quad3d', 'stand'),
         ('quad3d', 'pace'), ('quad3d_held', 'trot'), ('quad3d_held', 'pace'),
         ('quad3d_held', 'bound'), ('quad3d_held', 'amble'))
# Tried once, their error kept (none today: quad3d's gaits run, and tip it over).
FAILING: tuple[tuple[str, str], ...] = ()
COLD_MODELS = ('leg', 'biped_single', 'biped', 'quad', 'quad3d', 'quad3d_held')
PROFILED = (('quad', 'trot'), ('quad3d', 'stand'))
# Also measured on the Python programs (bench.worker --python).
PYTHON_CASES = (('leg', 'swing'), ('quad', 'trot'), ('quad3d_held', 'trot'))
# The 3D target is taken on the 3D model that walks (docs/model.md section 9).
TARGETS = {('quad', 'trot'): 200.0, ('quad3d_held', 'trot'): 50.0}


def _e2e_command(model: str, gait: str, duration: float) -> list[str]:
    if gait == 'stand':
        return pinned([sys.executable, '-m', 'bench.worker', '--model', model, '--gait', gait,
                       '--duration', f'{duration:g}'])
    return pinned([str(SIMULATE), '--model', model, '--gait', gait, '--duration',
                   f'{duration:g}', '--json', '--quiet'])


def _worker_command(model: str, gait: str, duration: float, python: bool = False) -> list[str]:
    return pinned([sys.executable, '-m', 'bench.worker', '--model', model, '--gait', gait,
                   '--duration', f'{duration:g}'] + (['--python'] if python else []))


def _loop_seconds(result: dict) -> float:
    return float(result['wall_s'] if 'wall_s' in result else result['loop_s'])


def _e2e(model: str, gait: str, duration: float, env: dict | None = None) -> dict:
    cmd = _e2e_command(model, gait, duration)
    proc = run_process(cmd, env=env)
    out: dict[str, Any] = {'command': display(cmd, env), 'wall_s': proc.wall_s,
                           'max_rss_mb': proc.max_rss_mb, 'returncode': proc.returncode}
    if proc.returncode != 0:
        out['error'] = proc.error_line()
        return out
    result = proc.json()
    if result.get('error'):
        out['error'] = result['error']
    out['loop_s'] = _loop_seconds(result)
    out['startup_s'] = proc.wall_s - out['loop_s']
    return out


def _worker(model: str, gait: str, duration: float, env: dict | None = None,
            python: bool = False) -> dict:
    cmd = _worker_command(model, gait, duration, python)
    proc = run_process(cmd, env=env)
    if proc.returncode != 0:
        return {'command': display(cmd, env), 'error': proc.error_line()}
    result = proc.json()
    result['command'] = display(cmd, env)
    result['wall_s'] = proc.wall_s
    return result


def _summary(samples: list[dict], key: str) -> dict:
    values = [s[key] for s in samples if key in s and not s.get('error')]
    lo, hi = spread(values)
    return {'median': median(values), 'min': lo, 'max': hi, 'n': len(values)}


def _python_comparison(case: dict, runs: list[dict], duration: float) -> dict:
    """Summarise the Python programs' runs beside the C kernel's (worker against worker)."""
    good = [w for w in runs if not w.get('error')]
    out: dict[str, Any] = {
        'worker': runs, 'kernel': sorted({w['kernel'] for w in good if w.get('kernel')}),
        'loop_s': _summary(runs, 'loop_s'), 'step_s': _summary(runs, 'step_s'),
        'control_s': _summary(runs, 'control_s'), 'record_s': _summary(runs, 'record_s'),
        'errors': sorted({w['error'] for w in runs if w.get('error')})}
    for name, key, c_key in (('loop', 'loop_s', 'worker_loop_s'), ('step', 'step_s', 'step_s')):
        t, c = out[key]['median'], case[c_key]['median']
        out[f'rtf_{name}'] = duration / t if t == t and t > 0 else None
        # Python time / C time: how many times faster the default kernel runs.
        out[f'speedup_{name}'] = t / c if t == t and c == c and c > 0 else None
    return out


def run(quick: bool = False, repeats: int | None = None) -> dict:
    """Measure every case; return the raw samples and their medians."""
    duration = 2.0 if quick else 10.0
    repeats = repeats or (1 if quick else 3)
    cases = []
    warmed = set()
    for model, gait in CASES:
        log(f'offline: {model} {gait} ({repeats} x {duration:g} s)')
        if model not in warmed:
            _e2e(model, gait, duration)   # fills the code cache; not counted
            warmed.add(model)
        e2e, inner, python = [], [], []
        for _ in range(repeats):
            e2e.append(_e2e(model, gait, duration))
            inner.append(_worker(model, gait, duration))
            if (model, gait) in PYTHON_CASES:
                python.append(_worker(model, gait, duration, python=True))
        good = [w for w in inner if not w.get('error')]
        n_states = good[0]['n_states'] if good else None
        case = {
            'model': model, 'gait': gait, 'duration_s': duration, 'n_states': n_states,
            'e2e': e2e, 'worker': inner,
            'e2e_wall_s': _summary(e2e, 'wall_s'), 'loop_s': _summary(e2e, 'loop_s'),
            'startup_warm_s': _summary(e2e, 'startup_s'),
            'max_rss_mb': _summary(e2e, 'max_rss_mb'),
            'step_s': _summary(inner, 'step_s'), 'worker_loop_s': _summary(inner, 'loop_s'),
            'control_s': _summary(inner, 'control_s'), 'record_s': _summary(inner, 'record_s'),
            'kernel': sorted({w['kernel'] for w in good if w.get('kernel')}),
            'errors': sorted({s['error'] for s in e2e + inner if s.get('error')}),
        }
        if python:
            case['python'] = _python_comparison(case, python, duration)
        for name, key in (('rtf_e2e', 'e2e_wall_s'), ('rtf_loop', 'loop_s'),
                          ('rtf_step', 'step_s')):
            t = case[key]['median']
            case[name] = duration / t if t == t and t > 0 else None
        cases.append(case)

    failing = []
    for model, gait in FAILING:
        log(f'offline: {model} {gait} (expected to fail)')
        failing.append({'model': model, 'gait': gait, **_e2e(model, gait, 10.0)})

    # Start-up does not depend on the run's length: a 1 s run keeps the cold passes short.
    cold = []
    models = COLD_MODELS if not quick else ('quad',)
    default = dict(reversed(CASES))
    for model in models:
        log(f'offline: cold and warm start {model}')
        gait = default[model]
        cold_env = {'QUAD_BG_SIM_CACHE': ''}
        runs = [_e2e(model, gait, 1.0, env=cold_env) for _ in range(repeats)]
        warm_runs = [_e2e(model, gait, 1.0) for _ in range(repeats)]
        phases = [_worker(model, gait, 1.0, env=cold_env) for _ in range(repeats)]
        warm = [_worker(model, gait, 1.0) for _ in range(repeats)]
        cold.append({'model': model, 'gait': gait, 'e2e_cold': runs, 'e2e_warm': warm_runs,
                     'cold_worker': phases, 'warm_worker': warm,
                     'startup_cold_s': _summary(runs, 'startup_s'),
                     'startup_warm_s': _summary(warm_runs, 'startup_s'),
                     'import_s': _summary(warm, 'import_s'),
                     'setup_cold_s': _summary(phases, 'setup_s'),
                     'setup_warm_s': _summary(warm, 'setup_s')})

    profiles = []
    for model, gait in PROFILED:
        log(f'offline: profile {model} {gait}')
        cmd = pinned([sys.executable, '-m', 'bench.profiling', '--model', model, '--gait', gait,
                      '--duration', '1' if quick else '2'])
        proc = run_process(cmd)
        if proc.returncode == 0:
            profiles.append({'model': model, 'gait': gait, 'command': display(cmd),
                             **proc.json()})
        else:
            profiles.append({'model': model, 'gait': gait, 'command': display(cmd),
                             'error': proc.error_line()})
    return {'duration_s': duration, 'repeats': repeats, 'cases': cases, 'failing': failing,
            'cold': cold, 'profiles': profiles,
            'targets': [{'model': m, 'gait': g, 'rtf': r} for (m, g), r in TARGETS.items()]}
