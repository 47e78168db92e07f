"""
docs/benchmarks.md from bench/results/*.json: every figure with the command that produced it.

Nothing here measures: a section renders what its suite saved, and says so when the suite has
not run. Figures are medians over the repeats the suite made (the count is given); where a
comparison matters more than an absolute figure on a shared machine, it is given as a ratio of
medians taken in the same session.
"""

import math
import re
from typing import Any, Callable

from bench.common import DOC, load_results, results_dir, ROOT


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


def _ms(value: Any) -> str:
    return '–' if value is None else _f(value * 1e3)


def _table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for row in rows:
        lines.append('| ' + ' | '.join(str(c) for c in row) + ' |')
    return '\n'.join(lines) + '\n'


def _code(text: str) -> str:
    return f'`{text}`'


def _clean(text: str) -> str:
    """Return a command as a reader types it: repository-relative paths, ``python``."""
    text = text.replace(str(ROOT) + '/', '')
    return re.sub(r'(^|[\s`])\.venv/bin/python(?=\s)', r'\1python', text)


def _meta(res: dict) -> str:
    m = res.get('machine', {})
    mode = ' (--quick: indicative only)' if res.get('quick') else ''
    load = res.get('load_average_end') or []
    load_s = f', load average at the end {load[0]:.2f}' if load else ''
    return (f'*Run {res.get("date", "?")} with {_code(res.get("command", "?"))}{mode}, '
            f'{_f(res.get("elapsed_s"))} s; git {m.get("git", "?")}, {m.get("cpu", "?")}, '
            f'{m.get("cores", "?")} cores, Python {m.get("python", "?")}{load_s}.*')


def _missing(name: str) -> str:
    return (f'*Not run yet: {_code(f"python -m bench {name}")} writes '
            f'bench/results/{name}.json.*\n')


_SUITE_FAILED = 'Suite failed:\n\n```\n{}\n```\n'
_NOT_MEASURED = 'Not measured: {}\n'


def _opening(title: str, res: dict | None, name: str,
             failure: str = _SUITE_FAILED) -> tuple[list[str], str | None]:
    """
    Open a section: its heading and run line, or its whole text when there is nothing to show.

    :return: (the lines so far, None), or ([], the section's text) when the suite ``name`` has
        no results or failed.
    """
    head = f'## {title}\n'
    if res is None:
        return [], head + _missing(name)
    if res.get('error'):
        return [], head + failure.format(res['error'])
    return [head, _meta(res) + '\n'], None


def _ratio_text(measured: float | None, target: float, higher_is_better: bool = True) -> str:
    if measured is None or measured != measured:
        return 'not measured'
    if higher_is_better:
        if measured >= target:
            return f'met ({_f(measured / target)}× the target)'
        return f'missed: {_f(target / measured)}× short'
    if measured <= target:
        return 'met'
    return f'missed: {_f(measured / target)}× over'


# -- 1 --------------------------------------------------------------------------------------
def _case(res: dict, model: str, gait: str) -> dict | None:
    for c in (res or {}).get('cases', []):
        if c['model'] == model and c['gait'] == gait:
            return c
    return None


def offline_section(res: dict | None) -> str:
    out, whole = _opening('1. Offline speed (one core)', res, 'offline')
    if whole is not None:
        return whole
    out.append(
        f'Every run simulates {_f(res["duration_s"])} s in a process pinned to core 0 '
        f'({_code("taskset -c 0")}), median of {res["repeats"]} runs (min–max in brackets for '
        'the loop). *End to end* is process start to exit, *loop* is '
        "`RunRecord.meta['wall_s']` as `simulate --json` prints it (servo, gait, record "
        'sampling and plant), *step* the time inside `Plant.step` alone (bench.worker, the '
        "runner's loop line for line). RTF = simulated s / wall s. Peak memory is the "
        "process's maximum resident set (`wait4`). quad3d runs standing on a constant "
        'reference (the pose of test_spatial.py) through `bench.worker`, since `simulate` has '
        'no such gait. *Kernel* is what the plant stepped on: `c`, the model’s C kernel '
        '(quad_bg_sim.bondgraph.native, the default), or `python`, the generated Python '
        'programs (where no kernel could be built). A run that failed shows its error and '
        'counts in no figure.\n')
    rows = []
    for c in res['cases']:
        loop = c['loop_s']
        rows.append([c['model'], c['gait'], _f(c['n_states']), ', '.join(c.get('kernel') or [])
                     or '–', _f(c['rtf_e2e']),
                     f'{_f(c["rtf_loop"])} [{_f(c["duration_s"] / loop["max"])}–'
                     f'{_f(c["duration_s"] / loop["min"])}]' if loop['n'] else '–',
                     _f(c['rtf_step']), _f(_med(c, 'startup_warm_s')),
                     _f(_med(c, 'max_rss_mb')),
                     '; '.join(c['errors']) if c['errors'] else ''])
    out.append(_table(['model', 'gait', 'states', 'kernel', 'RTF end to end', 'RTF loop',
                       'RTF step', 'start-up, warm [s]', 'peak RSS [MB]', 'errors'], rows))
    out.append(kernel_comparison(res))
    out.append(loop_breakdown(res))
    out.append('\nCommands (end to end; the step figure is the same with '
               '`python -m bench.worker`):\n')
    out.append('```')
    for c in res['cases']:
        if c['e2e']:
            out.append(c['e2e'][0]['command'])
    for c in res['cases'][:1]:
        if c['worker']:
            out.append(c['worker'][0]['command'])
    out.append('```\n')
    for f in res.get('failing', []):
        out.append(f'**{f["model"]} {f["gait"]}** (walking): '
                   + (f'fails as expected: `{f.get("error")}` after {_f(f["wall_s"])} s wall '
                      f'(`{f["command"]}`). The 1e10 N/m front suspension with friction '
                      'is not integrable at the 1 ms ros2 step; quad3d is benchmarked '
                      'standing only.\n'
                      if f.get('error') else
                      f'ran ({_code(f["command"])}): RTF end to end '
                      f'{_f(10.0 / f["wall_s"])}.\n'))
    if res.get('cold'):
        out.append('### Start-up, cold and warm\n')
        out.append(
            'Cold: `QUAD_BG_SIM_CACHE=` (no cache: equations derived, code generated and the C '
            'kernel built in the process); warm: the cache filled by an earlier run. '
            'Start-up = end to end − loop (1 s runs). The phases come from `bench.worker`: '
            '*import* (numpy, scipy, sympy, the packages), *set-up* (model, `derive` where '
            'the cache misses, code generation or cache load, compilation, the C kernel built '
            'or loaded, plant).\n')
        rows = []
        for c in res['cold']:
            rows.append([c['model'], _f(_med(c, 'startup_cold_s')),
                         _f(_med(c, 'startup_warm_s')), _f(_med(c, 'import_s')),
                         _f(_med(c, 'setup_cold_s')), _f(_med(c, 'setup_warm_s'))])
        out.append(_table(['model', 'start-up cold [s]', 'start-up warm [s]', 'import [s]',
                           'set-up cold [s]', 'set-up warm [s]'], rows))
        c0 = res['cold'][0]
        if c0.get('e2e_cold'):
            out.append(f'\ne.g. `{c0["e2e_cold"][0]["command"]}`\n')
        growth = load_results('growth', bool(res.get('quick')))
        derive = {m['model']: m.get('derive_s') for m in (growth or {}).get('models', [])}
        if derive:
            out.append(
                'For comparison, `derive` alone takes ' + ', '.join(
                    f'{m} {_f(v)} s' for m, v in derive.items() if v is not None)
                + ' (section 5): ' + (
                    'the warm set-up is shorter than that, so a warm start does not derive.'
                    if _warm_skips_derive(res, growth) else
                    'the warm set-up is mostly that (the cache holds the generated code only).')
                + '\n')
    out.append(profile_section(res))
    return '\n'.join(out)


