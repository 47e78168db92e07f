"""
animate BAG_OR_RUN --out FILE.gif: render a run as an animation (side view, top view for 3D).

BAG_OR_RUN is a bag (directory or .mcap, as ``record`` or bringup writes it: its
``robot_markers``, or ``joint_states`` with ``sim_info``) or a run record (.npz of ``simulate
--record`` or bringup). The output is a .gif (Pillow) or an .mp4 (ffmpeg). See
quad_msgs_tools/animate.py for what is drawn.
"""

import json
import math
from pathlib import Path
import sys
import time
from typing import Sequence

from quad_msgs_tools.cli._common import ArgumentParser, run_guarded, user_args
from quad_msgs_tools.errors import BagError


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog='animate', description=__doc__.split('\n\n')[0])
    parser.add_argument('run', metavar='BAG_OR_RUN', help='bag directory, .mcap file or run '
                        'record (.npz)')
    parser.add_argument('-o', '--out', required=True, metavar='FILE',
                        help='the animation to write: .gif or .mp4')
    parser.add_argument('--fps', type=float, default=20.0,
                        help='frames per second of the animation (default: %(default)s)')
    parser.add_argument('--speed', type=float, default=1.0,
                        help='playback speed: simulated seconds per second of animation '
                        '(default: %(default)s)')
    parser.add_argument('--start', type=float, default=None, metavar='SECONDS',
                        help='first simulated time drawn (default: the start of the run)')
    parser.add_argument('--end', type=float, default=None, metavar='SECONDS',
                        help='last simulated time drawn (default: the end of the run)')
    parser.add_argument('--width', type=int, default=640, metavar='PIXELS',
                        help='image width (default: %(default)s)')
    return parser


def _positive(name: str, value: float) -> None:
    if not (value > 0 and math.isfinite(value)):
        raise BagError(f'{name} must be a positive number, got {value!r}')


def main(argv: Sequence[str] | None = None) -> int:
    """Render the animation; print a JSON summary; exit 2 with one line on bad input."""
    full_argv = list(sys.argv if argv is None else argv)

    def body() -> int:
        args = _parser().parse_args(user_args(full_argv))
        _positive('--fps', args.fps)
        _positive('--speed', args.speed)
        if not 16 <= args.width <= 8192:
            raise BagError(f'--width must be 16 to 8192 pixels, got {args.width}')
        for name in ('start', 'end'):
            value = getattr(args, name)
            if value is not None and not (value >= 0 and math.isfinite(value)):
                raise BagError(f'--{name} must not be negative, got {value!r}')
        from quad_msgs_tools.animate import check_output, load_frames, render, writer_for
        out = Path(args.out)
        check_output(out)
        writer_for(out, args.fps)     # .mp4 without ffmpeg: one line before reading the run
        began = time.monotonic()
        frames = load_frames(args.run)
        summary = render(frames, out, args.fps, args.speed, args.start, args.end, args.width)
        summary.update(out=str(out), seconds=round(time.monotonic() - began, 2))
        print(json.dumps(summary))
        return 0

    return run_guarded('animate', body)


if __name__ == '__main__':
    sys.exit(main())
