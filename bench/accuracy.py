"""
Item 2, accuracy against a reference, and the speed ratio at equal accuracy.

The problem integrated is the plant as the real-time loop steps it: currents held over each
2 ms control period, contact updated after every physics step of size h. For each h the
reference is the same derived equations under scipy's ``solve_ivp`` (Radau IIA, rtol = atol =
1e-9) restarted at every physics step on the same grid (quad_bg_sim's ``radau`` method), so the
difference measures the integrator and nothing else: contact instants and input holds are the
same in both. The errors are the largest joint-angle difference over the run's control
instants and, for the walking models, the largest body-position (x, y) difference.

Equal accuracy: the cheapest of our (method, step) pairs whose joint error stays within
1e-4 rad, against Radau at the loosest tolerance (rtol = atol = tol) that stays within it on the
same grid, and on the 2 ms grid (Radau's cheapest: one restart per control period). Cost is the
time inside ``Plant.step`` (median of repeats); the ratio is Radau's over ours.

Every run goes through bench.worker (the runner's loop, and the trajectory file compared
here). Our Rosenbrock methods step on the model's C kernel (the default); the reference
methods are scipy's, calling the generated Python programs: the ratio compares the two as a
user runs them.
"""

import os
from pathlib import Path
import sys
import tempfile

import numpy as np

from bench.common import display, log, median, pinned, run_process

CASES = (('leg', 'swing'), ('quad', 'trot'))
METHODS = ('ros2', 'rodas3')
STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)
REFERENCE_TOL = 1e-9
TOLERANCES = (1e-2, 1e-3, 1e-4, 1e-6)
TARGET_RAD = 1e-4
TRANSIENT_S = 0.1
TARGET_RATIO = 5.0


def _command(model: str, gait: str, duration: float, step: float, method: str,
             tol: float | None, save: str | None, no_record: bool = True,
             overrides: dict[str, float] | None = None) -> list[str]:
    cmd = [sys.executable, '-m', 'bench.worker', '--model', model, '--gait', gait,
           '--duration', f'{duration:g}', '--step', f'{step:g}', '--method', method]
    if overrides:
        cmd += ['--set', *(f'{k}={v:g}' for k, v in overrides.items())]
    if tol is not None:
        cmd += ['--rtol', f'{tol:g}', '--atol', f'{tol:g}']
    if no_record:
        cmd.append('--no-record')
    if save:
        cmd += ['--save', save]
    return pinned(cmd)


class _Runner:
    def __init__(self, model: str, gait: str, duration: float, folder: Path,
                 overrides: dict[str, float] | None = None) -> None:
        self.model, self.gait, self.duration, self.folder = model, gait, duration, folder
        self.overrides = overrides
        self.count = 0

    def run(self, step: float, method: str, tol: float | None = None) -> dict:
        self.count += 1
        save = str(self.folder / f'run{self.count}.npz')
        cmd = _command(self.model, self.gait, self.duration, step, method, tol, save,
                       overrides=self.overrides)
        proc = run_process(cmd)
        shown = display(_command(self.model, self.gait, self.duration, step, method, tol, None,
                                 overrides=self.overrides))
        if proc.returncode != 0:
            return {'command': shown, 'error': proc.error_line()}
        out = proc.json()
        out['command'] = shown
        if out.get('error') is None:
            data = np.load(save)
            out['_traj'] = {k: data[k] for k in ('t', 'theta', 'body', 'stance')}
            out['_walking'] = bool(data['walking'])
        os.unlink(save)
        return out


def _errors(run: dict, ref: dict) -> dict:
    if run.get('error') or ref.get('error'):
        return {'theta_max_rad': None, 'body_max_m': None, 'theta_after_transient_rad': None}
    a, b = run['_traj'], ref['_traj']
    n = min(len(a['t']), len(b['t']))
    diff = np.abs(a['theta'][:n] - b['theta'][:n])
    out = {'theta_max_rad': float(diff.max()), 'body_max_m': None}
    # The largest error is in the start-up transient (the servo's first currents on a plant
    # at rest); after it the error is the integrator's on the smooth motion.
    later = a['t'][:n] >= TRANSIENT_S
    out['theta_after_transient_rad'] = float(diff[later].max()) if later.any() else None
    if run['_walking']:
        out['body_max_m'] = float(np.max(np.hypot(*(a['body'][:n, :2] - b['body'][:n, :2]).T)))
        # A contact switch one step earlier or later in one of the runs is an O(h) jump in the
        # difference: the error before the first such mismatch is the integrator's alone.
        mismatch = np.flatnonzero((a['stance'][:n] != b['stance'][:n]).any(axis=1))
        first = int(mismatch[0]) if mismatch.size else n
        out['first_contact_mismatch_s'] = float(a['t'][first]) if mismatch.size else None
        out['theta_before_mismatch_rad'] = (
            float(np.max(np.abs(a['theta'][:first] - b['theta'][:first]))) if first else 0.0)
    return out


def _public(run: dict) -> dict:
    return {k: v for k, v in run.items() if not k.startswith('_')}


def _timed(runner: _Runner, step: float, method: str, tol: float | None,
           repeats: int) -> dict:
    cmd = _command(runner.model, runner.gait, runner.duration, step, method, tol, None)
    samples = []
    for _ in range(repeats):
        proc = run_process(cmd)
        if proc.returncode == 0 and not proc.json().get('error'):
            samples.append(proc.json()['step_s'])
    return {'command': display(cmd), 'step_s': samples, 'median_step_s': median(samples)}


