"""
``optimise``: Optuna over a study file's parameters, for the study's ``objective:``.

The study file is the one ``sweep`` reads (quad_bg_sim.sweep.study); its ``parameters`` are the
search space (a list: its values; a range or a distribution: the interval between its ends, on
a log scale where the axis is) and ``objective`` what is maximised or minimised (a metric or a
weighted blend of metrics, e.g. ``{maximise: distance_per_joule_m_per_J}``).

How the trials run: the driver asks Optuna for a batch of trials (``--batch``, default 4 per
worker), runs them as one sweep through the backend (``--backend local``: a process pool;
``ray``: Ray tasks, chunked, with backpressure) and tells Optuna each result as it finishes,
then asks for the next batch. Only the driver talks to the storage, so Ray workers on other
machines need no access to it, and a seeded run with the same batch size asks the same
trials whichever backend runs them. The storage (``--storage``, default an SQLite file in
``--out``; a path ending in ``.log`` is an Optuna journal file) is shared: several ``optimise``
processes given the same storage and study name work on one study, each adding its
``--trials``, and each sees every trial the others finished when it asks.

At the end it reports the best trial of the whole study, the nominal gait (the study's point
with every parameter at its default: no setting but the study's ``fixed`` ones) and the
improvement over it, and re-runs the best point through the installed ``simulate`` to confirm
its metrics bit for bit.
"""

import argparse
import functools
import json
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Any
import warnings

from .common import check_writable, fail, guarded, OneLineParser

BACKENDS = ('local', 'ray')
# Tries at opening an SQL storage that another process is creating.
STORAGE_ATTEMPTS = 8
# Metrics that depend on the machine, not on the run: left out of the confirmation.
WALL_METRICS = ('wall_s', 'rtf')


def _parser() -> OneLineParser:
    p = OneLineParser(
        prog='optimise',
        description="Search a study file's parameters with Optuna for its objective, report "
                    'the best point against the nominal gait and confirm it with simulate.')
    p.add_argument('study', metavar='STUDY.yaml', help='study file (docs/studies.md)')
    p.add_argument('--trials', type=int, default=50, help='trials this process adds (50)')
    p.add_argument('--out', metavar='DIR', help='output folder (default optimise_<study name>)')
    p.add_argument('--storage', metavar='URL',
                   help='Optuna storage shared by every process on the study: an SQLAlchemy '
                        'URL (sqlite:///FILE.db, postgresql://...) or a journal file (*.log); '
                        'default sqlite:///DIR/study.db')
    p.add_argument('--study-name', help="the study's name in the storage (default: the study "
                                        "file's name)")
    p.add_argument('--seed', type=int, help="the sampler's seed (default: the study's seed)")
    p.add_argument('--backend', default='local', choices=BACKENDS,
                   help='local: a process pool on this machine (default); ray: Ray tasks')
    p.add_argument('--workers', type=int, help='processes (local) or CPUs (ray); default all')
    p.add_argument('--batch', type=int,
                   help='trials asked at once and run in parallel (default 4 per worker)')
    p.add_argument('--address', metavar='HOST:PORT',
                   help='Ray cluster to use (default RAY_ADDRESS); with --backend ray')
    p.add_argument('--ray-local', action='store_true',
                   help='with --backend ray and no address: start a private Ray on this '
                        'machine (127.0.0.1, no dashboard), stopped at the end')
    p.add_argument('--no-confirm', action='store_true',
                   help='skip the re-run of the best point through simulate')
    p.add_argument('--json', action='store_true', help='print the report as one JSON object')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return p


def _check_args(args: argparse.Namespace) -> None:
    for name in ('trials', 'workers', 'batch'):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ValueError(f'--{name} must be at least 1, got {value}')
    if args.backend != 'ray' and (args.address or args.ray_local):
        raise ValueError('--address and --ray-local need --backend ray')


def _import_optuna():
    try:
        import optuna
    except ImportError:
        raise ValueError('optuna is not installed (pip install optuna==5.1.0)') from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings('ignore', category=optuna.exceptions.ExperimentalWarning)
    return optuna