def _period(case: dict) -> float:
    """Return the control period [s] of a case's worker runs (2 ms unless they say)."""
    for w in case.get('worker') or []:
        if w.get('control_period_s'):
            return float(w['control_period_s'])
    return 2e-3


def _us_per_period(case: dict, entry: dict, key: str) -> float | None:
    """Return the median of ``entry[key]`` [s per run] per control period, in µs."""
    t = _med(entry, key)
    if t is None or t != t or not case.get('duration_s'):
        return None
    return t / (case['duration_s'] / _period(case)) * 1e6


def kernel_comparison(res: dict) -> str:
    """Render the C kernel against the Python programs, worker against worker."""
    rows = []
    for c in res.get('cases', []):
        py = c.get('python')
        if not py:
            continue
        d = c['duration_s']
        c_loop = _med(c, 'worker_loop_s')
        rows.append([c['model'], c['gait'], _f(c['n_states']),
                     _f(d / c_loop if c_loop else None), _f(py.get('rtf_loop')),
                     f'**{_f(py.get("speedup_loop"))}×**', _f(c['rtf_step']),
                     _f(py.get('rtf_step')), f'**{_f(py.get("speedup_step"))}×**',
                     '; '.join(py.get('errors') or [])])
    if not rows:
        return ''
    first = next(c for c in res['cases'] if c.get('python'))
    cmd = (first['python'].get('worker') or [{}])[0].get('command', '')
    return ('\n**C kernel against the Python programs.** The same `bench.worker` loop on the '
            'default kernel and with `--python` (`Plant(native=False)`: the generated Python '
            'programs, LAPACK’s LU), runs interleaved in one session, median of '
            f'{res["repeats"]}; speed-up = Python time / C time. e.g. `{cmd}`\n\n'
            + _table(['model', 'gait', 'states', 'RTF loop, C', 'RTF loop, Python',
                      'loop speed-up', 'RTF step, C', 'RTF step, Python', 'step speed-up',
                      'errors (Python)'], rows))


def loop_breakdown(res: dict) -> str:
    """Render where the loop's time goes per control period, unprofiled (bench.worker)."""
    rows = []
    for c in res.get('cases', []):
        entries = [('c' if c.get('kernel') == ['c'] else ', '.join(c.get('kernel') or ['–']),
                    c, 'worker_loop_s')]
        if c.get('python'):
            entries.append(('python', c['python'], 'loop_s'))
        for kernel, e, loop_key in entries:
            loop = _us_per_period(c, e, loop_key)
            if loop is None:
                continue
            parts = [_us_per_period(c, e, k) for k in ('step_s', 'control_s', 'record_s')]
            if any(v is None for v in parts):
                continue
            rest = loop - sum(parts)

            def cell(v: float) -> str:
                return f'{_f(v)} ({100 * v / loop:.0f} %)'
            rows.append([f'{c["model"]} {c["gait"]}', kernel, _f(loop)]
                        + [cell(v) for v in parts + [rest]])
    if not rows:
        return ''
    return ('\n**Where the loop’s time goes, unprofiled** (`bench.worker`: clock reads around '
            'each part of the runner’s loop, medians per control period of '
            f'{_f(_period(res["cases"][0]) * 1e3)} ms; RTF = control period / loop time):\n\n'
            + _table(['case', 'kernel', 'loop [µs]', 'Plant.step [µs]',
                      'controller: gait and servo [µs]', 'record sampling [µs]',
                      'rest of the loop [µs]'], rows))


def _warm_skips_derive(off: dict, growth: dict | None) -> bool:
    """Return whether the quad's warm set-up is well under its derive time (no derive)."""
    derive = {m['model']: m.get('derive_s') for m in (growth or {}).get('models', [])}
    cold = {c['model']: c for c in off.get('cold', [])}
    for model in ('quad', 'leg'):
        if derive.get(model) and model in cold:
            warm = _med(cold[model], 'setup_warm_s')
            return warm is not None and warm == warm and warm < 0.5 * derive[model]
    return False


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

# Rows of the per-call table: label, Python key, C key.
_PRIMITIVE_ROWS = (
    ('rhs (C: NativeKernel.rhs, its argument conversion included)', 'rhs_us', 'rhs_us'),
    ('Jacobian, dense (C: NativeKernel.jac, the same)', 'jac_us', 'jac_us'),
    ('all bonds (C: NativeKernel, fresh arrays / BoundKernel, what a plant calls)',
     'bonds_us', ('bonds_us', 'bound_bonds_us')),
    ('group powers (Derived.powers / BoundKernel.group_powers)', 'powers_us',
     'group_powers_us'),
    ('stored energy', 'energy_us', 'energy_us'),
    ('LU factorisation (LAPACK getrf; C: inside the step)', 'getrf_us', None),
    ('LU solve (LAPACK getrs; C: inside the step)', 'getrs_us', None),
    ('whole ros2 step (RosenbrockSolver / NativeRosenbrock)', 'solver_step_us',
     'solver_step_us'),
    ('whole `Plant.step` (one physics step)', 'plant_step_us', 'plant_step_us'),
)


def _primitive_kernels(prim: dict) -> tuple[dict, dict | None]:
    """Return (Python figures, C figures or None) of a profile's primitives (old files: flat)."""
    if 'python' in prim:
        return prim['python'] or {}, prim.get('c')
    return prim, None


