"""
repair BAG: make a bag whose recorder died readable again.

Salvages every intact chunk of each (truncated or damaged) MCAP file, skipping corrupt
stretches, rewrites the files with fresh message indexes, statistics and summary, and writes
a matching metadata.yaml. What was dropped (bytes, chunks, messages) is reported on stderr,
one line per damaged file. In place by default (originals kept in BAG/unrepaired/); with
--output a new bag is written instead. A directory whose .mcap files are not one bag's
splits (no metadata.yaml naming them) is refused: name one file, with --output.
"""

import sys
from typing import Sequence

from quad_msgs_tools.cli._common import ArgumentParser, run_guarded, user_args
from quad_msgs_tools.mcap_format import COMPRESSIONS
from quad_msgs_tools.repair import repair_bag


def main(argv: Sequence[str] | None = None) -> int:
    """Repair a bag; exit 2 with a one-line error for input that cannot be repaired."""
    parser = ArgumentParser(prog='repair', description=__doc__)
    parser.add_argument('bag', help='bag directory (or one of its .mcap files)')
    parser.add_argument('-o', '--output', help='write the repaired bag here (a new directory) '
                        'instead of repairing in place')
    parser.add_argument('--compression', choices=COMPRESSIONS,
                        help='chunk compression of the repaired files (default: as recorded)')
    args = parser.parse_args(user_args(argv))

    def body() -> int:
        report = repair_bag(args.bag, args.output, args.compression)
        for line in report.warnings():
            sys.stderr.write(f'repair: warning: {line}\n')
        print(report.summary())
        return 0

    return run_guarded('repair', body)


if __name__ == '__main__':
    sys.exit(main())
