"""``compare``: compare runs, from bags or simulated offline: table, metrics and figures."""

import sys

from quad_bg_sim.cli.common import guarded, OneLineParser
from quad_gait.gaits import load_models

from ..bag_record import records_from_bags
from ..compare import (check_output_dir, offline_configs, parse_gaits, run_offline,
                       write_comparison)
from ..errors import BagError

PROG = 'compare'


def _parser() -> OneLineParser:
    p = OneLineParser(
        prog=PROG,
        description='Compare runs recorded in bags, or gaits simulated offline (no DDS, '
                    'deterministic), and write DIR/comparison.md, DIR/metrics.json and PNG '
                    'figures (body x, x-y path, link angles per run); the table is printed too.')
    p.add_argument('bags', nargs='*', metavar='BAG', help='bag directories (or .mcap files)')
    p.add_argument('--offline', action='store_true', help='simulate the gaits offline')
    p.add_argument('--gaits', default='trot,pace,bound,amble',
                   help='comma-separated gait names (default trot,pace,bound,amble)')
    p.add_argument('--model', default='quad', help=f"model id: {', '.join(load_models())} (quad)")
    p.add_argument('--duration', type=float, default=10.0, help='simulated seconds (10)')
    p.add_argument('--step', type=float, default=1e-3, help='physics step, s (0.001)')
    p.add_argument('--control-period', type=float, default=2e-3,
                   help='servo period, s, a multiple of the step (0.002)')
    p.add_argument('--out', required=True, metavar='DIR', help='output directory')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return p


def _progress(index: int, count: int, label: str, fraction: float) -> None:
    done = (index + fraction) / count
    print(f'\r{PROG}: run {index + 1}/{count} {label}: {fraction * 100:5.1f} %'
          f' (all runs {done * 100:5.1f} %)', end='', file=sys.stderr, flush=True)
    if fraction >= 1.0:
        print(file=sys.stderr, flush=True)


def _warn(message: str) -> None:
    print(f'{PROG}: warning: {message}', file=sys.stderr)


def _records(bags: list[str]) -> dict:
    """Read the bags; any failure is one line naming the bag it came from."""
    current = []

    def each():
        for bag in bags:
            current[:] = [bag]
            yield bag

    try:
        return records_from_bags(each(), warn=_warn)
    except BagError as exc:
        raise ValueError(str(exc)) from None
    except OSError as exc:
        raise ValueError(f'{exc.filename or current[0]}: {exc.strerror or exc}') from None
    except Exception as exc:  # decoding a damaged message: mcap_ros2, numpy, struct
        raise ValueError(f'{current[0]}: cannot read its messages ({type(exc).__name__}: '
                         f'{exc})') from None


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> int:
        if args.bags and args.offline:
            raise ValueError('give bags or --offline, not both')
        if not args.bags and not args.offline:
            raise ValueError('nothing to compare: give bags or --offline')
        if args.bags:
            out = check_output_dir(args.out)
            records = _records(args.bags)
        else:
            # Every input is checked before the first run, so a typo costs no simulation time.
            configs = offline_configs(parse_gaits(args.gaits), model=args.model,
                                      duration=args.duration, physics_step=args.step,
                                      control_period=args.control_period)
            out = check_output_dir(args.out)
            records = run_offline(configs, None if args.quiet else _progress)
        result = write_comparison(records, out)
        print(result.table)
        for difference in result.differences:
            print(f'{PROG}: warning: runs differ in {difference.describe()}', file=sys.stderr)
        if not args.quiet:
            print(f'{PROG}: wrote {result.files["table"]} and {len(result.files) - 1} more files'
                  f' in {out}', file=sys.stderr)
        return 0

    return guarded(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
