"""``simulate``: run a model and its gait offline (no DDS) and print the run's metrics."""

import json
from pathlib import Path
import sys

from .common import (add_steering_arguments, check_writable, guarded, OneLineParser,
                     parse_assignments)
from ..bondgraph.integrate import DEFAULT_METHOD, METHODS
from ..models import MODELS
from ..runner import accuracy_warning, run_streamed
from ..settings import build_run_config

# s of simulated time kept in the run record (and plotted) by default: the sim node's default.
RECORD_DURATION = 600.0


def _parser() -> OneLineParser:
    p = OneLineParser(
        prog='simulate',
        description='Simulate a model with its gait schedule and joint servo, offline and '
                    'deterministic, and print the run metrics.')
    p.add_argument('--model', default='leg', choices=sorted(MODELS))
    p.add_argument('--gait', default=None,
                   help="gait name from quad_gait config/gaits.yaml (default: the model's own)")
    p.add_argument('--duration', type=float, default=10.0, help='simulated seconds (10)')
    p.add_argument('--step', type=float, default=1e-3, help='physics step, s (0.001)')
    p.add_argument('--control-period', type=float, default=2e-3,
                   help='servo period, s, a multiple of the step (0.002)')
    p.add_argument('--method', default=DEFAULT_METHOD, choices=sorted(METHODS))
    p.add_argument('--params', nargs='+', metavar='FILE', help='parameter tables to use instead')
    p.add_argument('--set', nargs='+', default=[], metavar='NAME=VALUE',
                   help='override single parameters: a table parameter of the model (mu_f,'
                        ' R_m, ...), servo.natural_frequency, servo.damping_ratio,'
                        ' servo.current_limit, gait.step_period (s), cmd_vel.vx (m/s),'
                        ' cmd_vel.wz (rad/s: a constant command from t = 0)')
    p.add_argument('--mirrored', action='store_true', help='exchange left and right legs')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--plot', metavar='FILE.png',
                   help='plot link angles with their references (and, steered, FILE_tracking.png:'
                        ' commanded against achieved speed, yaw rate and path)')
    p.add_argument('--record', metavar='FILE.npz',
                   help='write the run record (what animate and the plots read)')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    add_steering_arguments(p, 'the gait')
    p.add_argument('--record-duration', type=float, default=RECORD_DURATION, metavar='S',
                   help='simulated seconds kept in the run record for the plot; the metrics '
                        f'cover the whole run ({RECORD_DURATION:g})')
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> int:
        if args.plot:
            check_writable(args.plot, '--plot')
        if args.record:
            check_writable(args.record, '--record')
        profile = None
        if args.cmd_vel:
            from quad_gait.velocity_profile import load_profile
            profile = load_profile(args.cmd_vel)
        config = build_run_config(
            model=args.model, gait=args.gait, duration=args.duration, physics_step=args.step,
            control_period=args.control_period, method=args.method,
            tables=tuple(args.params) if args.params else None,
            settings=parse_assignments(args.set), mirrored=args.mirrored,
            record_duration=args.record_duration, profile=profile,
            heading_hold=args.heading_hold)

        def progress(fraction: float) -> None:
            print(f'\rsimulate: {fraction * 100:5.1f} %', end='', file=sys.stderr, flush=True)

        record, metrics = run_streamed(config, None if args.quiet else progress,
                                       ('--step', '--control-period'), '--record-duration')
        if not args.quiet:
            print(file=sys.stderr)
            if record.walking:
                print(record.meta['gait_description'], file=sys.stderr)
        warning = accuracy_warning(args.model, args.step, metrics['energy_balance_rel'])
        if warning:
            print(f'simulate: {warning}', file=sys.stderr)
        for phrase in metrics.get('cmd_vel_tracking', {}).get('clamped', []):
            print(f'simulate: warning: --cmd-vel {args.cmd_vel}: {phrase} (clamped)',
                  file=sys.stderr)
        if record.meta.get('record_truncated') and (args.plot or not args.quiet):
            print(f'simulate: note: the run record keeps the first {args.record_duration:g} s'
                  ' (--record-duration); the metrics cover the whole run', file=sys.stderr)
        if args.plot:
            from ..analysis.plots import plot_joint_angles, plot_tracking
            metrics['plot'] = str(plot_joint_angles(record, args.plot))
            if 'cmd_vel_tracking' in metrics:
                stem = Path(args.plot)
                metrics['tracking_plot'] = str(plot_tracking(
                    record, metrics['cmd_vel_tracking']['commands'],
                    stem.with_name(stem.stem + '_tracking' + stem.suffix)))
        if args.record:
            from ..analysis.run_record import save_record
            metrics['record'] = str(save_record(record, args.record))
        if args.json:
            print(json.dumps(metrics))
        else:
            for key, value in metrics.items():
                print(f'{key}: {value}')
        return 0

    return guarded('simulate', body)


if __name__ == '__main__':
    sys.exit(main())
