"""Print the quartic coefficients fitted to a knot table (thesis Eq. 3.9-3.12)."""

import argparse
import json
import sys

from quad_gait.schedule import load_knot_table


def _table(schedules: dict) -> str:
    powers = ('t^4', 't^3', 't^2', 't', '1')
    lines = [f'{"schedule":<10}{"":<22}' + ''.join(f'{p:>11}' for p in powers)]
    for sid, s in schedules.items():
        lines.append(f'{sid:<10}{s.label:<22}' + ''.join(f'{c:>11.4f}' for c in s.coefficients))
    period = next(iter(schedules.values())).period
    lines.append(f'theta(t) = a1 t^4 + a2 t^3 + a3 t^2 + a4 t + a5, t = time into the step '
                 f'(period {period:g} s)')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """
    Run the ``schedule`` command.

    :param argv: arguments (default: sys.argv[1:]).
    :return: exit code: 0 on success, 2 on a bad knot table or bad arguments.
    """
    parser = argparse.ArgumentParser(
        prog='schedule',
        description='Fit the quartic joint-angle schedules to a knot table and print the '
                    'coefficients, highest power first.')
    parser.add_argument('--json', action='store_true',
                        help='print {"SF1": [a1, a2, a3, a4, a5], ...} as JSON')
    parser.add_argument('--knots', metavar='FILE', default=None,
                        help='knot table YAML (default: the thesis Table 3.1 shipped with the '
                             'package)')
    args = parser.parse_args(argv)
    try:
        schedules = load_knot_table(args.knots)
    except ValueError as exc:
        print(f'schedule: error: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({sid: [float(c) for c in s.coefficients]
                          for sid, s in schedules.items()}))
    else:
        print(_table(schedules))
    return 0


if __name__ == '__main__':
    sys.exit(main())