def _num(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
        else None


def _cell(value: Any) -> str:
    """Format a figure; a failure (its error line) as a short note."""
    if isinstance(value, str):
        return f'failed: {value.split(":")[0]}'
    return _f(value)


def primitives_table(prim: dict) -> str:
    """Render the per-call cost of both kernels' primitives."""
    py, c = _primitive_kernels(prim)
    rows = []
    for label, py_key, c_key in _PRIMITIVE_ROWS:
        pv = py.get(py_key)
        if isinstance(c_key, tuple):
            cv = [(c or {}).get(k) for k in c_key]
            c_cell = ' / '.join(_cell(v) for v in cv)
            c_ref = _num(cv[-1])
        else:
            cv = (c or {}).get(c_key) if c_key else None
            c_cell = _cell(cv) if c_key else '–'
            c_ref = _num(cv)
        p_ref = _num(pv)
        ratio = _f(p_ref / c_ref) + '×' if p_ref and c_ref else '–'
        rows.append([label, _cell(pv), c_cell, ratio])
    head = (f'\nPer call, unprofiled ({prim["n_states"]} states, {prim["n_bonds"]} bonds, '
            f'{prim["jacobian_nonzeros"]} Jacobian non-zeros of {prim["n_states"] ** 2}; best '
            'of 5 timeit runs, the steps best of 5 batches of 100 from the initial state, motors '
            'off)' + ('' if c else '; no C kernel was built') + ':\n\n')
    errors = sorted({v for k in (py, c or {}) for v in k.values()
                     if isinstance(v, str) and ':' in v})
    notes = ''.join(f'\nFailed: `{e[:200]}`\n' for e in errors)
    return head + _table(['primitive', 'Python [µs]', 'C [µs]', 'Python / C'], rows) + notes


def profile_section(res: dict) -> str:
    out = ['### Where the time goes (profile)\n']
    for p in res.get('profiles', []):
        if p.get('error'):
            out.append(f'{p["model"]} {p["gait"]}: profile failed: `{p["error"]}`\n')
            continue
        run = p['run']
        parts = p['parts']
        loop = p['loop_total_s']
        prim = p.get('primitives', {})
        kernel = run.get('kernel', 'python')
        failed = (f' The run failed at {_f(run.get("simulated_s"))} s: `{run["error"]}`; the '
                  'shares are of the part it ran.' if run.get('error') else '')
        out.append(f'**{p["model"]} {p["gait"]}** — `{p["command"]}` (cProfile of the loop '
                   f'over {_f(run["duration_s"])} s on the {kernel} kernel; the profiler '
                   'inflates Python calls far more than the C calls, so the Python parts’ '
                   f'shares are high; the unprofiled split is in the table above).{failed}\n')

        def share(name: str) -> str:
            v = parts.get(name, {}).get('cumulative_s')
            return '–' if v is None or not loop else f'{100 * v / loop:.0f} %'

        rows = [[name, share(key), _f(parts[key].get('calls'))]
                for name, key in _PROFILE_ROWS if key in parts]
        out.append(_table(['part of the loop', 'share of loop time', 'calls'], rows))
        if prim:
            out.append(primitives_table(prim))
        top = p.get('top', [])[:8]
        if top:
            out.append(_table(['function (own time)', 'calls', 'own [s]', 'share'],
                              [[f'`{e["function"]}`', e['calls'], _f(e['own_s']),
                                f'{100 * e["own_share"]:.0f} %'] for e in top]))
            out.append('')
    return '\n'.join(out)


# -- 2 --------------------------------------------------------------------------------------
def accuracy_section(res: dict | None) -> str:
    out, whole = _opening('2. Accuracy against a reference', res, 'accuracy')
    if whole is not None:
        return whole
    out.append(
        'The problem is the plant as the real-time loop steps it: currents held over each 2 ms '
        'control period, contact updated after every physics step h. For each h the reference '
        f'is the same derived equations under scipy `solve_ivp` (Radau, rtol = atol = '
        f'{_f(res["reference_tol"])}), restarted at every physics step on the same grid '
        "(quad_bg_sim's `radau` method), so contact instants and input holds are the same and "
        'the difference is the integrator’s. Errors: the largest joint-angle difference over '
        'the control instants, and the largest body (x, y) difference. The runs go through '
        '`bench.worker` (`--rtol/--atol` for Radau); ours step on the C kernel (the default), '
        'Radau is scipy’s, calling the generated Python programs.\n')
    for c in res['cases']:
        out.append(f'### {c["model"]} {c["gait"]}, {_f(c["duration_s"])} s\n')
        walking = any(r.get('body_max_m') is not None for r in c['rows'])
        header = ['method', 'h [ms]', 'max joint error [rad]',
                  f'after {_f(res.get("transient_s", 0.1))} s [rad]']
        if walking:
            header += ['max body error [m]', 'first contact mismatch [s]',
                       'joint error before it [rad]']
        header += ['step time [s]']
        rows = []
        for r in c['rows']:
            row = [r['method'], _f(r['step'] * 1e3), _f(r['theta_max_rad']),
                   _f(r.get('theta_after_transient_rad'))]
            if walking:
                row += [_f(r.get('body_max_m')), _f(r.get('first_contact_mismatch_s')),
                        _f(r.get('theta_before_mismatch_rad'))]
            row += [_f(r.get('step_s'))]
            rows.append(row)
        out.append(_table(header, rows))
        ref = next(iter(c['references'].values()), {})
        out.append(f'\nReference, e.g. `{ref.get("command", "")}`; ours, e.g. '
                   f'`{c["rows"][0].get("command", "")}`.\n')
        if c['radau_sweep']:
            out.append('Radau at looser tolerances (rtol = atol = tol), against the reference '
                       'on the same grid:\n')
            out.append(_table(['grid h [ms]', 'tol', 'max joint error [rad]', 'step time [s]'],
                              [[_f(s['grid'] * 1e3), _f(s['tol']), _f(s['theta_max_rad']),
                                _f(s.get('step_s'))] for s in c['radau_sweep']]))
            out.append('')
        eq = c.get('equal_accuracy', {})
        if not eq:
            out.append(f'**Equal accuracy:** none of our methods and steps meets '
                       f'{_f(res["target_rad"])} rad over this run.\n')
            continue
        rows = []
        for label, name in (('ours', 'ours'), ('radau_same_grid', 'Radau, same grid'),
                            ('radau_2ms_grid', 'Radau, 2 ms grid')):
            e = eq.get(label)
            if e:
                rows.append([f'{name}: {e.get("method")}', _f(e['step'] * 1e3), _f(e.get('tol')),
                             _f(e['median_step_s']), _f(e.get('ratio_vs_ours')),
                             f'`{e["command"]}`'])
        out.append(f'**Equal accuracy** (max joint error ≤ {_f(res["target_rad"])} rad; '
                   f'median of {res["repeats"]}):\n')
        out.append(_table(['method', 'h [ms]', 'tol', 'step time [s]',
                           'Radau time / ours', 'command'], rows))
        out.append('')
    for s in res.get('sensitivity', []):
        change = ', '.join(f'{k} = {_f(v)}' for k, v in s['overrides'].items())
        out.append(f'### {s["model"]} {s["gait"]} with {change}, {_f(s["duration_s"])} s\n')
        out.append(_table(['method', 'h [ms]', 'max joint error [rad]', 'max body error [m]',
                           'command'],
                          [[r['method'], _f(r['step'] * 1e3), _f(r['theta_max_rad']),
                            _f(r.get('body_max_m')), f'`{r.get("command", "")}`']
                           for r in s['rows']]))
    return '\n'.join(out)


# -- 3 --------------------------------------------------------------------------------------
def bgt_section(res: dict | None) -> str:
    out, whole = _opening('3. Against BondGraphTools', res, 'bgt')
    if whole is not None:
        return whole
    out.append(
        'BondGraphTools 0.4.6 in its own venv (bench/.venv-bgt/.venv, created by the suite: '
        'scikits.odes 2.7.0 built against Debian’s libsundials-dev 6.4, sympy 1.12). Both '
        'tools get the leg of MODEL.md §3-4 (bench/bgt_leg.py builds it there element for '
        f'element) with constant currents i1 = {_f(res["currents_A"][0])} A, i2 = '
        f'{_f(res["currents_A"][1])} A from rest, {_f(res["duration_s"])} s, in a pinned '
        'process from start to exit. Ours: model, derive, code (cache or, cold, generated), '
        '10 000 ros2 steps of 1 ms, sampled every 2 ms. BondGraphTools: build, derive '
        '(`constitutive_relations`), `simulate` (SUNDIALS IDA, its default tolerances), '
        'sampled every 10 ms. BondGraphTools’ gyrator is e₁ = −r f₀, e₀ = r f₁, so it is '
        'given the modulus −μ to turn the links the same way as ours.\n')
    setup = res.get('setup', [])
    failed = [s for s in setup if not s['ok']]
    if failed:
        out.append('Set-up failed:\n')
        for s in failed:
            out.append(f'- {s["step"]} (`{s["command"]}`):\n\n```\n{s["error"]}\n```\n')
    for label, e in res.get('couplings', {}).items():
        b1, b2 = e['b']
        out.append(f'### {label} coupling damping: {_f(b1)} / {_f(b2)} N m s/rad\n')
        rows = [
            ['ours, warm cache', _f(_med(e, 'ours_warm_wall_s')),
             _f(_med(e, 'ours_import_s')), _f(_med(e, 'ours_setup_s')), '',
             _f(_med(e, 'ours_loop_s'))],
            ['ours, cold', _f(_med(e, 'ours_cold_wall_s')),
             _f(_med(e, 'ours_cold_import_s')), _f(_med(e, 'ours_cold_setup_s')), '',
             _f(_med(e, 'ours_cold_loop_s'))],
            ['BondGraphTools', _f(_med(e, 'bgt_wall_s')), _f(_med(e, 'bgt_import_s')),
             _f(_med(e, 'bgt_build_s')), _f(_med(e, 'bgt_derive_s')),
             _f(_med(e, 'bgt_simulate_s'))],
        ]
        out.append(_table(['tool', 'end to end [s]', 'import [s]', 'build (ours: + derive, '
                           'code) [s]', 'derive [s]', 'simulate 10 s [s]'], rows))
        if e.get('bgt_errors'):
            out.append('\nBondGraphTools failed: ' + '; '.join(f'`{x}`' for x in e['bgt_errors'])
                       + '\n')
        if e.get('ratio_warm'):
            out.append(f'\nBondGraphTools / ours, end to end: **{_f(e["ratio_warm"])}×** warm, '
                       f'{_f(e["ratio_cold"])}× cold (target {_f(res["target_ratio"])}×: '
                       f'{_ratio_text(e["ratio_warm"], res["target_ratio"])}).')
        ag = e.get('agreement')
        if ag:
            out.append(
                f' Agreement at BondGraphTools’ samples: link velocities within '
                f'{_f(ag["omega1_max_abs_diff"])} and {_f(ag["omega2_max_abs_diff"])} rad/s '
                f'(of {_f(ag["omega1_scale"])} and {_f(ag["omega2_scale"])}), knee deflection '
                f'within {_f(ag["knee_q_max_abs_diff"])} rad (of {_f(ag["knee_q_scale"])}); '
                f'BondGraphTools reduces the leg to {_f(e.get("bgt_n_states"))} states (ours '
                'has 7: the two angles are integrated flow-sensor states).')
        cmds = [(e['ours_warm'] or [{}])[0].get('command'), (e['ours_cold'] or [{}])[0]
                .get('command'), (e['bgt'] or [{}])[0].get('command')]
        out.append('\n\n```\n' + '\n'.join(c for c in cmds if c) + '\n```\n')
    return '\n'.join(out)


# -- 4 --------------------------------------------------------------------------------------
def realtime_section(res: dict | None) -> str:
    out, whole = _opening('4. Real-time quality of the node graph', res, 'realtime',
                          failure=_NOT_MEASURED)
    if whole is not None:
        return whole
    if res.get('missing'):
        out.append(f'Not installed: {", ".join(res["missing"])} (those configurations are '
                   'left out).\n')
    out.append(
        f'{res["model"]} {res["gait"]}: `sim`, `gait` (and `record`, all topics) as separate '
        'processes on a private DDS domain (80-89, localhost), not pinned; a probe node '
        "subscribed to `joint_states` (bench/node_rates.py's probe) times the arrivals. One "
        'run per configuration (its window is the sample). RTF is the simulator’s '
        '`sim_node.achieved_rtf` over its whole run; period error is |arrival interval − '
        'nominal period| at the probe; command-to-state is command received → first state '
        'published that applied it; round trip is state published → its command received '
        '(both from the simulator’s report); CPU is % of one core over the window; recorder '
        'drops are what the recorder reports lost, and the state messages the bag lacks '
        'against the ticks the simulator published. The hog is a busy loop pinned to core 1. '
        '*sync* is rmw_fastrtps’ default (the publishing thread sends); *async* sets '
        '`RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS` for every node (Fast DDS sends from its '
        'own thread).\n')
    rows = []
    for r in res.get('runs', []):
        if r.get('error'):
            rows.append([_f(r['rate_hz']), _f(r['recorder']), _f(r['hog']),
                         r.get('publication_mode') or 'sync',
                         f'error: {r["error"][:120]}'] + [''] * 9)
            continue
        pe, cs, rt = r['period_error_ms'], r['command_to_state_ms'] or {}, \
            r['round_trip_ms'] or {}
        cpu = r.get('cpu_percent', {})
        drops = ''
        if r['recorder']:
            missing = r.get('recorder_missing_by_topic') or {}
            drops = f'{r.get("recorder_lost")} lost, {max(missing.values(), default=0)} missing'
        rows.append([
            _f(r['rate_hz']), _f(r['recorder']), _f(r['hog']),
            'async' if r.get('publication_mode') == 'ASYNCHRONOUS' else 'sync',
            _f(r['achieved_rtf'], 4),
            f'{100 * r["rtf_deviation"]:.2f} %' if r.get('rtf_deviation') is not None else '–',
            f'{_f(pe.get("p50"))} / {_f(pe.get("p99"))} / {_f(pe.get("max"))}',
            f'{_f(cs.get("p50"))} / {_f(cs.get("p99"))} / {_f(cs.get("max"))}',
            f'{_f(rt.get("p50"))} / {_f(rt.get("p99"))} / {_f(rt.get("max"))}',
            ' / '.join(f'{k} {v:g}' for k, v in cpu.items()),
            _f(r.get('overruns')), _f(r.get('late_commands')), drops,
            _f((r.get('load_average_start') or [None])[0], 2)])
    out.append(_table(['rate [Hz]', 'recorder', 'hog', 'DDS publication', 'RTF', '|RTF − 1|',
                       'period error p50/p99/max [ms]', 'command→state p50/p99/max [ms]',
                       'round trip p50/p99/max [ms]', 'CPU [% of a core]', 'overruns',
                       'late commands', 'recorder drops', 'load average at start'], rows))
    if res.get('runs'):
        r0 = res['runs'][-1]
        out.append('\nCommands of one run (the bench adds a private domain and a probe):\n')
        out.append('```\n' + '\n'.join(r0.get('commands', {}).values()) + '\n```\n')
    prof = load_results('sim_profile')
    if prof and prof.get('tick_shares'):
        run = prof.get('run') or {}
        out.append(
            f'**Profile of the simulator’s tick** ({_code(prof["command"])}, {prof["date"]}: '
            'py-spy with native frames on `sim` during a 500 Hz run with the recorder, RTF '
            f'{_f(run.get("achieved_rtf"), 3)} under the profiler; shares of the physics '
            f'thread’s {prof["tick_samples"]} tick samples, inclusive):\n')
        out.append(_table(['under', 'share of the tick'],
                          [[k, _pct(v)] for k, v in prof['tick_shares'].items()]))
        threads = prof.get('thread_samples', {})
        if threads:
            out.append('Busy samples per thread (of 2400: 12 s at 200 Hz): ' + ', '.join(
                f'{k} {v}' for k, v in threads.items()) + '.\n')
    return '\n'.join(out)


# -- 5 --------------------------------------------------------------------------------------
def growth_section(res: dict | None) -> str:
    out, whole = _opening('5. Growth with model size', res, 'growth')
    if whole is not None:
        return whole
    out.append(
        'Each size in its own pinned process, with a fresh (empty) code cache: *derive* '
        '(causality and state equations), *generate* (rate, Jacobian, bond and energy programs '
        'and their compilation to Python), *C build* (the programs translated to C and '
        'compiled with `cc`: a kernel built from the cached programs less one loaded once '
        'built), *step* (one ros2 step at 1 ms: Jacobian, LU, two rates; median of 5 batches '
        'of 200) on the Python programs (`RosenbrockSolver`, LAPACK’s LU) and on the C kernel '
        '(`NativeRosenbrock`, its dense LU), *bonds* (every bond’s e and f: what `Plant` adds '
        'per step for the energy figures; C: `BoundKernel.bonds`). Cost per simulated second '
        '= 1000 × (step + bonds). The chain is N actuated links (`add_actuated_link`, the '
        'leg’s parameters) with a torsional spring between neighbours.\n')
    rows = []
    for m in res.get('models', []) + res.get('chain', []):
        name = m.get('model') or f'chain {m["links"]}'
        if m.get('error'):
            rows.append([name, f'error: {m["error"]}'] + [''] * 11)
            continue
        per_s = 1000 * (m['step_s'] + m['bonds_s'])
        c_step, c_bonds = m.get('c_step_s'), m.get('c_bonds_s')
        c_per_s = 1000 * (c_step + c_bonds) if c_step is not None and c_bonds is not None \
            else None
        rows.append([name, m['n_states'], m['n_bonds'], m['jacobian_nonzeros'],
                     _f(m['derive_s']), _f(m['generate_s']), _f(m.get('c_build_s')),
                     _f(m['step_s'] * 1e6), _f(c_step * 1e6 if c_step is not None else None),
                     _f(m['bonds_s'] * 1e6),
                     _f(c_bonds * 1e6 if c_bonds is not None else None),
                     _f(per_s), _f(c_per_s)])
    out.append(_table(['model', 'states', 'bonds', 'Jacobian non-zeros', 'derive [s]',
                       'generate [s]', 'C build [s]', 'step, Python [µs]', 'step, C [µs]',
                       'bonds, Python [µs]', 'bonds, C [µs]',
                       'per simulated s, Python [s]', 'per simulated s, C [s]'], rows))
    ex, ex8 = res.get('exponents', {}), res.get('exponents_from_8_links', {})
    names = {'derive_s': 'derive', 'generate_s': 'generate', 'c_build_s': 'C build',
             'step_s': 'step (Python)', 'c_step_s': 'step (C)', 'bonds_s': 'bonds (Python)',
             'c_bonds_s': 'bonds (C)'}
    out.append(
        '\nFitted exponents, time ∝ (states)^k over the chain (all sizes / from 8 links on): '
        + ', '.join(f'{label} {_f(ex.get(k), 2)} / {_f(ex8.get(k), 2)}'
                    for k, label in names.items() if k in ex or k in ex8) + '.\n')
    chain = res.get('chain', [])
    if chain:
        out.append(f'e.g. `{chain[-1]["command"]}`, `{res["models"][0]["command"]}`\n')
    return '\n'.join(out)


# -- summary --------------------------------------------------------------------------------
def summary_section(results: dict[str, dict | None]) -> str:
    rows = []
    off, acc, bgt, rt = (results.get(k) for k in ('offline', 'accuracy', 'bgt', 'realtime'))
    for model, gait, target in (('quad', 'trot', 200.0), ('quad3d_held', 'trot', 50.0)):
        c = _case(off, model, gait)
        loop = c['rtf_loop'] if c else None
        step = c['rtf_step'] if c else None
        kernel = ', '.join(c.get('kernel') or []) if c else ''
        rows.append([f'{model} {gait} RTF ≥ {target:g} (one core)',
                     f'loop {_f(loop)}, step only {_f(step)}'
                     + (f' ({kernel} kernel)' if kernel else '')
                     + (f'; error: {c["errors"][0][:100]}' if c and c.get('errors') else ''),
                     _ratio_text(loop, target)])
    if bgt and bgt.get('couplings', {}).get('thesis', {}).get('ratio_warm'):
        r = bgt['couplings']['thesis']['ratio_warm']
        rows.append(['≥ 20× faster end to end than BondGraphTools (leg, thesis couplings)',
                     f'{_f(r)}×', _ratio_text(r, 20.0)])
    else:
        rows.append(['≥ 20× faster end to end than BondGraphTools', 'not measured', ''])
    for c in (acc or {}).get('cases', []):
        eq = c.get('equal_accuracy', {})
        same = (eq.get('radau_same_grid') or {}).get('ratio_vs_ours')
        coarse = (eq.get('radau_2ms_grid') or {}).get('ratio_vs_ours')
        ours = eq.get('ours')
        rows.append([f'≥ 5× faster than Radau at equal accuracy ({c["model"]})',
                     (f'{_f(same)}× on the same grid, {_f(coarse)}× against Radau on the 2 ms '
                      f'grid (ours: {ours["method"]} at {_f(ours["step"] * 1e3)} ms)'
                      if ours else 'none of our steps met 1e-4 rad'),
                     _ratio_text(same, 5.0) if same else 'not met'])
    for r in (rt or {}).get('runs', []):
        if r.get('error') or r['rate_hz'] != 500.0:
            continue
        label = 'recorder' if r['recorder'] else 'no recorder'
        if r['hog']:
            label += ', CPU hog'
        if r.get('publication_mode'):
            label += f', {r["publication_mode"].lower()} publication'
        dev = r.get('rtf_deviation')
        p99 = (r.get('period_error_ms') or {}).get('p99')
        c99 = (r.get('command_to_state_ms') or {}).get('p99')
        rows.append([f'500 Hz ({label}): real time within 0.5 %', _f(dev and 100 * dev) + ' %',
                     _ratio_text(dev, 0.005, higher_is_better=False)])
        rows.append([f'500 Hz ({label}): p99 period error < 1 ms', f'{_f(p99)} ms',
                     _ratio_text(p99, 1.0, higher_is_better=False)])
        rows.append([f'500 Hz ({label}): p99 command→state < 3 ms', f'{_f(c99)} ms',
                     _ratio_text(c99, 3.0, higher_is_better=False)])
        if r['recorder']:
            lost = r.get('recorder_lost') or 0
            miss = max((r.get('recorder_missing_by_topic') or {}).values(), default=0)
            rows.append([f'500 Hz ({label}): zero recorder drops',
                         f'{lost} lost, {miss} missing',
                         'met' if lost + miss == 0 else 'missed'])
    return '## Targets\n\n' + _table(['target', 'measured', 'verdict'], rows) + '\n'


def soak_section(res: dict | None) -> str:
    """Section 6: the soak (bench/soak.py): RSS growth per process and states lost."""
    minutes = _f((res or {}).get('minutes'))
    out, whole = _opening(f'6. Soak: 500 Hz real time with the recorder, {minutes} min', res,
                          'soak')
    if whole is not None:
        return whole
    out.append(
        'Simulator, trot gait node and recorder (bench/soak.py) on their own DDS domain, the '
        f'run record capped at {_f(res["record_duration_s"])} s; each process’s RSS sampled '
        f'every {_f(res["sample_s"])} s; growth = median of the last samples minus median of '
        f'the first after {_f(res["warmup_s"])} s of warm-up. Lost states: the simulator’s '
        'published states against the recorder’s report, per state topic.\n')
    rows = [[name, _f(r.get('start_mb')), _f(r.get('end_mb')), _f(r.get('growth_mb')),
             _f(r.get('slope_mb_per_min'), 2), _f(r.get('peak_mb')),
             _ratio_text(r.get('growth_mb'), res['targets']['rss_growth_mb'],
                         higher_is_better=False)]
            for name, r in res.get('rss_mb', {}).items()]
    out.append(_table(['process', 'RSS after warm-up, MB', 'RSS at the end, MB',
                       'growth, MB (< 5)', 'slope, MB/min', 'peak, MB', 'verdict'], rows))
    lost = res.get('lost_states')
    node = res.get('sim_node') or {}
    losses = ''.join(f' {line}.' for line in res.get('loss_lines', []))
    out.append(f'\nStates lost: {_f(lost)} ({"met" if lost == 0 else "missed"}); simulated '
               f'{_f(node.get("simulated_s"))} s at RTF {_f(node.get("achieved_rtf"), 4)}, '
               f'{_f(node.get("overruns"))} overruns; readers acknowledged the end: '
               f'{_f(node.get("acked"))}.{losses}\n')
    return '\n'.join(out)


SECTIONS: tuple[tuple[str, Callable[[dict | None], str]], ...] = (
    ('offline', offline_section), ('accuracy', accuracy_section), ('bgt', bgt_section),
    ('realtime', realtime_section), ('growth', growth_section), ('soak', soak_section))


def render(quick: bool = False) -> str:
    """Return the whole report (of the quick results with ``quick``)."""
    results = {name: load_results(name, quick) for name, _ in SECTIONS}
    head = [
        '# Benchmarks',
        '',
        '`make bench` (= `python -m bench`, about 30 min) measures everything below and '
        'rewrites this file from the raw results it keeps in bench/results/*.json; '
        '`python -m bench offline accuracy` runs a subset (the other sections keep their last '
        'results), `--quick` is a smoke run (about 3 min, figures only indicative) whose '
        'results and report go to bench/results/quick/ instead, `--report` only re-renders. '
        'It is not part of `make test`. The machine is shared '
        '(2 cores, other work running): figures are medians over repeats, single-core runs '
        'are pinned with `taskset -c 0`, and comparisons are ratios of medians from the same '
        'session. Every figure’s command is given next to it (paths relative to the '
        'repository, run with .venv active and ros_ws/install/setup.bash sourced).',
        '',
        summary_section(results),
    ]
    body = [fn(results[name]) for name, fn in SECTIONS]
    return _clean('\n'.join(head + body + [proposals_section(results)]))


def write_report(quick: bool = False) -> str:
    """Write docs/benchmarks.md (quick: bench/results/quick/benchmarks.md); return its path."""
    path = results_dir(True) / 'benchmarks.md' if quick else DOC
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(quick).rstrip() + '\n')
    return str(path)