def make_storage(url: str):
    """
    Return the Optuna storage of ``--storage``: an SQLAlchemy URL, or a journal file (*.log).

    SQLite waits up to 60 s for another process's lock (several processes on one study).

    :raises ValueError: one line naming the storage.
    """
    optuna = _import_optuna()
    try:
        if '://' not in url:
            if not url.endswith(('.log', '.journal')):
                raise ValueError('expected an SQLAlchemy URL (sqlite:///FILE.db) or a journal '
                                 'file ending in .log')
            check_writable(url, '--storage')
            from optuna.storages.journal import JournalFileBackend
            return optuna.storages.JournalStorage(JournalFileBackend(url))
        if url.startswith('sqlite:///'):
            check_writable(url[len('sqlite:///'):], '--storage')
        kwargs = {'connect_args': {'timeout': 60}} if url.startswith('sqlite') else {}
        # Two processes creating a new storage's tables at once: the second one's schema
        # insert collides with the first's (IntegrityError); the tables exist a moment later.
        for attempt in range(STORAGE_ATTEMPTS):
            try:
                return optuna.storages.RDBStorage(url, engine_kwargs=kwargs)
            except Exception as exc:  # noqa: B902 - SQLAlchemy's errors, retried or one line
                if type(exc).__name__ not in ('IntegrityError', 'OperationalError') \
                        or attempt == STORAGE_ATTEMPTS - 1:
                    raise
                time.sleep(0.2 * (attempt + 1))
    except ValueError as exc:
        message = str(exc)
        raise ValueError(message if message.startswith('--storage')
                         else f'--storage {url}: {message}') from None
    except Exception as exc:  # noqa: B902 - SQLAlchemy's and the drivers' errors: one line
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ValueError(f'--storage {url}: {first}') from None


def distributions(study) -> dict[str, Any]:
    """Return the search space: a list's values (categorical), else the axis's interval."""
    optuna = _import_optuna()
    from ..sweep.study import parameter_bounds
    bounds = parameter_bounds(study)
    out = {}
    for axis in study.parameters:
        if axis.kind == 'values':
            out[axis.name] = optuna.distributions.CategoricalDistribution(
                tuple(dict.fromkeys(float(v) for v in axis.values)))
        else:
            low, high = bounds[axis.name]
            out[axis.name] = optuna.distributions.FloatDistribution(low, high, log=axis.log)
    return out


def make_backend(args: argparse.Namespace):
    """Return the backend of ``--backend`` (the caller enters it)."""
    if args.backend == 'ray':
        from ..sweep.ray_backend import RayBackend
        return RayBackend(address=args.address, start_local=args.ray_local,
                          workers=args.workers)
    from ..sweep.backends import LocalBackend
    return LocalBackend(args.workers)


def nominal_row(study) -> dict[str, Any]:
    """Run the nominal gait (no setting but the study's fixed ones); its metric columns."""
    from ..runner import run_streamed
    from ..sweep.worker import point_config, run_metrics
    start = time.perf_counter()
    _, metrics = run_streamed(point_config(study, {}))
    values = run_metrics(metrics)
    row = {name: values.get(name) for name in study.metrics}
    row.update(wall_s=time.perf_counter() - start, error='')
    return row


def simulate_command(study, point: dict[str, Any]) -> list[str]:
    """Return the ``simulate`` command line of one point (values as repr: exact floats)."""
    from ..sweep.study import GAIT_COLUMN, point_settings
    cmd = simulate_executable() + [
        '--model', study.model, '--gait', str(point.get(GAIT_COLUMN, study.gait)),
        '--duration', repr(study.duration), '--step', repr(study.physics_step),
        '--control-period', repr(study.control_period), '--json', '--quiet',
        '--record-duration', '0']
    if study.method:
        cmd += ['--method', study.method]
    settings = point_settings(study, point)
    if settings:
        cmd += ['--set'] + [f'{k}={float(v)!r}' for k, v in settings.items()]
    if study.mirrored:
        cmd.append('--mirrored')
    if study.cmd_vel_file:
        cmd += ['--cmd-vel', study.cmd_vel_file]
    cmd += ['--heading-hold', study.heading_hold]
    return cmd


def simulate_executable() -> list[str]:
    """Return the installed ``simulate`` (lib/quad_bg_sim/simulate of an ament prefix)."""
    here = Path(__file__).resolve()
    candidates = [parent / 'quad_bg_sim' / 'simulate' for parent in here.parents
                  if parent.name == 'lib']
    candidates += [Path(prefix) / 'lib' / 'quad_bg_sim' / 'simulate'
                   for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                   if prefix]
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    found = shutil.which('simulate')
    return [found] if found else [sys.executable, '-m', 'quad_bg_sim.cli.simulate']


