"""info BAG: what a bag holds (files, duration, topics, counts), like ``ros2 bag info``."""

import sys
from typing import Sequence

from quad_msgs_tools.cli._common import ArgumentParser, run_guarded, user_args
from quad_msgs_tools.reader import BagReader, format_info


def main(argv: Sequence[str] | None = None) -> int:
    """Print a bag's summary; exit 2 with a one-line error for a bad bag."""
    parser = ArgumentParser(prog='info', description=__doc__)
    parser.add_argument('bag', help='bag directory or .mcap file')
    args = parser.parse_args(user_args(argv))

    def body() -> int:
        print(format_info(BagReader(args.bag)))
        return 0

    return run_guarded('info', body)


if __name__ == '__main__':
    sys.exit(main())