def _share(profile: dict, part: str) -> float | None:
    v = profile.get('parts', {}).get(part, {}).get('cumulative_s')
    total = profile.get('loop_total_s')
    return v / total if v is not None and total else None


def _pct(value: float | None) -> str:
    return '–' if value is None else f'{100 * value:.0f} %'


def _sensitivity_text(acc: dict) -> str:
    for s in acc.get('sensitivity', []):
        errs = ', '.join(f'{_f(r["theta_max_rad"])} rad at {_f(r["step"] * 1e3)} ms'
                         for r in s['rows'])
        change = ', '.join(f'{k} = {_f(v)}' for k, v in s['overrides'].items())
        e = [r['theta_max_rad'] for r in s['rows']]
        orders = ', '.join(f'{math.log2(a / b):.1f}' for a, b in zip(e, e[1:]) if a and b)
        return (f'Measured: with {change} (relaxation ten times slower) ros2’s errors are '
                f'{errs} (observed orders {orders}; section 2). ')
    return ''


def _async_comparison(runs: list[dict]) -> str:
    def pick(mode: str | None) -> dict | None:
        return next((r for r in runs if r['rate_hz'] == 500.0 and r['recorder']
                     and not r['hog'] and r.get('publication_mode') == mode), None)

    sync, asyn = pick(None), pick('ASYNCHRONOUS')
    if not sync or not asyn:
        return ''

    def fig(r: dict) -> str:
        return (f'RTF {_f(r["achieved_rtf"], 4)}, tick p50 '
                f'{_f((r.get("tick_ms") or {}).get("p50"))} ms, period error p99 '
                f'{_f(r["period_error_ms"].get("p99"))} ms, command→state p99 '
                f'{_f((r.get("command_to_state_ms") or {}).get("p99"))} ms, simulator CPU '
                f'{_f((r.get("cpu_percent") or {}).get("sim"))} %')
    helped = ((asyn.get('rtf_deviation') or 1) < (sync.get('rtf_deviation') or 1)
              and not asyn.get('recorder_lost'))
    verdict = ('it helped' if helped else 'it did not help here (and the recorder lost '
               f'{asyn.get("recorder_lost")} messages): keep the default until it is measured '
               'on a quiet machine')
    return (' Measured (b) at 500 Hz with the recorder: synchronous ' + fig(sync)
            + '; asynchronous ' + fig(asyn) + f' (one run each, same session): {verdict}.')


