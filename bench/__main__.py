"""
``python -m bench [--quick] [SUITE ...]``: run benchmark suites and rewrite docs/benchmarks.md.

Suites (all by default, in this order): offline, accuracy, growth, bgt, realtime, sweep;
``soak`` (30 minutes, ``--minutes``) runs only when named. Each writes
its raw results to bench/results/<suite>.json; the report, docs/benchmarks.md, is then rebuilt
from every results file present, so running a subset updates its own sections and keeps the
others. ``--quick`` (a smoke run) keeps its results and report apart, in bench/results/quick/,
so it never replaces the real figures. ``--report`` only rebuilds the report. ``make bench``
runs them all.
"""

import argparse
import importlib
import sys
import time
import traceback

from bench.common import log, save_results

SUITES = ('offline', 'accuracy', 'growth', 'bgt', 'realtime', 'sweep')
# Suites run only when named.
EXTRA_SUITES = ('soak',)


class _Parser(argparse.ArgumentParser):
    """Errors on one line (no usage block), exit code 2."""

    def error(self, message: str):  # noqa: D102 (argparse hook)
        print(f'{self.prog}: error: {message} (see --help)', file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog='python -m bench', description=__doc__.split('\n')[1])
    p.add_argument('suites', nargs='*', metavar='SUITE',
                   help=f"any of {', '.join(SUITES + EXTRA_SUITES)} (default: all but "
                        f"{', '.join(EXTRA_SUITES)})")
    p.add_argument('--quick', action='store_true',
                   help='shorter runs and one repeat (a smoke run, figures are indicative)')
    p.add_argument('--repeats', type=int, default=None,
                   help='repeats per figure (default 3, 1 with --quick)')
    p.add_argument('--minutes', type=float, default=None,
                   help='length of the soak run (default 30, 2 with --quick)')
    p.add_argument('--report', action='store_true',
                   help='only rebuild the report (of the quick results with --quick)')
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    unknown = [s for s in args.suites if s not in SUITES + EXTRA_SUITES]
    if unknown:
        parser.error(f"unknown suite '{unknown[0]}' (valid: "
                     f"{', '.join(SUITES + EXTRA_SUITES)})")
    if args.minutes is not None and not args.minutes > 0:
        parser.error(f'--minutes must be positive, got {args.minutes}')
    if args.repeats is not None and args.repeats < 1:
        parser.error(f'--repeats must be at least 1, got {args.repeats}')
    suites = ([s for s in SUITES + EXTRA_SUITES if s in args.suites] if args.suites
              else list(SUITES))
    failed: list[str] = []
    if not args.report:
        for suite in suites:
            start = time.perf_counter()
            module = importlib.import_module(f'bench.{suite}')
            try:
                extra = {'minutes': args.minutes} if suite == 'soak' else {}
                data = module.run(quick=args.quick, repeats=args.repeats, **extra)
            except Exception:  # a broken suite is reported; the others still run
                data = {'error': traceback.format_exc(limit=8)}
                failed.append(suite)
                log(f'{suite}: failed\n{data["error"]}')
            data['elapsed_s'] = time.perf_counter() - start
            command = ' '.join(['python -m bench', suite] + (['--quick'] if args.quick else [])
                               + ([f'--repeats {args.repeats}'] if args.repeats else [])
                               + ([f'--minutes {args.minutes:g}']
                                  if suite == 'soak' and args.minutes else []))
            path = save_results(suite, data, command, args.quick)
            log(f'{suite}: {data["elapsed_s"]:.0f} s, results in {path}')
    from bench.report import write_report
    log(f'report written to {write_report(args.quick)}')
    if failed:
        log(f'failed suites: {", ".join(failed)}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
