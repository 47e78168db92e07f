"""``sweep``: run a study file's design points through the offline runner, on every core."""

import argparse
from functools import partial
import json
import math
import os
from pathlib import Path
import sys
import time

from .common import fail, guarded, OneLineParser

PROG = 'sweep'


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a whole number, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected at least 1, got {value}')
    return value


def _parser() -> OneLineParser:
    p = OneLineParser(
        prog=PROG,
        description='Run the design points of a study file (docs/studies.md) through the offline '
                    'runner: one row per run (inputs, metrics, wall time, git commit, error) in '
                    'DIR/results.csv and DIR/results.parquet, written as the runs finish.')
    p.add_argument('study', metavar='STUDY.yaml', help='the study file')
    p.add_argument('--out', required=True, metavar='DIR',
                   help='output folder: results.csv, results.parquet, study.yaml, summary.json')
    p.add_argument('--backend', default='local', choices=('local', 'ray'),
                   help='local: a process pool on this machine (default); ray: a Ray cluster '
                        '(--address or RAY_ADDRESS, or --ray-local)')
    p.add_argument('--workers', type=_positive_int, metavar='N',
                   help='processes (local) or concurrent tasks (ray); default: every core')
    p.add_argument('--address', metavar='ADDR', help='the Ray cluster (--backend ray)')
    p.add_argument('--ray-local', action='store_true',
                   help='with --backend ray and no address: start a private Ray on this machine '
                        '(127.0.0.1, no dashboard), stopped at the end')
    p.add_argument('--resume', action='store_true',
                   help='continue the results in DIR: run only the points not yet there')
    p.add_argument('--chunk-size', type=_positive_int, metavar='K',
                   help='runs per task (default: about four tasks per worker, at most 16 runs)')
    p.add_argument('--plot', action='store_true', help='write the plots into DIR/plots/')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def _backend(args: argparse.Namespace):
    if args.backend == 'local':
        from ..sweep.backends import LocalBackend
        return LocalBackend(args.workers)
    try:
        from ..sweep.ray_backend import RayBackend
    except ImportError as exc:
        fail(PROG, f'--backend ray: Ray is not available ({exc}); pip install ray, or use '
                   '--backend local')
    try:
        return RayBackend(address=args.address, start_local=args.ray_local,
                          workers=args.workers)
    except Exception as exc:  # noqa: B902 - any failure to connect is the user's one line
        fail(PROG, f'--backend ray: {" ".join(str(exc).split()) or type(exc).__name__}')


def _check_out(out: Path, study, resume: bool) -> None:
    from ..sweep.results import CSV_NAME, done_indices
    if out.exists() and not out.is_dir():
        raise ValueError(f'--out: {out} is a file, not a folder')
    if not resume and out.is_dir() and done_indices(out):
        raise ValueError(f'--out: {out} already holds results ({CSV_NAME}): --resume to '
                         'continue them, or another folder')
    copy = out / 'study.yaml'
    if resume and copy.exists():
        try:
            same = copy.read_text() == study.text
        except (OSError, UnicodeDecodeError):
            same = False
        if not same:
            raise ValueError(f'--resume: {copy} is not the study {study.path} (the results in '
                             f'{out} are of another study or version of it)')
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / '.sweep-write-probe'
        probe.write_text('')
        probe.unlink()
    except OSError as exc:
        raise ValueError(f'--out: cannot write {out} ({exc.strerror or exc})') from None


def _stats(study, rows: list[dict]) -> dict:
    """
    Return per metric: min, mean, sd, max over the rows, and each parameter's rank correlation.

    The rank correlation is Spearman's (ties in arbitrary order), None where either is constant.
    """
    import numpy as np
    out = {}
    for metric in study.metrics:
        ok = [r for r in rows if r.get(metric) is not None and math.isfinite(float(r[metric]))]
        if not ok:
            continue
        values = np.array([float(r[metric]) for r in ok])
        entry = {'min': float(values.min()), 'mean': float(values.mean()),
                 'sd': float(values.std()), 'max': float(values.max()), 'n': len(ok)}
        ranks = {}
        for name in study.parameter_names:
            x = np.array([float(r[name]) for r in ok])
            if len(ok) < 3 or np.ptp(x) == 0 or np.ptp(values) == 0:
                ranks[name] = None
                continue
            rx = np.argsort(np.argsort(x)).astype(float)
            ry = np.argsort(np.argsort(values)).astype(float)
            ranks[name] = float(np.corrcoef(rx, ry)[0, 1])
        entry['spearman'] = ranks
        out[metric] = entry
    return out