def _ratio(python: Any, c: Any) -> str:
    p, q = _num(python), _num(c)
    return f'{_f(p / q)}×' if p and q else '–'


def _done_kernel_text(off: dict, prim: dict, prim3: dict) -> str:
    """Item 1 as done: what was built and what it gave, from the measured figures."""
    py, c = _primitive_kernels(prim)
    c = c or {}
    quad = _case(off, 'quad', 'trot') or {}
    leg = _case(off, 'leg', 'swing') or {}
    qpy, lpy = quad.get('python') or {}, leg.get('python') or {}
    d = quad.get('duration_s')
    c_loop = _med(quad, 'worker_loop_s')
    _, c3 = _primitive_kernels(prim3) if prim3 else ({}, None)
    py3 = _primitive_kernels(prim3)[0] if prim3 else {}
    c3_step, py3_step = (c3 or {}).get('solver_step_us'), py3.get('solver_step_us')
    if not c3:
        q3 = ''
    elif _num(c3_step) is None:
        q3 = (f' For quad3d ({prim3.get("n_states")} states) the C step failed from the '
              f'initial state, motors off: `{str(c3_step)[:160]}`; the Python step from the '
              f'same state {"ran, " + _f(py3_step) + " µs" if _num(py3_step) else "failed too"}.')
    else:
        q3 = (f' For quad3d ({prim3.get("n_states")} states) a step costs {_f(c3_step)} µs '
              f'against {_f(py3_step)} µs ({_ratio(py3_step, c3_step)}).')
    return (
        '**1. The physics loop was interpreted Python — done: it steps in C.** Proposed: C from '
        'the same CSE programs, built with the system `cc`, cached and loaded with ctypes, for '
        'a whole control period with a sparse LU. Done (quad_bg_sim.bondgraph.native): the '
        'generated straight-line Python programs (rhs, Jacobian, bonds, energy) are translated '
        'to C through `ast`, with the same operations in the same order (so both agree to '
        'rounding, which test_native.py checks), compiled with `cc` into the code cache and '
        'loaded with ctypes; `NativeRosenbrock` runs one whole Rosenbrock step per call '
        '(Jacobian, a dense LU with partial pivoting rather than the sparse LU proposed, the '
        'stages), so there is one Python call per physics step, not one per control period. '
        '`Plant(native=True)` is the default; `Plant(native=False)`, `RunConfig(native=False)` '
        'or `QUAD_BG_SIM_NATIVE=0` keep the Python programs, the reference implementation. '
        f'Measured (unprofiled, section 1): for the quad a ros2 step costs '
        f'{_f(c.get("solver_step_us"))} µs in C against {_f(py.get("solver_step_us"))} µs '
        f'({_ratio(py.get("solver_step_us"), c.get("solver_step_us"))}), a whole `Plant.step` '
        f'{_f(c.get("plant_step_us"))} µs against {_f(py.get("plant_step_us"))} µs '
        f'({_ratio(py.get("plant_step_us"), c.get("plant_step_us"))}).{q3} The quad trot '
        f'loop runs at RTF {_f(d / c_loop if c_loop and d else None)} against '
        f'{_f(qpy.get("rtf_loop"))} on the Python programs ({_f(qpy.get("speedup_loop"))}×; '
        f'the time in `Plant.step` alone {_f(qpy.get("speedup_step"))}×), the leg '
        f'{_f(lpy.get("speedup_loop"))}× ({_f(lpy.get("speedup_step"))}× in the step). The '
        'loop gains less than the step because the Python around the kernel is unchanged '
        '(below).\n')


