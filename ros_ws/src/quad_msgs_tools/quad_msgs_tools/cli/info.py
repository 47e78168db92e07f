"""
info BAG: what a bag holds (files, duration, topics, counts), like ``ros2 bag info``.

Without --verify, info reads the header, footer and summary of each file (and
metadata.yaml), not the chunks: it does not detect damaged data. With --verify every chunk's
CRC, the data section and summary CRCs, the summary and message indexes and metadata.yaml
are checked against the data: one line per problem on stderr and exit status 1, or a
"verified" line.
"""

import sys
from typing import Sequence

from quad_msgs_tools.cli._common import ArgumentParser, EXIT_FAILED, run_guarded, user_args
from quad_msgs_tools.errors import BagError
from quad_msgs_tools.reader import BagReader, format_info
from quad_msgs_tools.verify import verify_bag

CHECKED = ('Checked:           header, summary and metadata.yaml only (chunk CRCs and '
           'message data not read: use --verify)')


def main(argv: Sequence[str] | None = None) -> int:
    """Print a bag's summary; exit 2 with a one-line error for a bad bag."""
    parser = ArgumentParser(prog='info', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('--verify', action='store_true',
                        help='read every chunk and check CRCs, indexes, statistics and '
                        'metadata.yaml against the data (exit 1 on any problem)')
    args = parser.parse_args(user_args(argv))

    def body() -> int:
        if not args.verify:
            print(format_info(BagReader(args.bag)))
            print(CHECKED)
            return 0
        try:
            text = format_info(BagReader(args.bag))
        except BagError:
            text = None     # verification below says what is wrong, problem by problem
        check = verify_bag(args.bag)
        if text is not None:
            print(text, flush=True)
        lines = check.lines()
        for line in lines:
            sys.stderr.write(f'info: error: {line}\n')
        if lines:
            return EXIT_FAILED
        print(f'info: {check.verified()}')
        return 0

    return run_guarded('info', body)


if __name__ == '__main__':
    sys.exit(main())