def summarise(study, rows: list[dict], wall: float, workers: int, backend: str,
              chunk_size: int) -> dict:
    """Return summary.json: counts, throughput, per-metric statistics (per gait), the best."""
    from ..sweep.study import objective_value
    from ..sweep.worker import git_commit
    ok = [r for r in rows if not r.get('error')]
    failed = [r for r in rows if r.get('error')]
    out = {
        'study': study.name, 'file': study.path, 'model': study.model, 'gaits': study.gaits,
        'duration_s': study.duration, 'design': study.design,
        'parameters': list(study.parameter_names), 'points': len(rows), 'ok': len(ok),
        'failed': len(failed), 'wall_s': wall, 'backend': backend, 'workers': workers,
        'chunk_size': chunk_size, 'git_commit': git_commit(), 'metrics': _stats(study, ok),
        'errors': [{'index': r['index'], 'error': r['error']} for r in failed[:20]],
    }
    if len(study.gaits) > 1:
        out['by_gait'] = {g: _stats(study, [r for r in ok if r['gait'] == g])
                          for g in study.gaits}
    if study.objective is not None:
        scored = [(objective_value(study, r), r) for r in ok]
        scored = [(v, r) for v, r in scored if v is not None]
        if scored:
            pick = max if study.objective.sense == 'maximise' else min
            value, best = pick(scored, key=lambda vr: vr[0])
            out['best'] = {'objective': study.objective.describe(), 'value': value,
                           'index': best['index'], 'gait': best['gait'],
                           'parameters': {n: best[n] for n in study.parameter_names}}
    return out


def _run(backend, study, todo: list, size: int, writer, total: int, quiet: bool) -> str | None:
    """Run the chunks, writing each as it finishes; return why it stopped early, or None."""
    from ..sweep.backends import chunked
    from ..sweep.worker import run_chunk
    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm
        try:
            terminal = os.get_terminal_size(sys.stderr.fileno())
        except OSError:
            terminal = os.terminal_size((0, 0))
        # A terminal that reports no size (a bare pty) would hide the bar: assume 80 x 24.
        fixed = {} if terminal.columns > 0 and terminal.lines > 0 else {'ncols': 80, 'nrows': 24}
        bar = tqdm(total=total, initial=total - len(todo), unit='run', desc=study.name,
                   file=sys.stderr, dynamic_ncols=not fixed, smoothing=0.1, **fixed)
    failed = 0
    try:
        for rows in backend.imap_unordered(partial(run_chunk, study), chunked(todo, size)):
            writer.write(rows)
            failed += sum(1 for r in rows if r['error'])
            if bar is not None:
                bar.update(len(rows))
                if failed:
                    bar.set_postfix(failed=failed)
    except KeyboardInterrupt:
        return 'interrupted'
    except Exception as exc:  # noqa: B902 - a dead worker: keep the rows, say how to go on
        from concurrent.futures.process import BrokenProcessPool
        if not isinstance(exc, BrokenProcessPool):
            raise
        return f'a worker process died ({exc})'
    finally:
        if bar is not None:
            bar.close()
    return None


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> int:
        from ..sweep.backends import default_chunk_size
        from ..sweep.results import read_results, ResultsWriter
        from ..sweep.study import design_points, load_study
        from ..sweep.worker import columns, prepare
        if args.backend == 'local' and args.address:
            fail(PROG, '--address is for --backend ray')
        study = load_study(args.study)
        out = Path(args.out)
        _check_out(out, study, args.resume)
        points = design_points(study)
        # The kernel is compiled into the code cache once, here, before any worker starts.
        prepare(study)
        backend = _backend(args)
        workers = getattr(backend, 'workers', args.workers or 1)
        try:
            writer = ResultsWriter(out, columns(study), resume=args.resume)
            copy = out / 'study.yaml'
            if not args.resume or not copy.exists():
                copy.write_text(study.text)
            todo = [(i, p) for i, p in enumerate(points) if i not in writer.done]
            size = args.chunk_size or default_chunk_size(len(todo), workers)
            start = time.perf_counter()
            interrupted = _run(backend, study, todo, size, writer, len(points), args.quiet)
        finally:
            backend.close()
        wall = time.perf_counter() - start
        writer.close()
        if interrupted:
            print(f'{PROG}: {interrupted}: {len(writer.done)} of {len(points)} rows kept in '
                  f'{out}; --resume runs the rest', file=sys.stderr)
            return 130 if interrupted == 'interrupted' else 1
        rows = read_results(out)
        summary = summarise(study, rows, wall, workers, getattr(backend, 'name', args.backend),
                            size)
        ran = len(todo)
        summary['ran_now'] = ran
        summary['runs_per_minute'] = ran / wall * 60 if wall > 0 and ran else None
        if args.plot:
            from ..sweep.plots import write_plots
            summary['plots'] = [str(p) for p in write_plots(study, rows, out / 'plots')]
        (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
        rate = f", {summary['runs_per_minute']:.1f} runs/min" if summary['runs_per_minute'] \
            else ''
        print(f'{PROG}: {len(rows)} rows ({summary["failed"]} failed; {ran} run now in '
              f'{wall:.1f} s{rate} on {workers} workers): {out / "results.parquet"}')
        return 0

    return guarded(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
