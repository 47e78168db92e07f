"""
Item 3, against BondGraphTools: the same actuated leg, built, derived and simulated for 10 s.

BondGraphTools 0.4.6 (PyPI) lives in its own venv, bench/.venv-bgt/.venv (or
``$BENCH_BGT_VENV``),
which this suite creates: it simulates through scikits.odes 2.7.0 (SUNDIALS IDA), built against
Debian's libsundials-dev (installed with apt-get when missing and running as root), and needs
sympy <= 1.12. Every step of that set-up is recorded; a failing step is the result.

Both tools get the leg of MODEL.md sections 3-4 (bench/bgt_leg.py builds it there, element for
element) with the constant motor currents i1 = 1 A, i2 = 0.5 A from rest, and run in a pinned
process from start to exit. Ours is bench.worker with ``--currents``: model, derive (and, cold,
code generation), 10 s at 1 ms with ros2, sampled every 2 ms. The stiff thesis couplings
(1e8 / 1e7 N m s/rad) are run, and a soft pair (1e3 / 1e2) to show what the stiffness costs each
tool. Agreement: largest difference of the link velocities and the knee deflection at
BondGraphTools' 10 ms output samples.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile

import numpy as np

from bench.common import BENCH, display, log, median, pinned, run_json, run_process, spread

# The venv is bench/.venv-bgt/.venv: a directory named .venv is in .flake8's exclude list, so
# the lint test (which checks bench/) never walks into BondGraphTools' site-packages.
VENV = Path(os.environ.get('BENCH_BGT_VENV', str(BENCH / '.venv-bgt' / '.venv')))
PACKAGES = ('BondGraphTools==0.4.6', 'scikits.odes==2.7.0', 'sympy<=1.12')
APT_PACKAGE = 'libsundials-dev'
SCRIPT = BENCH / 'bgt_leg.py'
CURRENTS = (1.0, 0.5)
COUPLINGS = {'thesis': (1.0e8, 1.0e7), 'soft': (1.0e3, 1.0e2)}
TARGET_RATIO = 20.0


def _step(name: str, cmd: list[str], timeout: float = 1800.0) -> dict:
    log(f'bgt: {name}: {" ".join(cmd)}')
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return {'step': name, 'command': ' '.join(cmd), 'ok': False, 'error': str(exc)}
    tail = [ln for ln in (proc.stderr + proc.stdout).strip().splitlines()
            if ln.strip() and not ln.startswith('WARNING: Location')]
    return {'step': name, 'command': ' '.join(cmd), 'ok': proc.returncode == 0,
            'error': None if proc.returncode == 0 else '\n'.join(tail[-6:])}


def _python() -> Path:
    return VENV / 'bin' / 'python'


def _importable() -> dict:
    cmd = [str(_python()), '-c', 'import BondGraphTools, scikits.odes.dae; '
           'print(BondGraphTools.version)']
    return _step('import check', cmd, timeout=300)


def ensure_venv() -> list[dict]:
    """Create bench/.venv-bgt with BondGraphTools and its simulator; the steps taken."""
    steps = []
    if _python().exists() and _importable()['ok']:
        return [{'step': 'venv present', 'command': str(VENV), 'ok': True, 'error': None}]
    have_apt = subprocess.run(['dpkg', '-s', APT_PACKAGE], capture_output=True).returncode == 0
    if not have_apt:
        if shutil.which('apt-get') and os.geteuid() == 0:
            env_cmd = ['env', 'DEBIAN_FRONTEND=noninteractive']
            steps.append(_step('apt-get update', ['apt-get', 'update', '-qq']))
            steps.append(_step(f'apt-get install {APT_PACKAGE}',
                               env_cmd + ['apt-get', 'install', '-y', '-qq', APT_PACKAGE]))
        else:
            steps.append({'step': f'apt-get install {APT_PACKAGE}', 'command': '', 'ok': False,
                          'error': f'{APT_PACKAGE} is not installed and this is not root with'
                                   ' apt-get: scikits.odes cannot be built'})
    if not _python().exists():
        # From the base interpreter, not the project's venv: nothing of it leaks in.
        base = Path(sys.base_prefix) / 'bin' / 'python3'
        VENV.parent.mkdir(parents=True, exist_ok=True)
        steps.append(_step('venv', [str(base if base.exists() else sys.executable), '-m',
                                    'venv', str(VENV)]))
    steps.append(_step('pip install', [str(_python()), '-m', 'pip', 'install', '-q',
                                       *PACKAGES]))
    steps.append(_importable())
    return steps


def _bgt_run(b: tuple[float, float], duration: float) -> dict:
    cmd = pinned([str(_python()), str(SCRIPT), '--duration', f'{duration:g}',
                  '--i1', f'{CURRENTS[0]:g}', '--i2', f'{CURRENTS[1]:g}',
                  '--b1', f'{b[0]:g}', '--b2', f'{b[1]:g}'])
    return run_json(cmd)


def _ours_run(b: tuple[float, float], duration: float, cold: bool, save: str | None) -> dict:
    base = [sys.executable, '-m', 'bench.worker', '--model', 'leg', '--duration',
            f'{duration:g}', '--currents', *(f'{i:g}' for i in CURRENTS),
            '--set', f'K_m_leg_link1={b[0]:g}', f'K_m_leg_link2={b[1]:g}']
    env = {'QUAD_BG_SIM_CACHE': ''} if cold else None
    cmd = pinned(base + (['--save', save] if save else []))
    proc = run_process(cmd, env=env)
    out = {'command': display(pinned(base), env), 'wall_s': proc.wall_s,
           'max_rss_mb': proc.max_rss_mb}
    if proc.returncode != 0:
        out['error'] = proc.error_line()
        return out
    out.update(proc.json())
    return out


def _agreement(bgt: dict, ours_npz: str) -> dict:
    series = bgt.get('series')
    if not series or not os.path.exists(ours_npz):
        return {}
    data = np.load(ours_npz)
    t = np.asarray(series['t'])
    omega = data['omega']
    theta = data['theta']
    ours = {'omega1': np.interp(t, data['t'], omega[:, 0]),
            'omega2': np.interp(t, data['t'], omega[:, 1]),
            'knee_q': np.interp(t, data['t'], theta[:, 0] - theta[:, 1])}
    out = {}
    for key, values in ours.items():
        ref = np.asarray(series[key])
        out[f'{key}_max_abs_diff'] = float(np.max(np.abs(values - ref)))
        out[f'{key}_scale'] = float(np.max(np.abs(ref)))
        out[f'{key}_final'] = {'ours': float(values[-1]), 'bgt': float(ref[-1])}
    return out


def _stats(runs: list[dict], key: str) -> dict:
    values = [r[key] for r in runs if not r.get('error') and key in r]
    lo, hi = spread(values)
    return {'median': median(values), 'min': lo, 'max': hi, 'n': len(values)}


def run(quick: bool = False, repeats: int | None = None) -> dict:
    """Set up BondGraphTools, run both tools on the leg, and compare."""
    repeats = repeats or (1 if quick else 3)
    duration = 10.0
    setup = ensure_venv()
    usable = setup[-1]['ok']
    result = {'setup': setup, 'usable': usable, 'currents_A': CURRENTS, 'duration_s': duration,
              'repeats': repeats, 'target_ratio': TARGET_RATIO, 'couplings': {}}
    couplings = COUPLINGS if not quick else {'thesis': COUPLINGS['thesis']}
    with tempfile.TemporaryDirectory(prefix='bench-bgt-') as tmp:
        for label, b in couplings.items():
            log(f'bgt: {label} couplings {b[0]:g} / {b[1]:g}')
            save = str(Path(tmp) / f'{label}.npz')
            entry = {'b': b, 'ours_warm': [], 'ours_cold': [], 'bgt': []}
            _ours_run(b, duration, cold=False, save=save)   # fills the cache, keeps the data
            for _ in range(repeats):
                entry['ours_warm'].append(_ours_run(b, duration, cold=False, save=None))
                entry['ours_cold'].append(_ours_run(b, duration, cold=True, save=None))
                if usable:
                    entry['bgt'].append(_bgt_run(b, duration))
            for key in ('ours_warm', 'ours_cold', 'bgt'):
                entry[f'{key}_wall_s'] = _stats(entry[key], 'wall_s')
            for key in ('import_s', 'build_s', 'derive_s', 'simulate_s'):
                entry[f'bgt_{key}'] = _stats(entry['bgt'], key)
            for key in ('import_s', 'setup_s', 'loop_s'):
                entry[f'ours_{key}'] = _stats(entry['ours_warm'], key)
                entry[f'ours_cold_{key}'] = _stats(entry['ours_cold'], key)
            good_bgt = [r for r in entry['bgt'] if not r.get('error')]
            entry['bgt_errors'] = sorted({r['error'] for r in entry['bgt'] if r.get('error')})
            if good_bgt:
                entry['agreement'] = _agreement(good_bgt[0], save)
                entry['bgt_n_states'] = good_bgt[0].get('n_states')
                bgt_wall = entry['bgt_wall_s']['median']
                entry['ratio_warm'] = bgt_wall / entry['ours_warm_wall_s']['median']
                entry['ratio_cold'] = bgt_wall / entry['ours_cold_wall_s']['median']
            for r in entry['bgt']:
                r.pop('series', None)
            result['couplings'][label] = entry
    return result
