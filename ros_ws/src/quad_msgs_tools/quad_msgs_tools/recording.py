"""The recorder's decisions that need no ROS: which topics to record, where the bag goes."""

import datetime
import os
import pathlib
import re
from typing import Iterable

from quad_msgs_tools.errors import BagError


def default_bag_name(now: datetime.datetime) -> str:
    """
    Name a bag after its start time, as rosbag2 does (``rosbag2_2026_01_31-14_05_09``).

    :param now: the local start time.
    :return: the name.
    """
    return now.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def bag_directory(output: str | None, name: str | None, bags_root: str,
                  now: datetime.datetime) -> pathlib.Path:
    """
    Decide the bag directory.

    :param output: an explicit directory (``-o``), used as given.
    :param name: a bag name (``--name``), placed under ``bags_root``.
    :param bags_root: parent directory for named and default bags.
    :param now: the start time, for the default name.
    :return: the directory (not created).
    :raises BagError: both ``output`` and ``name`` given, or a name with a path separator.
    """
    if output is not None and not output.strip():
        raise BagError("--output '': give a bag directory (or leave -o out for the default)")
    if output and name:
        raise BagError('give either --output or --name, not both')
    if output:
        return pathlib.Path(output)
    if name is not None and (not name or os.sep in name or name in ('.', '..')):
        raise BagError(f"--name '{name}' must be a plain directory name")
    return pathlib.Path(bags_root) / (name or default_bag_name(now))


def check_writable(path: str | os.PathLike, what: str) -> None:
    """
    Check, before anything starts, that a directory can be created at ``path``.

    The nearest existing ancestor must be a writable directory (``path`` itself need not
    exist).

    :param path: the directory to be created (or written into).
    :param what: the option naming it, for the message (``--output``).
    :raises BagError: one line naming the path.
    """
    target = pathlib.Path(path).absolute()
    parent = target
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise BagError(f'{what} {path}: cannot create it, {parent} is not a directory')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BagError(f'{what} {path}: cannot create it, {parent} is not writable')


def qualify(topic: str, namespace: str = '/') -> str:
    """
    Make a topic name absolute (relative names are taken in ``namespace``, as a node resolves).

    :param topic: ``joint_states`` or ``/joint_states``.
    :param namespace: the recorder's namespace (``/robot1``).
    :return: ``/joint_states`` (``/robot1/joint_states`` for a relative name under /robot1).
    """
    return topic if topic.startswith('/') else namespace.rstrip('/') + '/' + topic


def is_hidden(topic: str) -> bool:
    """
    Tell a hidden topic (a name component starting with ``_``), which ``record -a`` skips.

    :param topic: an absolute topic name.
    :return: whether it is hidden.
    """
    return any(part.startswith('_') for part in topic.split('/') if part)


class TopicSelection:
    """
    Which of the graph's topics to record.

    :param topics: record exactly these (absolute or relative names); None: all topics.
    :param exclude: a regular expression; matching topics are not recorded (all-topics mode).
    :param include_hidden: also record hidden topics in all-topics mode.
    :raises BagError: the exclude expression does not compile.
    """

    def __init__(self, topics: Iterable[str] | None = None, exclude: str | None = None,
                 include_hidden: bool = False) -> None:
        self._given = None if topics is None else tuple(topics)
        self.in_namespace('/')
        try:
            self.exclude = re.compile(exclude) if exclude else None
        except re.error as exc:
            raise BagError(f"--exclude '{exclude}' is not a regular expression: {exc}") from None
        self.include_hidden = include_hidden

    def in_namespace(self, namespace: str) -> None:
        """Resolve the relative names given in the recorder's namespace (``__ns:=/robot1``)."""
        self.topics = (None if self._given is None
                       else {qualify(t, namespace) for t in self._given})

    def wanted(self, topic: str) -> bool:
        """
        Tell whether a topic of the graph is to be recorded.

        :param topic: its absolute name.
        :return: whether to record it.
        """
        if self.topics is not None:
            return topic in self.topics
        if not self.include_hidden and is_hidden(topic):
            return False
        return not (self.exclude and self.exclude.search(topic))

    def choose(self, graph: Iterable[tuple[str, list[str]]],
               recording: Iterable[str]) -> list[tuple[str, str]]:
        """
        Pick the topics to subscribe to now.

        :param graph: ``(name, [types])`` as the ROS graph reports them.
        :param recording: topics already recorded.
        :return: new ``(name, type)`` pairs, sorted; a topic with several types is skipped
            (as rosbag2 does: it cannot be recorded consistently).
        """
        done = set(recording)
        out = []
        for name, types in graph:
            if name in done or len(types) != 1 or not self.wanted(name):
                continue
            out.append((name, types[0]))
        return sorted(out)
