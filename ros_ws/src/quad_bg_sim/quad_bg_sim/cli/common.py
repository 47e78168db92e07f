"""What every command-line entry point shares: one-line errors instead of tracebacks."""

import argparse
import os
from pathlib import Path
import sys
from typing import Callable, NoReturn

from ..errors import SimulationError

# Errors a user causes with bad input (BondGraphError, ParameterError and ExpressionError are
# ValueErrors); anything else is a bug and keeps its traceback.
USER_ERRORS = (SimulationError, ValueError, OSError)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), exit code 2."""

    def error(self, message: str) -> NoReturn:
        fail(self.prog, f'{message} (see --help)')


def fail(prog: str, message: str, code: int = 2) -> NoReturn:
    """Print ``prog: error: message`` on stderr and exit."""
    print(f'{prog}: error: {message}', file=sys.stderr)
    raise SystemExit(code)


def guarded(prog: str, body: Callable[[], int | None]) -> int:
    """Run ``body``; a user error becomes one line on stderr and exit code 2."""
    try:
        return int(body() or 0)
    except USER_ERRORS as exc:
        fail(prog, str(exc))
    except KeyboardInterrupt:
        return 130


def parse_assignments(items: list[str]) -> dict[str, float]:
    """``['K_1=12', 'mu_f=0.5']`` → ``{'K_1': 12.0, 'mu_f': 0.5}``."""
    out = {}
    for item in items:
        key, sep, value = item.partition('=')
        try:
            if not sep or not key:
                raise ValueError
            out[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--set '{item}': expected NAME=NUMBER") from None
    return out


def check_writable(path: str | os.PathLike, what: str) -> Path:
    """
    Check, before any work, that a file can be written at ``path``; return the path.

    The folders above it are created (the writer would create them anyway); a file that did
    not exist is removed again after the probe.

    :param what: the option or parameter naming the file (``--plot``, ``parameter
        metrics_file``), for the message.
    :raises ValueError: one line naming the option, the path and the reason.
    """
    p = Path(path)
    if str(path) == '':
        raise ValueError(f'{what}: empty path')
    if p.is_dir():
        raise ValueError(f'{what}: {p} is a directory, not a file')
    folder = p.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ValueError(f'{what}: cannot write {p} ({folder} is a file, not a folder)')
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        existed = p.exists()
        with open(p, 'a'):
            pass
        if not existed:
            p.unlink()
    except OSError as exc:
        raise ValueError(f'{what}: cannot write {p} ({exc.strerror or exc})') from None
    return p


def add_steering_arguments(parser: argparse.ArgumentParser, who: str) -> None:
    """
    Add ``--cmd-vel PROFILE.yaml`` and ``--heading-hold [auto|on|off]`` (quad_gait.steering).

    :param who: what plays the profile, for the help (``the gait``, ``the gait node``).
    """
    parser.add_argument('--cmd-vel', metavar='PROFILE.yaml',
                        help=f'steer {who} with a velocity profile of {{t, vx, wz}} segments '
                             'on the simulation clock (quad_gait config/cmd_vel_*.yaml)')
    parser.add_argument('--heading-hold', nargs='?', const='on', default='auto',
                        choices=('auto', 'on', 'off'),
                        help='the heading loop: walk straight along the start line, or turn as '
                             'commanded (auto: on with --cmd-vel; the flag alone: on)')