def _done_powers_text(off: dict, prim: dict, py3: dict, c3: dict | None) -> str:
    """Item 2 as done, from the measured figures."""
    py, c = _primitive_kernels(prim)
    c = c or {}
    quad = _case(off, 'quad', 'trot') or {}
    record = _us_per_period(quad, quad, 'record_s') if quad else None
    calls = [_num(c.get(k)) for k in ('energy_us', 'group_powers_us', 'bound_bonds_us')]
    kernel_calls = sum(calls) if all(v is not None for v in calls) else None
    q3 = (f', quad3d {_f((c3 or {}).get("group_powers_us"))} µs against '
          f'{_f(py3.get("powers_us"))} µs' if c3 else '')
    return (
        '**2. Energy bookkeeping evaluated every bond in Python — done: one C call.** Proposed: '
        'a generated group-powers program. Done as `BoundKernel.group_powers`: the C bond '
        'program and the power matrix’s sparse weighting of the e·f products in one call, '
        'once per physics step (and once after each `set_currents`): '
        f'{_f(c.get("group_powers_us"))} µs against `Derived.powers`’ '
        f'{_f(py.get("powers_us"))} µs for the quad '
        f'({_ratio(py.get("powers_us"), c.get("group_powers_us"))}){q3}. The plant’s bond '
        'values, stored energy and power-balance residual come from the kernel too. The record '
        'still makes three kernel calls per sample (stored energy, residual, traction: '
        f'{_f(kernel_calls)} µs together), so merging them is no longer worth much: record '
        f'sampling costs {_f(record)} µs per control period, nearly all of it the Python '
        'around those calls (numpy row writes, the body state, stance and slip per leg).\n')


