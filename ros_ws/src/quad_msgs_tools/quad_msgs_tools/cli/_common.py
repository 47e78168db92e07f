"""What every bag command shares: argument parsing that tolerates ROS args, one-line errors."""

import argparse
import os
import sys
from typing import Callable, Sequence

from quad_msgs_tools.errors import BagError

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and exit status 2) like every other error."""

    def error(self, message: str) -> None:
        sys.stderr.write(f'{self.prog}: error: {message}\n')
        sys.exit(EXIT_BAD_INPUT)


def user_args(argv: Sequence[str] | None) -> list[str]:
    """
    Return the command's own arguments, without ``--ros-args ...``.

    :param argv: the full argument vector (default ``sys.argv``), program name first.
    :return: the arguments after the program name.
    """
    argv = list(sys.argv if argv is None else argv)
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    return argv[1:]


def run_guarded(prog: str, body: Callable[[], int]) -> int:
    """
    Run a command body, turning the errors a user can cause into one line on stderr.

    :param prog: the command name, prefixed to messages.
    :param body: returns the exit status.
    :return: the exit status (2 for bad input).
    """
    try:
        return body()
    except BrokenPipeError:
        # The reader of our output went away (``info BAG | head``): not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except BagError as exc:
        sys.stderr.write(f'{prog}: error: {exc}\n')
        return EXIT_BAD_INPUT
    except OSError as exc:
        where = f'{exc.filename}: ' if exc.filename else ''
        sys.stderr.write(f'{prog}: error: {where}{exc.strerror or exc}\n')
        return EXIT_BAD_INPUT
    except ValueError as exc:   # a config file or option value the core rejected
        sys.stderr.write(f'{prog}: error: {exc}\n')
        return EXIT_BAD_INPUT