def confirm(study, point: dict[str, Any], row: dict[str, Any]) -> dict[str, Any]:
    """
    Re-run ``point`` through ``simulate`` and compare every metric column with ``row``.

    :returns: the command, whether every metric is identical, and the ones that differ.
    """
    from ..sweep.worker import run_metrics
    cmd = simulate_command(study, point)
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    shown = ' '.join(['simulate'] + cmd[len(simulate_executable()):])
    if result.returncode != 0:
        lines = result.stderr.strip().splitlines() or [f'exit {result.returncode}']
        return {'command': shown, 'identical': False, 'error': lines[-1]}
    lines = [ln for ln in result.stdout.splitlines() if ln.strip()]
    values = run_metrics(json.loads(lines[-1]))
    differ = {}
    for name in study.metrics:
        if name in WALL_METRICS:
            continue
        a, b = row.get(name), values.get(name)
        same = a == b or (isinstance(a, float) and isinstance(b, float)
                          and math.isnan(a) and math.isnan(b))
        if not same:
            differ[name] = {'optimise': a, 'simulate': b}
    return {'command': shown, 'identical': not differ, 'differ': differ}


def _improvement(sense: str, best: float, nominal: float | None) -> dict[str, Any]:
    if nominal is None:
        return {'absolute': None, 'relative': None}
    gain = best - nominal if sense == 'maximise' else nominal - best
    return {'absolute': gain, 'relative': gain / abs(nominal) if nominal else None}