def _bound_text(off: dict, profile: dict, prim: dict) -> str:
    """Say what bounds the offline RTF now, with measured shares, and what comes next."""
    quad = _case(off, 'quad', 'trot')
    if not quad:
        return ''
    _, c = _primitive_kernels(prim)
    c = c or {}
    period = _period(quad)
    n_sub = int(round(period / 1e-3))
    loop = _us_per_period(quad, quad, 'worker_loop_s')
    step = _us_per_period(quad, quad, 'step_s')
    control = _us_per_period(quad, quad, 'control_s')
    record = _us_per_period(quad, quad, 'record_s')
    if None in (loop, step, control, record) or not loop:
        return ''
    rest = loop - step - control - record
    solver, powers, plant = (_num(c.get(k)) for k in ('solver_step_us', 'group_powers_us',
                                                      'plant_step_us'))
    overhead = plant - solver - powers if None not in (solver, powers, plant) else None
    servo, gait = (_share(profile, k) for k in ('servo_currents', 'gait_reference'))
    split = (f'; the profile splits it servo {_f(100 * servo / (servo + gait), 2)} %, gait '
             f'schedule {_f(100 * gait / (servo + gait), 2)} %' if servo and gait else '')
    kernel_only = n_sub * (solver + powers) if None not in (solver, powers) else None
    kernel_rtf = period * 1e6 / kernel_only if kernel_only else None
    n = prim['n_states']

    def pct(v: float) -> str:
        return f'{100 * v / loop:.0f} %'

    target = period * 1e6 / 200.0
    return (
        '**Next: the Python around the kernel bounds the offline RTF (the first two '
        f'targets).** Per {_f(period * 1e3)} ms control period of the quad trot (unprofiled, '
        f'`bench.worker` on the C kernel, section 1) the loop takes {_f(loop)} µs (RTF '
        f'{_f(period * 1e6 / loop)}): `Plant.step` {_f(step)} µs ({pct(step)}), the controller '
        f'{_f(control)} µs ({pct(control)}{split}), record sampling {_f(record)} µs '
        f'({pct(record)}) and the rest of the loop (joint readings, `set_currents`) '
        f'{_f(rest)} µs ({pct(rest)}). Of one physics step’s {_f(plant)} µs the C step is '
        f'{_f(solver)} µs and the group powers {_f(powers)} µs: {_f(overhead)} µs is '
        '`Plant.step`’s own Python (the step loop, the floating-point error state, each '
        'leg’s contact hysteresis, the energy integration in numpy). RTF 200 allows '
        f'{_f(target)} µs per control period for all of it; the {n_sub} C steps and group '
        f'powers alone take {_f(kernel_only)} µs (RTF {_f(kernel_rtf)}). '
        '*Proposals:* (a) one C call per control period: the physics steps with the contact '
        'hysteresis and the energy integration in the runtime, and in the same call the servo '
        '(a PD law and current limits per joint) and the gait schedule (its piecewise '
        'reference, tabulated by the controller in Python once per gait), so the Python per '
        'period is that call and the record; (b) the record filled from arrays that call '
        'writes (stored energy, residual, traction, body state), or sampled less often than '
        'every control period where a run does not need it; (c) for the step itself, a sparse '
        'LU with its pattern and pivoting order fixed at generation (the quad Jacobian has '
        f'{prim["jacobian_nonzeros"]} non-zeros of {n ** 2}, where the dense LU does about '
        f'n³/3 = {_f(n ** 3 / 3)} multiply-adds per step). (a) and (b) bound the loop by the '
        'kernel figure above; RTF 200 needs the step itself faster, (c).\n')