def _case(model: str, gait: str, duration: float, steps: tuple[float, ...],
          tolerances: tuple[float, ...], repeats: int, folder: Path) -> dict:
    runner = _Runner(model, gait, duration, folder)
    refs, rows = {}, []
    for h in steps:
        log(f'accuracy: {model} reference radau {REFERENCE_TOL:g} at h = {h * 1e3:g} ms')
        refs[h] = runner.run(h, 'radau', REFERENCE_TOL)
        for method in METHODS:
            r = runner.run(h, method)
            rows.append({'method': method, 'step': h, **_errors(r, refs[h]), **_public(r)})
    # Ours at equal accuracy: of every (method, step) that meets the target, the cheapest.
    meeting = [r for r in rows if r['theta_max_rad'] is not None
               and r['theta_max_rad'] <= TARGET_RAD and r.get('step_s')]
    best = min(meeting, key=lambda r: r['step_s'], default=None)

    sweeps = []
    grids = sorted({h for h in (best and best['step'], max(steps)) if h}, reverse=True)
    for h in grids:
        for tol in tolerances:
            log(f'accuracy: {model} radau tol {tol:g} at h = {h * 1e3:g} ms')
            r = runner.run(h, 'radau', tol)
            sweeps.append({'grid': h, 'tol': tol, **_errors(r, refs[h]), **_public(r)})

    def loosest(h: float) -> float | None:
        ok = [s['tol'] for s in sweeps if s['grid'] == h and s['theta_max_rad'] is not None
              and s['theta_max_rad'] <= TARGET_RAD]
        return max(ok) if ok else None

    equal = {}
    if best is not None:
        log(f'accuracy: {model} timing at equal accuracy')
        equal['ours'] = {'method': best['method'], 'step': best['step'],
                         **_timed(runner, best['step'], best['method'], None, repeats)}
        for label, h in (('radau_same_grid', best['step']), ('radau_2ms_grid', max(steps))):
            tol = loosest(h)
            if tol is not None:
                equal[label] = {'method': 'radau', 'step': h, 'tol': tol,
                                **_timed(runner, h, 'radau', tol, repeats)}
        base = equal['ours']['median_step_s']
        for label in ('radau_same_grid', 'radau_2ms_grid'):
            if label in equal and base > 0:
                equal[label]['ratio_vs_ours'] = equal[label]['median_step_s'] / base
    return {'model': model, 'gait': gait, 'duration_s': duration,
            'time_scales': _time_scales(model),
            'references': {f'{h:g}': _public(r) for h, r in refs.items()},
            'rows': rows, 'radau_sweep': sweeps,
            'ours_meeting_target': best and {'method': best['method'], 'step': best['step']},
            'equal_accuracy': equal}


def _time_scales(model_id: str) -> dict:
    """
    Time scales of the model that a fixed step has to resolve (from its parameter tables).

    The regularised friction of a stance foot (MODEL.md §8) makes the body's sliding relax
    with the time constant v_reg / (mu_f g): a step of that size or more is outside the
    methods' asymptotic regime.
    """
    from quad_bg_sim.models import build_model
    p = build_model(model_id).parameters
    out = {}
    if {'v_reg', 'mu_f', 'g'} <= set(p):
        out['friction_relaxation_s'] = p['v_reg'] / (p['mu_f'] * p['g'])
        out['v_reg'] = p['v_reg']
    return out


def _sensitivity(model: str, gait: str, duration: float, overrides: dict[str, float],
                 steps: tuple[float, ...], folder: Path) -> dict:
    """ros2's errors at ``steps`` with parameter ``overrides`` (reference on each grid)."""
    runner = _Runner(model, gait, duration, folder, overrides)
    rows = []
    for h in steps:
        log(f'accuracy: {model} with {overrides}, h = {h * 1e3:g} ms')
        ref = runner.run(h, 'radau', REFERENCE_TOL)
        r = runner.run(h, 'ros2')
        rows.append({'method': 'ros2', 'step': h, **_errors(r, ref), **_public(r),
                     'reference_command': ref.get('command')})
    return {'model': model, 'gait': gait, 'duration_s': duration, 'overrides': overrides,
            'rows': rows}


def run(quick: bool = False, repeats: int | None = None) -> dict:
    """Errors of ros2 and rodas3 at several steps; the speed ratio at equal accuracy."""
    repeats = repeats or (1 if quick else 3)
    out = []
    with tempfile.TemporaryDirectory(prefix='bench-accuracy-') as tmp:
        for model, gait in CASES:
            if quick:
                duration = 0.5 if model == 'leg' else 0.2
                steps, tols = (2e-3, 1e-3), (1e-2,)
            else:
                duration = 2.0
                steps, tols = STEPS, TOLERANCES
            out.append(_case(model, gait, duration, steps, tols, repeats, Path(tmp)))
        # The friction regularisation speed sets the quad's time scale (see the report).
        sens = _sensitivity('quad', 'trot', 0.2 if quick else 2.0, {'v_reg': 0.1},
                            (2e-3, 1e-3) if quick else (2e-3, 1e-3, 5e-4), Path(tmp))
    return {'reference_tol': REFERENCE_TOL, 'target_rad': TARGET_RAD, 'transient_s': TRANSIENT_S,
            'target_ratio': TARGET_RATIO, 'repeats': repeats, 'cases': out,
            'sensitivity': [sens]}
