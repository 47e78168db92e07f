"""
The tables of docs/benchmarks.md from bench/results/*.json, through one template.

bench/report.md holds the generated blocks, each between ``<!-- bench:NAME -->`` and
``<!-- /bench:NAME -->``; the function registered for NAME (``@block``) renders the block's
``$fields`` (table rows, short lines) from the results. ``write_report`` puts every block
between the same markers in docs/benchmarks.md and leaves the rest of that file, the prose a
person writes, as it is. Nothing here measures and nothing here argues: the reasoning about the
figures lives in docs/benchmarks.md.
"""

import math
from pathlib import Path
import re
from string import Template
from typing import Any, Callable

from bench.common import BENCH, DOC, load_results, results_dir, ROOT

TEMPLATE = BENCH / 'report.md'
SUITES = ('offline', 'accuracy', 'bgt', 'realtime', 'sim_profile', 'growth', 'soak',
          'sweep')
BLOCK = re.compile(r'<!-- bench:(?P<name>[\w.]+) -->\n(?P<body>.*?)<!-- /bench:(?P=name) -->',
                   re.S)
Results = dict[str, dict | None]
BLOCKS: dict[str, Callable[[Results], dict[str, Any]]] = {}


def block(name: str) -> Callable:
    """Register the function that renders the fields of the template's block ``name``."""
    def register(fn: Callable[[Results], dict[str, Any]]) -> Callable:
        BLOCKS[name] = fn
        return fn
    return register