def proposals_section(results: dict[str, dict | None]) -> str:
    """Hot spots and what to do about them, with the measured figures they rest on."""
    off = results.get('offline') or {}
    growth = results.get('growth') or {}
    bgt = (results.get('bgt') or {}).get('couplings', {}).get('thesis', {})
    rt = results.get('realtime') or {}
    prof = {(p['model'], p['gait']): p for p in off.get('profiles', []) if not p.get('error')}
    quad = prof.get(('quad', 'trot'), {})
    q3 = prof.get(('quad3d', 'stand'), {})
    prim = quad.get('primitives', {})
    prim3 = q3.get('primitives', {})
    out = ['## Hot spots and proposals\n']
    py3, c3 = _primitive_kernels(prim3) if prim3 else ({}, None)
    if prim:
        out += [t for t in (_done_kernel_text(off, prim, prim3),
                            _done_powers_text(off, prim, py3, c3), _bound_text(off, quad, prim))
                if t]
    cold = {c['model']: c for c in off.get('cold', [])}
    derive = {m['model']: m.get('derive_s') for m in growth.get('models', [])}
    build = {m['model']: m.get('c_build_s') for m in growth.get('models', [])}
    if cold:
        q = cold.get('quad') or next(iter(cold.values()))
        built = ', '.join(f'{k} {_f(v)} s' for k, v in build.items() if v is not None)
        c_build = (f' Cold, the C kernel’s build adds {built} (section 5); it is cached with '
                   'the generated code.' if built else '')
        if _warm_skips_derive(off, growth):
            out.append(
                '**3. Start-up re-derived the equations every time — addressed.** A warm start '
                'now loads the generated code from the cache without deriving: warm set-up '
                f'{_f(_med(q, "setup_warm_s"))} s for the {q["model"]}, against '
                f'{_f(derive.get(q["model"]))} s for `derive` alone; warm start-up '
                f'{_f(_med(q, "startup_warm_s"))} s, of which import '
                f'{_f(_med(q, "import_s"))} s (numpy, scipy, sympy and the packages: importing '
                'sympy lazily, only where the cache misses, is what is left of the proposal).'
                + (f' Cold, quad3d’s set-up is '
                   f'{_f(_med(cold["quad3d"], "setup_cold_s"))} s (its Jacobian program, sympy '
                   'CSE of the 3D kinematics).' if 'quad3d' in cold else '')
                + f'{c_build}\n')
        else:
            out.append(
                '**3. Start-up re-derives the equations every time.** The cache holds generated '
                'code only, so a warm start still imports sympy and runs `derive` '
                f'({_f(derive.get("quad"))} s for the quad, {_f(derive.get("quad3d"))} s for '
                f'quad3d): warm start-up {_f(_med(q, "startup_warm_s"))} s, of which import '
                f'{_f(_med(q, "import_s"))} s, for a {_f(_med(q, "setup_warm_s"))} s set-up. '
                f'Cold, quad3d’s generation adds '
                f'{_f(_med(cold.get("quad3d", {}), "setup_cold_s"))} s (its Jacobian program, '
                f'sympy CSE of the 3D kinematics).{c_build} *Proposal:* store with the '
                'generated code what `Plant` needs of the `StateEquations` (state, input and '
                'parameter names, initial values, the power matrix), keyed by the structure key '
                '(it can be computed from the graph before deriving), and import sympy lazily: '
                'a warm start-up becomes the numpy/scipy import plus reading one JSON file and '
                'loading one shared object, about 0.3 s.\n')
    if bgt.get('ratio_warm'):
        bgt_date = ((results.get('bgt') or {}).get('date') or '?')[:10]
        out.append(
            f'**4. Against BondGraphTools ({_f(bgt["ratio_warm"])}×, target 20×).** For 10 s of '
            f'the leg ours spends {_f(_med(bgt, "ours_import_s"))} s importing, '
            f'{_f(_med(bgt, "ours_setup_s"))} s setting up (model, code from the cache or '
            f'derived and generated, kernel, plant) and {_f(_med(bgt, "ours_loop_s"))} s '
            f'simulating (run {bgt_date}); BondGraphTools '
            f'{_f(_med(bgt, "bgt_import_s"))} s, {_f(_med(bgt, "bgt_derive_s"))} s and '
            f'{_f(_med(bgt, "bgt_simulate_s"))} s. End to end ours is dominated by start-up: '
            'the loop is now on the C kernel (item 1), so what is left is the imports and the '
            'set-up: proposal 3 (no derive and no sympy import when warm) first, then scipy '
            'imported only for the reference methods (the C step needs no LAPACK; today '
            'integrate.py imports scipy at the top); 20× '
            'needs the whole process under about 0.2 s, which only both together reach. Both '
            'tools integrate the thesis’ 1e8 / 1e7 couplings without trouble and agree; '
            'neither gets slower with them (the soft 1e3 / 1e2 run costs the same): ours is '
            'L-stable at a fixed step, IDA is variable-order BDF.\n')
    acc = results.get('accuracy') or {}
    for c in acc.get('cases', []):
        if c['model'] != 'quad':
            continue
        rows = {(x['method'], x['step']): x for x in c['rows']}
        steps = sorted({x['step'] for x in c['rows']}, reverse=True)

        def orders(method: str) -> str:
            errs = [rows[(method, h)]['theta_max_rad'] for h in steps if (method, h) in rows]
            return ', '.join(f'{math.log2(a / b):.1f}' for a, b in zip(errs, errs[1:])
                             if a and b)

        tau = (c.get('time_scales') or {}).get('friction_relaxation_s')
        eq = c.get('equal_accuracy') or {}
        ours, same, coarse = (eq.get(k) or {}
                              for k in ('ours', 'radau_same_grid', 'radau_2ms_grid'))
        out.append(
            '**5. The quad needs 0.25 ms steps for 1e-4 rad.** '
            'Halving h from 2 ms down, the observed orders of the joint error are '
            f'{orders("ros2")} (ros2) and {orders("rodas3")} (rodas3): the methods reach '
            'their orders 2 and 3 only below about 0.5 ms (the leg has them from 2 ms on). '
            + (f'The time scale that sets this is the stance feet’s regularised friction: '
               f'the body’s sliding relaxes with v_reg / (μ_f g) = {_f(tau * 1e3)} ms '
               f'(v_reg = {_f(c["time_scales"].get("v_reg"))} m/s, '
               'config/planar_contact.yaml), and a step must be well below it. ' if tau else '')
            + 'The largest error is made in the first ~10 ms (the servo’s first currents on a '
            'plant at rest, which sets the feet sliding). '
            + (f'At equal accuracy our cheapest is {ours.get("method")} at '
               f'{_f(ours["step"] * 1e3)} ms; Radau on that grid costs '
               f'{_f(same.get("ratio_vs_ours"))}× as much, Radau restarted once per 2 ms '
               f'control period {_f(coarse.get("ratio_vs_ours"))}× ours, its adaptive '
               'sub-steps resolving the fast sliding only where it happens. '
               if ours.get('step') else 'None of our steps reached 1e-4 rad in this run. ')
            + _sensitivity_text(acc) +
            '*Proposals:* (a) if the contact model allows, raise v_reg (sticking then creeps '
            'at up to v_reg under full load, a modelling decision for MODEL.md §8); '
            '(b) or keep v_reg and run rodas3 at 0.25 ms (the cost measured above, fixed and '
            'predictable, unlike Radau’s); (c) start the plant from a consistent state '
            '(momenta from the '
            'gait’s initial rates, the first currents ramped) to remove the start-up '
            'transient. Re-measure with `python -m bench accuracy`.\n')
    runs = [r for r in rt.get('runs', []) if not r.get('error')]
    rt_date = (rt.get('date') or '?')[:10]
    if runs:
        worst = max(runs, key=lambda r: r.get('rtf_deviation') or 0)
        ticks = [(r['rate_hz'], (r.get('tick_ms') or {}).get('p50')) for r in runs
                 if not r['recorder'] and not r['hog']]
        cpu = [(r['rate_hz'], (r.get('cpu_percent') or {}).get('sim')) for r in runs
               if not r['recorder'] and not r['hog']]
        shares = (load_results('sim_profile') or {}).get('tick_shares') or {}
        pub = shares.get('publish (SimNode._publish)')
        dds = shares.get('Fast DDS write (DataWriterImpl::write_w_timestamp)')
        phys = shares.get('physics (Plant.step)')
        profile = (f' In the tick, publishing takes {_pct(pub)} (of which Fast DDS’s '
                   f'synchronous write through the shared-memory transport, waking each '
                   f'subscriber, {_pct(dds)}) and the physics {_pct(phys)} (py-spy, section 4).'
                   if pub is not None else '')
        out.append(
            '**6. Real time.** The simulator’s tick (step, publish six state topics) costs '
            + ', '.join(f'{_f(t)} ms at {_f(h)} Hz' for h, t in ticks if t is not None)
            + ' (median) and the node takes '
            + ', '.join(f'{_f(c)} % of a core at {_f(h)} Hz' for h, c in cpu if c is not None)
            + f'.{profile} When a tick is more than 50 ms late the simulator re-anchors its '
            'deadlines (by design: no burst of states), and each re-anchoring is simulated time '
            'lost: that is where the RTF deficit comes from (worst here: '
            f'{_f(worst.get("overruns"))} re-anchorings, RTF '
            f'{_f(worst.get("achieved_rtf"), 4)} at {_f(worst["rate_hz"])} Hz, recorder '
            f'{"on" if worst["recorder"] else "off"}, hog {"on" if worst["hog"] else "off"}). '
            'Ticks are that late when the physics thread does not get a core: on this 2-core '
            'machine the simulator, the gait node and the recorder (each a Python process with '
            'executor threads of its own, sharing its GIL with the physics thread) compete '
            'with each other and with whatever else runs. *Proposals:* (a) publish less per '
            'tick: `energy`, `motor_power` and `foot_contacts` are monitoring data, 50 Hz is '
            'plenty, which removes half the DDS writes; (b) letting Fast DDS send from its own '
            'thread (`RMW_FASTRTPS_PUBLICATION_MODE=ASYNCHRONOUS` in the nodes’ environment) '
            'leaves the physics thread only the queueing; (c) the physics now steps on the C '
            f'kernel (item 1; the figures of section 4 are from {rt_date}, re-measure with '
            '`python -m bench realtime`): what remains of it per tick is the Python around '
            'the kernel, as offline (the proposals after item 2); (d) run the '
            'physics thread at a real-time priority (`SCHED_FIFO` through '
            '`os.sched_setscheduler`, where permitted) and pin the simulator to one core, the '
            'other nodes to the other, so no other process delays a tick past the 50 ms '
            're-anchoring bound.'
            + _async_comparison(runs) + '\n')
    ex8 = growth.get('exponents_from_8_links', {})
    if ex8:
        chain = growth.get('chain', [])
        big = chain[-1] if chain else {}
        models = {m.get('model'): m for m in growth.get('models', [])}
        builds = ', '.join(f'{k} {_f(m.get("c_build_s"))} s' for k, m in models.items()
                           if m.get('c_build_s') is not None)
        out.append(
            '**7. Growth.** From 8 links on, derive grows with exponent '
            f'{_f(ex8.get("derive_s"), 2)}, generation {_f(ex8.get("generate_s"), 2)}, the C '
            f'build {_f(ex8.get("c_build_s"), 2)}; the step with {_f(ex8.get("step_s"), 2)} on '
            f'the Python programs and {_f(ex8.get("c_step_s"), 2)} on the C kernel, the bond '
            f'evaluation with {_f(ex8.get("bonds_s"), 2)} and {_f(ex8.get("c_bonds_s"), 2)}, in '
            'the number of states. At the largest size '
            f'({big.get("n_states", "–")} states, {big.get("jacobian_nonzeros", "–")} Jacobian '
            f'non-zeros) a step costs {_f((big.get("step_s") or 0) * 1e6)} µs in Python and '
            f'{_f((big.get("c_step_s") or 0) * 1e6) if big.get("c_step_s") else "–"} µs in C '
            f'({_ratio(big.get("step_s"), big.get("c_step_s"))}): the C kernel removes the '
            'interpreter’s cost per operation, which grows like the programs (linearly), '
            + ('and what is left grows faster than linearly: the dense LU’s n³ takes over '
               if (ex8.get('c_step_s') or 0) > 1.3 else
               'and over these sizes the C step stays close to linear (the dense LU’s n³ is '
               'still a small part of it) ')
            + '(the sparse LU of the proposals after item 2 keeps it linear: the chain’s '
            'Jacobian is banded). The C '
            f'build ({builds}) is paid once per model structure (cached). quad3d’s generation '
            'time is the 3D kinematics’ expression size, not its state count.\n')
    return '\n'.join(out)


__all__ = ['render', 'write_report']