class _Progress:
    """``optimise: 12/50 trials, 0 failed, best 1.234, 3.1 trials/s`` on stderr."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total, self.quiet, self.done, self.start = total, quiet, 0, time.perf_counter()

    def update(self, failed: int, best: float | None) -> None:
        self.done += 1
        if self.quiet:
            return
        rate = self.done / max(time.perf_counter() - self.start, 1e-9)
        eta = (self.total - self.done) / rate
        shown = '–' if best is None else f'{best:.6g}'
        print(f'\roptimise: {self.done}/{self.total} trials, {failed} failed, best {shown}, '
              f'{rate * 60:.0f} trials/min, ETA {eta:.0f} s  ', end='', file=sys.stderr,
              flush=True)

    def close(self) -> None:
        if not self.quiet and self.done:
            print(file=sys.stderr)


def optimise(args: argparse.Namespace) -> dict[str, Any]:
    """Run the trials of ``args`` and return the report (see the module docstring)."""
    from ..sweep.study import load_study, objective_value
    from ..sweep.worker import prepare, run_chunk
    from ..sweep.backends import chunked
    _check_args(args)
    study = load_study(args.study)
    if study.objective is None:
        raise ValueError(f'{study.path}: objective: missing: optimise needs one, e.g. '
                         'objective: {maximise: distance_per_joule_m_per_J}')
    if len(study.gaits) > 1:
        raise ValueError(f"{study.path}: gait: optimise searches one gait's parameters, the "
                         f"study lists {len(study.gaits)} ({', '.join(study.gaits)})")
    out = Path(args.out or f'optimise_{study.name}')
    check_writable(out / 'best.json', '--out')
    optuna = _import_optuna()
    url = args.storage or f'sqlite:///{(out / "study.db").resolve()}'
    storage = make_storage(url)
    space = distributions(study)
    # The backend first: an unreachable cluster is one line before the study is touched.
    backend = make_backend(args)
    with backend:
        name = args.study_name or study.name
        direction = 'maximize' if study.objective.sense == 'maximise' else 'minimize'
        existing = {s.study_name: s.n_trials for s in optuna.get_all_study_summaries(storage)}
        seed = study.seed if args.seed is None else args.seed
        # A resumed study's sampler starts from another seed: it does not repeat its points.
        sampler = optuna.samplers.TPESampler(seed=seed + existing.get(name, 0))
        ostudy = optuna.create_study(study_name=name, storage=storage, direction=direction,
                                     sampler=sampler, load_if_exists=True)
        if ostudy.direction.name.lower() != direction:
            raise ValueError(f"--storage {url}: study '{name}' there is to "
                             f'{ostudy.direction.name.lower()}, this objective to {direction}')
        prepare(study)
        bar = _Progress(args.trials, args.quiet)
        best_value = None
        failed = 0
        start = time.perf_counter()
        workers = getattr(backend, 'workers', None) or args.workers or 1
        batch = args.batch or 4 * workers
        size = max(1, batch // (2 * workers))
        fn = functools.partial(run_chunk, study)
        left = args.trials
        trials: dict = {}
        try:
            while left > 0:
                trials = {}
                for _ in range(min(batch, left)):
                    trial = ostudy.ask(space)
                    trials[trial.number] = trial
                left -= len(trials)
                points = [(n, dict(t.params)) for n, t in trials.items()]
                for rows in backend.imap_unordered(fn, chunked(points, size)):
                    for row in rows:
                        trial = trials.pop(row['index'])
                        trial.set_user_attr('metrics', {m: row.get(m) for m in study.metrics})
                        value = objective_value(study, row)
                        if value is None:
                            failed += 1
                            trial.set_user_attr('error', row.get('error') or 'no objective value')
                            ostudy.tell(trial, state=optuna.trial.TrialState.FAIL)
                        else:
                            ostudy.tell(trial, value)
                            if best_value is None or (value > best_value
                                                      if direction == 'maximize'
                                                      else value < best_value):
                                best_value = value
                        bar.update(failed, best_value)
        finally:
            # Trials asked but never told (an interrupt, a dead cluster) must not stay RUNNING.
            for trial in trials.values():
                trial.set_user_attr('error', 'not run: optimise stopped')
                ostudy.tell(trial, state=optuna.trial.TrialState.FAIL)
    bar.close()
    elapsed = time.perf_counter() - start
    report = {'study': study.name, 'storage_study': name, 'storage': url,
              'objective': study.objective.describe(), 'direction': direction,
              'seed': seed, 'backend': args.backend, 'workers': workers, 'batch': batch,
              'trials_run': args.trials, 'trials_failed': failed, 'elapsed_s': elapsed,
              'trials_in_study': len(ostudy.trials)}
    complete = [t for t in ostudy.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise ValueError(f'no trial of {name} completed ({failed} failed here): see the '
                         'error user attribute of the trials')
    best = ostudy.best_trial
    best_row = dict(best.user_attrs.get('metrics', {}))
    nominal = nominal_row(study)
    nominal_value = objective_value(study, nominal)
    report.update(best={'trial': best.number, 'params': best.params, 'objective': best.value,
                        'metrics': best_row},
                  nominal={'objective': nominal_value,
                           'metrics': {m: nominal.get(m) for m in study.metrics}},
                  improvement=_improvement(study.objective.sense, best.value, nominal_value))
    if not args.no_confirm:
        report['confirmation'] = confirm(study, dict(best.params), best_row)
    (out / 'best.json').write_text(json.dumps(report, indent=2) + '\n')
    _write_trials(out / 'trials.csv', ostudy, study)
    return report


def _write_trials(path: Path, ostudy, study) -> None:
    import csv
    names = [a.name for a in study.parameters]
    with open(path, 'w', newline='') as fh:
        writer = csv.writer(fh)
        writer.writerow(['number', 'state', 'objective'] + names + list(study.metrics)
                        + ['error'])
        for t in ostudy.trials:
            metrics = t.user_attrs.get('metrics', {})
            writer.writerow([t.number, t.state.name, '' if t.value is None else repr(t.value)]
                            + [repr(t.params[n]) if n in t.params else '' for n in names]
                            + ['' if metrics.get(m) is None else repr(metrics[m])
                               for m in study.metrics] + [t.user_attrs.get('error', '')])


def _print_report(report: dict[str, Any]) -> None:
    best, nominal, gain = report['best'], report['nominal'], report['improvement']
    print(f"optimise: {report['study']}: {report['objective']}, {report['trials_run']} trials "
          f"here ({report['trials_failed']} failed) in {report['elapsed_s']:.1f} s on "
          f"{report['backend']} ({report['workers']} workers, batches of {report['batch']}); "
          f"{report['trials_in_study']} in the study")
    print(f"best: trial {best['trial']}, objective {best['objective']:.6g}")
    for name, value in best['params'].items():
        print(f'  {name} = {value:.6g}')
    if nominal['objective'] is None:
        print('nominal gait: no objective value')
    else:
        rel = gain['relative']
        print(f"nominal gait: objective {nominal['objective']:.6g}; improvement "
              f"{gain['absolute']:+.6g}" + (f' ({100 * rel:+.1f} %)' if rel is not None else ''))
    c = report.get('confirmation')
    if c is not None:
        if c.get('error'):
            print(f"confirmation failed: {c['error']}")
        elif c['identical']:
            print(f"confirmed by simulate, bit-identical metrics: {c['command']}")
        else:
            print(f"simulate disagrees on {', '.join(c['differ'])}: {c['command']}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> int:
        report = optimise(args)
        if args.json:
            print(json.dumps(report))
        else:
            _print_report(report)
        c = report.get('confirmation')
        if c is not None and not c['identical']:
            fail('optimise', 'the best point re-run through simulate does not match: '
                 + (c.get('error') or ', '.join(c['differ'])), 1)
        return 0

    return guarded('optimise', body)


if __name__ == '__main__':
    sys.exit(main())