def _f(value: Any, digits: int = 3) -> str:
    """Format a number with ``digits`` significant digits; a dash for a missing value."""
    if value is None:
        return '–'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, int):
        return str(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if v != v:
        return '–'
    if v == 0:
        return '0'
    if v.is_integer() and abs(v) < 1e6:
        return str(int(v))
    if abs(v) >= 10 ** digits or abs(v) < 1e-3:
        return f'{v:.{max(digits - 1, 1)}e}'
    return f'{v:.{digits}g}'


def _med(entry: dict, key: str) -> float | None:
    """Return the median of a summary ``entry[key]`` (None when absent)."""
    return (entry.get(key) or {}).get('median')


def _num(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        else None


def _pct(value: float | None) -> str:
    return '–' if value is None else f'{100 * value:.0f} %'


def _share(part: float | None, total: float | None) -> str:
    return _pct(part / total) if part is not None and total else '–'


def _ratio(a: Any, b: Any) -> str:
    p, q = _num(a), _num(b)
    return f'{_f(p / q)}×' if p and q else '–'


def _div(a: float, b: float | None) -> float | None:
    return a / b if b else None


def _us(seconds: float | None) -> str:
    return _f(None if seconds is None else seconds * 1e6)


def _cell(value: Any) -> str:
    """Format a figure; a failure (its error line) as a short note."""
    return f'failed: {value.split(":")[0]}' if isinstance(value, str) else _f(value)


def _rows(rows: list[list[Any]]) -> str:
    """Return the body of a Markdown table (its header is in the template)."""
    return '\n'.join('| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows)


def _table(header: list[str], rows: list[list[Any]]) -> str:
    """Return a whole Markdown table (one of those repeated per case)."""
    return '\n'.join(['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header),
                      _rows(rows)])


def _triple(d: dict | None) -> str:
    d = d or {}
    return ' / '.join(_f(d.get(k)) for k in ('p50', 'p99', 'max'))


def _verdict(measured: float | None, target: float, higher_is_better: bool = True) -> str:
    if measured is None or measured != measured:
        return 'not measured'
    if higher_is_better:
        return (f'met ({_f(measured / target)}× the target)' if measured >= target
                else f'missed: {_f(target / measured)}× short')
    return 'met' if measured <= target else f'missed: {_f(measured / target)}× over'


def _run(res: dict) -> str:
    """Return the line saying when, how and where a suite ran."""
    m = res.get('machine', {})
    mode = ' (--quick: indicative only)' if res.get('quick') else ''
    load = res.get('load_average_end') or []
    load_s = f', load average at the end {load[0]:.2f}' if load else ''
    return (f'*Run {res.get("date", "?")} with `{res.get("command", "?")}`{mode}, '
            f'{_f(res.get("elapsed_s"))} s; git {m.get("git", "?")}, {m.get("cpu", "?")}, '
            f'{m.get("cores", "?")} cores, Python {m.get("python", "?")}{load_s}.*')


def _case(r: Results, model: str, gait: str) -> dict:
    return next((c for c in (r['offline'] or {}).get('cases', [])
                 if (c['model'], c['gait']) == (model, gait)), {})


def _period(case: dict) -> float:
    """Return the control period [s] of a case's worker runs (2 ms unless they say)."""
    return next((float(w['control_period_s']) for w in case.get('worker') or []
                 if w.get('control_period_s')), 2e-3)


def _per_period(case: dict, entry: dict, key: str) -> float | None:
    """Return the median of ``entry[key]`` [s per run] per control period, in µs."""
    t = _med(entry, key)
    if t is None or t != t or not case.get('duration_s'):
        return None
    return t / (case['duration_s'] / _period(case)) * 1e6


def _profile(r: Results, model: str, gait: str) -> dict:
    return next((p for p in r['offline'].get('profiles', [])
                 if (p['model'], p['gait']) == (model, gait) and not p.get('error')), {})


def _orders(errors: list[float]) -> str:
    """Observed orders of convergence of errors at halved steps."""
    return ', '.join(f'{math.log2(a / b):.1f}' for a, b in zip(errors, errors[1:]) if a and b)


# -- targets ---------------------------------------------------------------------------------
@block('targets')
def _targets(r: Results) -> dict:
    rows = []
    for model, gait, target in (('quad', 'trot', 200.0), ('quad3d_held', 'trot', 50.0)):
        c = _case(r, model, gait)
        kernel = ', '.join(c.get('kernel') or [])
        rows.append([f'{model} {gait} RTF ≥ {target:g} (one core)',
                     f'loop {_f(c.get("rtf_loop"))}, step only {_f(c.get("rtf_step"))}'
                     + (f' ({kernel} kernel)' if kernel else '')
                     + (f'; error: {c["errors"][0][:100]}' if c.get('errors') else ''),
                     _verdict(c.get('rtf_loop'), target)])
    ratio = ((r['bgt'] or {}).get('couplings', {}).get('thesis') or {}).get('ratio_warm')
    rows.append(['≥ 20× faster end to end than BondGraphTools (leg, thesis couplings)',
                 f'{_f(ratio)}×' if ratio else 'not measured', _verdict(ratio, 20.0)])
    for c in (r['accuracy'] or {}).get('cases', []):
        eq = c.get('equal_accuracy', {})
        same = (eq.get('radau_same_grid') or {}).get('ratio_vs_ours')
        coarse = (eq.get('radau_2ms_grid') or {}).get('ratio_vs_ours')
        ours = eq.get('ours')
        rows.append([f'≥ 5× faster than Radau at equal accuracy ({c["model"]})',
                     f'{_f(same)}× on the same grid, {_f(coarse)}× against Radau on the 2 ms '
                     f'grid (ours: {ours["method"]} at {_f(ours["step"] * 1e3)} ms)'
                     if ours else 'none of our steps met 1e-4 rad',
                     _verdict(same, 5.0) if same else 'not met'])
    for x in _ok_runs(r):
        if x['rate_hz'] != 500.0:
            continue
        label = ('recorder' if x['recorder'] else 'no recorder') \
            + (', CPU hog' if x['hog'] else '') \
            + (f', {x["publication_mode"].lower()} publication' if x.get('publication_mode')
               else '')
        dev = x.get('rtf_deviation')
        p99 = (x.get('period_error_ms') or {}).get('p99')
        c99 = (x.get('command_to_state_ms') or {}).get('p99')
        rows += [[f'500 Hz ({label}): real time within 0.5 %', _f(dev and 100 * dev) + ' %',
                  _verdict(dev, 0.005, False)],
                 [f'500 Hz ({label}): p99 period error < 1 ms', f'{_f(p99)} ms',
                  _verdict(p99, 1.0, False)],
                 [f'500 Hz ({label}): p99 command→state < 3 ms', f'{_f(c99)} ms',
                  _verdict(c99, 3.0, False)]]
        if x['recorder']:
            lost, miss = _drops(x)
            rows.append([f'500 Hz ({label}): zero recorder drops', f'{lost} lost, {miss} missing',
                         'met' if (lost or 0) + miss == 0 else 'missed'])
    return {'table': _rows(rows)}


# -- 1. offline ------------------------------------------------------------------------------
@block('offline')
def _offline(r: Results) -> dict:
    cases = r['offline']['cases']
    rows = [[c['model'], c['gait'], _f(c['n_states']), ', '.join(c.get('kernel') or []) or '–',
             _f(c['rtf_e2e']),
             f'{_f(c["rtf_loop"])} [{_f(c["duration_s"] / c["loop_s"]["max"])}–'
             f'{_f(c["duration_s"] / c["loop_s"]["min"])}]' if c['loop_s']['n'] else '–',
             _f(c['rtf_step']), _f(_med(c, 'startup_warm_s')), _f(_med(c, 'max_rss_mb')),
             '; '.join(c['errors'])] for c in cases]
    return {'table': _rows(rows),
            'commands': '\n'.join([c['e2e'][0]['command'] for c in cases if c['e2e']]
                                  + [c['worker'][0]['command'] for c in cases[:1]
                                     if c['worker']])}


@block('offline.kernels')
def _kernels(r: Results) -> dict:
    rows, command = [], '–'
    for c in r['offline']['cases']:
        if py := c.get('python'):
            command = command if rows else (py.get('worker') or [{}])[0].get('command', '–')
            c_loop = _med(c, 'worker_loop_s')
            rows.append([c['model'], c['gait'], _f(c['n_states']),
                         _f(c['duration_s'] / c_loop if c_loop else None), _f(py.get('rtf_loop')),
                         f'**{_f(py.get("speedup_loop"))}×**', _f(c['rtf_step']),
                         _f(py.get('rtf_step')), f'**{_f(py.get("speedup_step"))}×**',
                         '; '.join(py.get('errors') or [])])
    return {'command': command, 'table': _rows(rows)}


@block('offline.loop')
def _loop(r: Results) -> dict:
    rows = []
    for c in r['offline']['cases']:
        kernel = 'c' if c.get('kernel') == ['c'] else ', '.join(c.get('kernel') or ['–'])
        for name, e, key in [(kernel, c, 'worker_loop_s')] + (
                [('python', c['python'], 'loop_s')] if c.get('python') else []):
            loop = _per_period(c, e, key)
            parts = [_per_period(c, e, k) for k in ('step_s', 'control_s', 'record_s')]
            if loop is not None and None not in parts:
                rows.append([f'{c["model"]} {c["gait"]}', name, _f(loop)]
                            + [f'{_f(v)} ({100 * v / loop:.0f} %)'
                               for v in parts + [loop - sum(parts)]])
    return {'period_ms': _f(_period(r['offline']['cases'][0]) * 1e3), 'table': _rows(rows)}


@block('offline.startup')
def _startup(r: Results) -> dict:
    cold = r['offline'].get('cold', [])
    keys = ('startup_cold_s', 'startup_warm_s', 'import_s', 'setup_cold_s', 'setup_warm_s')
    return {'table': _rows([[c['model']] + [_f(_med(c, k)) for k in keys] for c in cold]),
            'command': ((cold or [{}])[0].get('e2e_cold') or [{}])[0].get('command', '–'),
            'derive_times': ', '.join(f'{m["model"]} {_f(m["derive_s"])} s'
                                      for m in (r['growth'] or {}).get('models', [])
                                      if m.get('derive_s') is not None) or 'not measured'}


# Rows of the profile table: label, part key (a row shows when its part was seen).
_PROFILE_ROWS = (
    ('Plant.step', 'plant_step'),
    ('  integrator step (FixedStepSolver.step)', 'solver_step'),
    ('    the C step (BoundKernel.rosenbrock: one ctypes call)', 'native_rosenbrock'),
    ('    generated rhs (Python)', 'rhs'),
    ('    Jacobian (codegen.jac: values, dense scatter; Python)', 'jac_scatter'),
    ('      generated Jacobian values', 'jac_values'),
    ('  group powers after each step', 'group_powers_in_step'),
    ('  contact update', 'contact_update'),
    ('group powers, every caller (BoundKernel.group_powers)', 'native_group_powers'),
    ('group powers, every caller (Derived.powers; Python)', 'powers'),
    ('generated bonds, every e and f (Python)', 'bonds'),
    ('record sampling (RunRecord.sample)', 'record_sample'),
    ('  power-balance residual', 'power_balance_residual'),
    ('  traction (bond values)', 'traction'),
    ('controller (gait schedule, then servo)', 'controller'),
    ('  gait reference', 'gait_reference'),
    ('  servo currents', 'servo_currents'),
)

# Rows of the per-call table: label, Python key, C key(s) (None: no C figure).
_PRIMITIVE_ROWS = (
    ('rhs (C: NativeKernel.rhs, its argument conversion included)', 'rhs_us', ('rhs_us',)),
    ('Jacobian, dense (C: NativeKernel.jac, the same)', 'jac_us', ('jac_us',)),
    ('all bonds (C: NativeKernel, fresh arrays / BoundKernel, what a plant calls)',
     'bonds_us', ('bonds_us', 'bound_bonds_us')),
    ('group powers (Derived.powers / BoundKernel.group_powers)', 'powers_us',
     ('group_powers_us',)),
    ('stored energy', 'energy_us', ('energy_us',)),
    ('LU factorisation (LAPACK getrf; C: inside the step)', 'getrf_us', None),
    ('LU solve (LAPACK getrs; C: inside the step)', 'getrs_us', None),
    ('whole ros2 step (RosenbrockSolver: Python programs / C kernel)', 'solver_step_us',
     ('solver_step_us',)),
    ('whole `Plant.step` (one physics step)', 'plant_step_us', ('plant_step_us',)),
)


def _primitives(prim: dict) -> str:
    py, c = prim.get('python') or {}, prim.get('c')
    rows = []
    for label, py_key, c_keys in _PRIMITIVE_ROWS:
        cv = [(c or {}).get(k) for k in c_keys or ()]
        rows.append([label, _cell(py.get(py_key)),
                     ' / '.join(_cell(v) for v in cv) if c_keys else '–',
                     _ratio(py.get(py_key), cv[-1]) if c_keys else '–'])
    n = prim['n_states']
    errors = sorted({v for k in (py, c or {}) for v in k.values()
                     if isinstance(v, str) and ':' in v})
    return (f'Per call, unprofiled ({n} states, {prim["n_bonds"]} bonds, '
            f'{prim["jacobian_nonzeros"]} Jacobian non-zeros of {n ** 2}; best of 5 timeit '
            'runs, the steps best of 5 batches of 100 from the initial state, motors off)'
            + ('' if c else '; no C kernel was built') + ':\n\n'
            + _table(['primitive', 'Python [µs]', 'C [µs]', 'Python / C'], rows)
            + ''.join(f'\n\nFailed: `{e[:200]}`' for e in errors))


@block('offline.profile')
def _profiles(r: Results) -> dict:
    out = []
    for p in r['offline'].get('profiles', []):
        if p.get('error'):
            out.append(f'{p["model"]} {p["gait"]}: profile failed: `{p["error"]}`')
            continue
        run, parts, loop = p['run'], p['parts'], p['loop_total_s']
        out.append(f'**{p["model"]} {p["gait"]}** — `{p["command"]}` (cProfile of the loop '
                   f'over {_f(run["duration_s"])} s on the {run.get("kernel", "python")} '
                   'kernel).' + (f' The run failed at {_f(run.get("simulated_s"))} s: '
                                 f'`{run["error"]}`; the shares are of the part it ran.'
                                 if run.get('error') else ''))
        out.append(_table(['part of the loop', 'share of loop time', 'calls'], [
            [name, _share(parts[key].get('cumulative_s'), loop), _f(parts[key].get('calls'))]
            for name, key in _PROFILE_ROWS if key in parts]))
        if p.get('primitives'):
            out.append(_primitives(p['primitives']))
        if p.get('top'):
            out.append(_table(['function (own time)', 'calls', 'own [s]', 'share'], [
                [f'`{e["function"]}`', e['calls'], _f(e['own_s']), _pct(e['own_share'])]
                for e in p['top'][:8]]))
    return {'profiles': '\n\n'.join(out)}


@block('offline.budget')
def _budget(r: Results) -> dict:
    quad = _case(r, 'quad', 'trot')
    profile = _profile(r, 'quad', 'trot')
    prim = profile.get('primitives') or {}
    c = prim.get('c') or {}
    period = _period(quad)
    loop, step, control, record = (_per_period(quad, quad, k) for k in (
        'worker_loop_s', 'step_s', 'control_s', 'record_s'))
    solver, powers, plant, *calls = (_num(c.get(k)) for k in (
        'solver_step_us', 'group_powers_us', 'plant_step_us', 'energy_us', 'group_powers_us',
        'bound_bonds_us'))
    n_sub = int(round(period / 1e-3))
    kernel = n_sub * (solver + powers) if None not in (solver, powers) else None
    servo, gait = (profile.get('parts', {}).get(k, {}).get('cumulative_s')
                   for k in ('servo_currents', 'gait_reference'))
    n = prim.get('n_states')
    rows = [
        ['control period [ms]', _f(period * 1e3)],
        ['loop, unprofiled [µs] (RTF)', f'{_f(loop)} ({_f(_div(period * 1e6, loop))})'],
        ['allowed by RTF 200 [µs]', _f(period * 1e6 / 200.0)],
        ['one `Plant.step` [µs]: the C step / group powers / its own Python',
         f'{_f(plant)}: {_f(solver)} / {_f(powers)} / '
         f'{_f(plant - solver - powers if kernel is not None and plant else None)}'],
        [f'{n_sub} C steps and group powers alone [µs] (RTF)',
         f'{_f(kernel)} ({_f(_div(period * 1e6, kernel))})'],
        ['controller [µs] (profile: servo / gait schedule)',
         f'{_f(control)} ({_f(100 * servo / (servo + gait), 2)} % / '
         f'{_f(100 * gait / (servo + gait), 2)} %)' if servo and gait else _f(control)],
        ['record sampling [µs] (its three kernel calls: stored energy, residual, traction)',
         f'{_f(record)} ({_f(sum(calls)) if None not in calls else "–"})'],
        ['`Plant.step` in the loop [µs]', _f(step)],
        ['Jacobian non-zeros (of n²); dense LU multiply-adds n³/3',
         f'{prim.get("jacobian_nonzeros", "–")} (of {n ** 2}); {_f(n ** 3 / 3)}' if n else '–']]
    return {'table': _rows(rows)}


# -- 2. accuracy -----------------------------------------------------------------------------
def _accuracy_case(res: dict, c: dict) -> list[str]:
    walking = any(x.get('body_max_m') is not None for x in c['rows'])
    extra = ('body_max_m', 'first_contact_mismatch_s', 'theta_before_mismatch_rad')
    header = ['method', 'h [ms]', 'max joint error [rad]',
              f'after {_f(res.get("transient_s", 0.1))} s [rad]'] + (
        ['max body error [m]', 'first contact mismatch [s]', 'joint error before it [rad]']
        if walking else []) + ['step time [s]']
    rows = [[x['method'], _f(x['step'] * 1e3), _f(x['theta_max_rad']),
             _f(x.get('theta_after_transient_rad'))]
            + ([_f(x.get(k)) for k in extra] if walking else []) + [_f(x.get('step_s'))]
            for x in c['rows']]
    orders = '; '.join(
        f'{m} {_orders([x["theta_max_rad"] for x in c["rows"] if x["method"] == m])}'
        for m in dict.fromkeys(x['method'] for x in c['rows']))
    tau = (c.get('time_scales') or {}).get('friction_relaxation_s')
    ref = next(iter(c['references'].values()), {})
    out = [f'### {c["model"]} {c["gait"]}, {_f(c["duration_s"])} s', _table(header, rows),
           'Observed orders of the max joint error, h halved from '
           f'{_f(c["rows"][0]["step"] * 1e3)} ms: {orders}.' + (
               f' Friction relaxation time v_reg / (μ_f g) = {_f(tau * 1e3)} ms (v_reg = '
               f'{_f(c["time_scales"].get("v_reg"))} m/s).' if tau else ''),
           f'Reference, e.g. `{ref.get("command", "")}`; ours, e.g. '
           f'`{c["rows"][0].get("command", "")}`.']
    if c['radau_sweep']:
        out += ['Radau at looser tolerances (rtol = atol = tol), against the reference on the '
                'same grid:',
                _table(['grid h [ms]', 'tol', 'max joint error [rad]', 'step time [s]'],
                       [[_f(s['grid'] * 1e3), _f(s['tol']), _f(s['theta_max_rad']),
                         _f(s.get('step_s'))] for s in c['radau_sweep']])]
    eq = c.get('equal_accuracy') or {}
    if not eq:
        return out + [f'**Equal accuracy:** none of our methods and steps meets '
                      f'{_f(res["target_rad"])} rad over this run.']
    rows = [[f'{name}: {e.get("method")}', _f(e['step'] * 1e3), _f(e.get('tol')),
             _f(e['median_step_s']), _f(e.get('ratio_vs_ours')), f'`{e["command"]}`']
            for key, name in (('ours', 'ours'), ('radau_same_grid', 'Radau, same grid'),
                              ('radau_2ms_grid', 'Radau, 2 ms grid')) if (e := eq.get(key))]
    return out + [f'**Equal accuracy** (max joint error ≤ {_f(res["target_rad"])} rad; median '
                  f'of {res["repeats"]}):',
                  _table(['method', 'h [ms]', 'tol', 'step time [s]', 'Radau time / ours',
                          'command'], rows)]


@block('accuracy')
def _accuracy(r: Results) -> dict:
    res = r['accuracy']
    out = [t for c in res['cases'] for t in _accuracy_case(res, c)]
    for s in res.get('sensitivity', []):
        change = ', '.join(f'{k} = {_f(v)}' for k, v in s['overrides'].items())
        out += [f'### {s["model"]} {s["gait"]} with {change}, {_f(s["duration_s"])} s',
                _table(['method', 'h [ms]', 'max joint error [rad]', 'max body error [m]',
                        'command'],
                       [[x['method'], _f(x['step'] * 1e3), _f(x['theta_max_rad']),
                         _f(x.get('body_max_m')), f'`{x.get("command", "")}`']
                        for x in s['rows']]),
                'Observed orders of the max joint error: '
                + _orders([x['theta_max_rad'] for x in s['rows']]) + '.']
    return {'cases': '\n\n'.join(out)}


# -- 3. BondGraphTools -----------------------------------------------------------------------
@block('bgt')
def _bgt(r: Results) -> dict:
    res = r['bgt']
    out = [f'Set-up failed: {s["step"]} (`{s["command"]}`):\n\n```\n{s["error"]}\n```'
           for s in res.get('setup', []) if not s['ok']]
    for label, e in res.get('couplings', {}).items():
        out.append(f'### {label} coupling damping: {_f(e["b"][0])} / {_f(e["b"][1])} N m s/rad')
        rows = [['ours, warm cache'] + [_f(_med(e, f'ours_{k}')) for k in (
                    'warm_wall_s', 'import_s', 'setup_s')] + ['', _f(_med(e, 'ours_loop_s'))],
                ['ours, cold'] + [_f(_med(e, f'ours_cold_{k}')) for k in (
                    'wall_s', 'import_s', 'setup_s')] + ['', _f(_med(e, 'ours_cold_loop_s'))],
                ['BondGraphTools'] + [_f(_med(e, f'bgt_{k}')) for k in (
                    'wall_s', 'import_s', 'build_s', 'derive_s', 'simulate_s')]]
        out.append(_table(['tool', 'end to end [s]', 'import [s]',
                           'build (ours: + derive, code) [s]', 'derive [s]',
                           'simulate 10 s [s]'], rows))
        if e.get('bgt_errors'):
            out.append('BondGraphTools failed: ' + '; '.join(f'`{x}`' for x in e['bgt_errors']))
        if e.get('ratio_warm'):
            out.append(f'BondGraphTools / ours, end to end: **{_f(e["ratio_warm"])}×** warm, '
                       f'{_f(e["ratio_cold"])}× cold (target {_f(res["target_ratio"])}×: '
                       f'{_verdict(e["ratio_warm"], res["target_ratio"])}).')
        if ag := e.get('agreement'):
            out.append(
                'Agreement at BondGraphTools’ samples: link velocities within '
                f'{_f(ag["omega1_max_abs_diff"])} and {_f(ag["omega2_max_abs_diff"])} rad/s '
                f'(of {_f(ag["omega1_scale"])} and {_f(ag["omega2_scale"])}), knee deflection '
                f'within {_f(ag["knee_q_max_abs_diff"])} rad (of {_f(ag["knee_q_scale"])}); '
                f'BondGraphTools reduces the leg to {_f(e.get("bgt_n_states"))} states.')
        cmds = [(e[k] or [{}])[0].get('command') for k in ('ours_warm', 'ours_cold', 'bgt')]
        out.append('```\n' + '\n'.join(c for c in cmds if c) + '\n```')
    return {'i1': _f(res['currents_A'][0]), 'i2': _f(res['currents_A'][1]),
            'couplings': '\n\n'.join(out)}


# -- 4. real time ----------------------------------------------------------------------------
def _ok_runs(r: Results) -> list[dict]:
    return [x for x in (r['realtime'] or {}).get('runs', []) if not x.get('error')]


def _drops(x: dict) -> tuple[Any, int]:
    """Return (what the recorder reports lost, the most states a topic's bag lacks)."""
    return x.get('recorder_lost'), max((x.get('recorder_missing_by_topic') or {}).values(),
                                       default=0)


@block('realtime')
def _realtime(r: Results) -> dict:
    res, rows = r['realtime'], []
    for x in res.get('runs', []):
        head = [_f(x['rate_hz']), _f(x['recorder']), _f(x['hog']),
                'async' if x.get('publication_mode') == 'ASYNCHRONOUS' else 'sync']
        if x.get('error'):
            rows.append(head + [f'error: {x["error"][:120]}'] + [''] * 9)
            continue
        dev = x.get('rtf_deviation')
        rows.append(head + [
            _f(x['achieved_rtf'], 4), f'{100 * dev:.2f} %' if dev is not None else '–',
            _triple(x['period_error_ms']), _triple(x['command_to_state_ms']),
            _triple(x['round_trip_ms']),
            ' / '.join(f'{k} {v:g}' for k, v in x.get('cpu_percent', {}).items()),
            _f(x.get('overruns')), _f(x.get('late_commands')),
            '{} lost, {} missing'.format(*_drops(x)) if x['recorder'] else '',
            _f((x.get('load_average_start') or [None])[0], 2)])
    publication = [[(x.get('publication_mode') or 'sync').lower(), _f(x['achieved_rtf'], 4),
                    _f((x.get('tick_ms') or {}).get('p50')), _f(x['period_error_ms'].get('p99')),
                    _f((x.get('command_to_state_ms') or {}).get('p99')),
                    _f((x.get('cpu_percent') or {}).get('sim')), _f(x.get('recorder_lost'))]
                   for x in _ok_runs(r)
                   if x['rate_hz'] == 500.0 and x['recorder'] and not x['hog']]
    missing = res.get('missing')
    return {
        'not_installed': f'Not installed: {", ".join(missing)} (those configurations are left '
                         'out).' if missing else '',
        'table': _rows(rows),
        'ticks': ', '.join(f'{_f((x.get("tick_ms") or {}).get("p50"))} ms at '
                           f'{_f(x["rate_hz"])} Hz'
                           for x in _ok_runs(r) if not x['recorder'] and not x['hog']) or '–',
        'publication_table': _rows(publication),
        'commands': '\n'.join(((res.get('runs') or [{}])[-1]).get('commands', {}).values())}


@block('sim_profile')
def _sim_profile(r: Results) -> dict:
    p = r['sim_profile']
    return {'heading': f'**Profile of the simulator’s tick** (`{p["command"]}`, {p["date"]}: '
                       'py-spy with native frames on `sim` during a 500 Hz run with the '
                       f'recorder, RTF {_f((p.get("run") or {}).get("achieved_rtf"), 3)} under '
                       f'the profiler; shares of the physics thread’s {p["tick_samples"]} tick '
                       'samples, inclusive):',
            'table': _rows([[k, _pct(v)] for k, v in p.get('tick_shares', {}).items()]),
            'thread_samples': ', '.join(f'{k} {v}'
                                        for k, v in p.get('thread_samples', {}).items())}


# -- 5. growth -------------------------------------------------------------------------------
_EXPONENTS = {'derive_s': 'derive', 'generate_s': 'generate', 'c_build_s': 'C build',
              'step_s': 'step (Python)', 'c_step_s': 'step (C)', 'bonds_s': 'bonds (Python)',
              'c_bonds_s': 'bonds (C)'}


@block('growth')
def _growth(r: Results) -> dict:
    res, rows = r['growth'], []
    for m in res.get('models', []) + res.get('chain', []):
        name = m.get('model') or f'chain {m["links"]}'
        if m.get('error'):
            rows.append([name, f'error: {m["error"]}'] + [''] * 11)
            continue
        c_step, c_bonds = m.get('c_step_s'), m.get('c_bonds_s')
        rows.append([name, m['n_states'], m['n_bonds'], m['jacobian_nonzeros'],
                     _f(m['derive_s']), _f(m['generate_s']), _f(m.get('c_build_s')),
                     _us(m['step_s']), _us(c_step), _us(m['bonds_s']), _us(c_bonds),
                     _f(1000 * (m['step_s'] + m['bonds_s'])),
                     _f(None if None in (c_step, c_bonds) else 1000 * (c_step + c_bonds))])
    ex, ex8 = res.get('exponents', {}), res.get('exponents_from_8_links', {})
    big = (res.get('chain') or [{}])[-1]
    return {
        'table': _rows(rows),
        'exponents': ', '.join(f'{label} {_f(ex.get(k), 2)} / {_f(ex8.get(k), 2)}'
                               for k, label in _EXPONENTS.items() if k in ex or k in ex8),
        'states': _f(big.get('n_states')), 'nonzeros': _f(big.get('jacobian_nonzeros')),
        'step_python': _us(big.get('step_s')), 'step_c': _us(big.get('c_step_s')),
        'ratio': _ratio(big.get('step_s'), big.get('c_step_s')),
        'command_chain': big.get('command', '–'),
        'command_model': (res.get('models') or [{}])[0].get('command', '–')}


# -- 6. soak ---------------------------------------------------------------------------------
@block('soak')
def _soak(r: Results) -> dict:
    res = r['soak']
    lost, node = res.get('lost_states'), res.get('sim_node') or {}
    rows = [[name, _f(x.get('start_mb')), _f(x.get('end_mb')), _f(x.get('growth_mb')),
             _f(x.get('slope_mb_per_min'), 2), _f(x.get('peak_mb')),
             _verdict(x.get('growth_mb'), res['targets']['rss_growth_mb'], False)]
            for name, x in res.get('rss_mb', {}).items()]
    return {'table': _rows(rows),
            'losses': f'States lost: {_f(lost)} ({"met" if lost == 0 else "missed"}); simulated '
                      f'{_f(node.get("simulated_s"))} s at RTF '
                      f'{_f(node.get("achieved_rtf"), 4)}, {_f(node.get("overruns"))} overruns; '
                      f'readers acknowledged the end: {_f(node.get("acked"))}.'
                      + ''.join(f' {x}.' for x in res.get('loss_lines', []))}


# -- 7. sweep --------------------------------------------------------------------------------
@block('sweep')
def _sweep(r: Results) -> dict:
    res = r['sweep']
    rows = [[c['backend'], c['workers'], c['runs'], c['chunk_size'], _f(c['runs_per_min']),
             _f(c['wall_median_s']), _f(c['startup_s']), c['errors']]
            for c in res.get('cases', [])]
    scaling = res.get('scaling_efficiency', {})
    over = res.get('overheads', {})
    local, ray = over.get('local', {}), over.get('ray', {})
    base = res.get('in_process', {})
    return {
        'model': res.get('model', '–'), 'gait': res.get('gait', '–'),
        'table': _rows(rows),
        'scaling': ', '.join(f'{k} {_pct(v)}' for k, v in scaling.items()),
        'baseline': _f(base.get('runs_per_min')),
        'empty_local': _f(1e3 * local['empty_task_s']) if local else '–',
        'empty_ray': _f(1e3 * ray['empty_task_s']) if ray else '–',
        'short_local': _f(1e3 * local['short_task_s']) if local else '–',
        'short_ray': _f(1e3 * ray['short_task_s']) if ray else '–',
        'short_extra': _f(1e3 * over['ray_extra_per_short_task_s'])
        if 'ray_extra_per_short_task_s' in over else '–',
        'n_empty': _f(over.get('n_empty')), 'n_short': _f(over.get('n_short'))}


# -- the document ----------------------------------------------------------------------------
def _clean(text: str) -> str:
    """Return commands as a reader types them: repository-relative paths, ``python``."""
    text = text.replace(str(ROOT) + '/', '')
    text = re.sub(r'(?<![\w./-])/[^\s`]*?/(?=ros_ws/install/)', '', text)
    return re.sub(r'(^|[\s`])\.venv/bin/python(?=\s)', r'\1python', text)


def _absent(name: str, res: dict | None) -> str:
    """Return a suite's first block when it has no results or failed."""
    command = 'python -m bench.sim_profile' if name == 'sim_profile' else f'python -m bench {name}'
    if res is None:
        return f'*Not run yet: `{command}` writes bench/results/{name}.json.*\n'
    if name == 'realtime':
        return f'Not measured: {res["error"]}\n'
    return f'Suite failed:\n\n```\n{res["error"]}\n```\n'


def render_blocks(quick: bool = False) -> dict[str, str]:
    """Return every block of the template, filled from the results (quick: the quick ones)."""
    # The tick profile is not a suite of `python -m bench`: the quick report shows the real one.
    results: Results = {s: load_results(s, quick and s != 'sim_profile') for s in SUITES}
    blocks = {}
    for m in BLOCK.finditer(TEMPLATE.read_text()):
        name = m['name']
        suite = name.split('.')[0]
        res = results.get(suite)
        if suite != 'targets' and (res is None or res.get('error')):
            blocks[name] = _absent(suite, res) if name == suite else ''
            continue
        fields = {k: _f(v) for k, v in (res or {}).items() if isinstance(v, (int, float))}
        fields.update(run=_run(res) if res else '', **BLOCKS[name](results))
        text = Template(m['body']).substitute(fields)
        blocks[name] = _clean(re.sub(r'\n{3,}', '\n\n', text).strip()) + '\n'
    return blocks


def _marked(name: str, body: str) -> str:
    """Return a block between its markers, blank lines around it (Markdown keeps it apart)."""
    return f'<!-- bench:{name} -->\n\n{body}\n<!-- /bench:{name} -->'


def render(prose: str, quick: bool = False) -> str:
    """Return ``prose`` (a document with the template's markers) with every block filled."""
    blocks = render_blocks(quick)

    def fill(m: re.Match) -> str:
        return _marked(m['name'], blocks.pop(m['name'], m['body'].strip() + '\n'))
    text = BLOCK.sub(fill, prose).rstrip() + '\n'
    # A block the document lacks goes at its end, for a person to move where it belongs.
    return text + ''.join(f'\n{_marked(k, v)}\n' for k, v in blocks.items())


def write_report(quick: bool = False, path: Path | None = None) -> str:
    """
    Fill the generated blocks of docs/benchmarks.md from the results; return the file's path.

    With ``quick`` the quick results fill a copy, bench/results/quick/benchmarks.md. The prose
    is read from ``path`` (default docs/benchmarks.md) when it exists, else from
    docs/benchmarks.md.
    """
    path = path or (results_dir(True) / 'benchmarks.md' if quick else DOC)
    prose = (path if path.exists() and not quick else DOC).read_text()
    path.parent.mkdir(parents=True, exist_ok=True)
    note = ('> A `--quick` run: its tables are indicative only, and the prose around them is that '
            'of docs/benchmarks.md, written about the full runs.\n\n' if quick else '')
    path.write_text(note + render(prose, quick))
    return str(path)


__all__ = ['render', 'render_blocks', 'write_report']
