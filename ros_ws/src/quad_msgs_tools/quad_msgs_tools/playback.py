"""
The replay schedule: which message (or clock tick) goes out when, as plain data.

Recorded time maps to wall time by ``wall = wall_start + (t - bag_start) / rate``. The
player sleeps until each event's wall deadline (absolute deadlines on a monotonic clock, so
errors do not accumulate) and publishes it. Clock ticks fall every ``rate / clock_rate_hz``
seconds of recorded time, i.e. ``clock_rate_hz`` times per wall second, and carry the
recorded time they stand for.

One clock: :func:`plan_topics` decides which ``/clock`` goes out, the bag's recorded one or
the player's own ticks, never both (two clock publishers make time jump back and forth for
every ``use_sim_time`` node), and applies the ``--remap`` rules to the published names.
"""

from dataclasses import dataclass
import re
from typing import Callable, Iterable, Iterator, Sequence

from quad_msgs_tools.errors import BagError
from quad_msgs_tools.reader import BagMessage

CLOCK_TOPIC = '/clock'
# --clock: auto (the bag's recorded /clock if it has one and it is replayed, else our own),
# recorded, own, none.
CLOCK_MODES = ('auto', 'recorded', 'own', 'none')
_TOPIC_NAME = re.compile(r'^/?[A-Za-z_~{][A-Za-z0-9_/{}~]*$')


@dataclass(frozen=True)
class PlaybackOptions:
    """
    How to replay.

    :param rate: recorded seconds per wall second (2.0: twice as fast).
    :param start_offset_s: skip this much of the bag's beginning.
    :param clock_rate_hz: clock ticks per wall second (0: none).
    :param loop: start over after the last message.
    """

    rate: float = 1.0
    start_offset_s: float = 0.0
    clock_rate_hz: float = 100.0
    loop: bool = False

    def check(self) -> None:
        """
        Check the values.

        :raises BagError: a value is out of range (one line naming it).
        """
        if not self.rate > 0:
            raise BagError(f'--rate must be positive, got {self.rate}')
        if not self.start_offset_s >= 0:
            raise BagError(f'--start-offset must not be negative, got {self.start_offset_s}')
        if not self.clock_rate_hz >= 0:
            raise BagError(f'--clock-rate must not be negative, got {self.clock_rate_hz}')


@dataclass(frozen=True)
class Event:
    """
    One thing to publish.

    :param wall_offset_s: seconds after the playback (or loop pass) start.
    :param bag_time_ns: the recorded time it stands for.
    :param message: the message, or None for a clock tick.
    """

    wall_offset_s: float
    bag_time_ns: int
    message: BagMessage | None


def schedule(messages: Iterable[BagMessage], bag_start_ns: int,
             options: PlaybackOptions) -> Iterator[Event]:
    """
    Merge messages and clock ticks into one time-ordered stream of events.

    :param messages: messages in log-time order (earlier ones than the start are skipped).
    :param bag_start_ns: the bag's starting time.
    :param options: rate, offset and clock rate.
    :return: events in wall-time order; ticks stop with the last message.
    """
    start = bag_start_ns + round(options.start_offset_s * 1e9)
    scale = 1e-9 / options.rate
    period_ns = options.rate * 1e9 / options.clock_rate_hz if options.clock_rate_hz > 0 \
        else None
    k = 0
    for m in messages:
        if m.log_time < start:
            continue
        # Ticks up to (and at) the message's time go first; none after the last message.
        while period_ns is not None and start + round(k * period_ns) <= m.log_time:
            t = start + round(k * period_ns)
            yield Event((t - start) * scale, t, None)
            k += 1
        yield Event((m.log_time - start) * scale, m.log_time, m)


def loop_passes(make_messages: Callable[[], Iterable[BagMessage]], bag_start_ns: int,
                options: PlaybackOptions) -> Iterator[Iterator[Event]]:
    """
    Yield one schedule per pass over the bag (one, or endlessly with ``loop``).

    :param make_messages: a callable returning a fresh message iterator.
    :param bag_start_ns: the bag's starting time.
    :param options: the playback options.
    :return: schedules; each pass's offsets restart at 0.
    """
    while True:
        yield schedule(make_messages(), bag_start_ns, options)
        if not options.loop:
            return


@dataclass(frozen=True)
class TopicPlan:
    """
    What a replay publishes.

    :param topics: the bag's topics to replay (recorded names), sorted.
    :param names: published name per replayed topic (after ``--remap``).
    :param clock: ``'recorded'``, ``'own'`` or ``'none'``: where the one /clock comes from.
    :param clock_name: the name the player's own clock goes out under (after ``--remap``).
    """

    topics: list[str]
    names: dict[str, str]
    clock: str
    clock_name: str


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """
    Parse ``FROM:=TO`` rules (topic names, relative ones taken from the root).

    :param rules: the ``--remap`` values.
    :return: ``{from: to}``, absolute names.
    :raises BagError: a malformed rule or a name given twice (one line naming it).
    """
    remaps: dict[str, str] = {}
    for rule in rules:
        source, sep, target = rule.partition(':=')
        if not sep or not _TOPIC_NAME.match(source) or not _TOPIC_NAME.match(target) \
                or source.endswith('/') or target.endswith('/') or '//' in source + target:
            raise BagError(f'--remap {rule!r}: expected FROM:=TO with two topic names, '
                           'e.g. /odom:=/robot1/odom')
        source, target = _absolute(source), _absolute(target)
        if source in remaps:
            raise BagError(f'--remap: {source} is remapped twice')
        remaps[source] = target
    return remaps


def plan_topics(bag_topics: Iterable[str], wanted: Sequence[str] | None, clock: str,
                clock_rate_hz: float, remaps: dict[str, str]) -> TopicPlan:
    """
    Choose the replayed topics, the one clock and the published names.

    :param bag_topics: the topics the bag holds.
    :param wanted: ``--topics`` (absolute names), or None for all.
    :param clock: a :data:`CLOCK_MODES` value.
    :param clock_rate_hz: the player's own clock rate (0: it has none).
    :param remaps: ``{from: to}`` from :func:`parse_remaps`.
    :return: the plan.
    :raises BagError: a topic the bag lacks, a clock that cannot be had, or a remap of a topic
        that is not published, or onto a name already published (one line).
    """
    available = set(bag_topics)
    if clock not in CLOCK_MODES:
        raise BagError(f'--clock must be one of {", ".join(CLOCK_MODES)}, got {clock!r}')
    if wanted:
        missing = [t for t in wanted if t not in available]
        if missing:
            raise BagError(f'has no topic {", ".join(missing)}')
        topics = set(wanted)
    else:
        topics = set(available)
    has_recorded = CLOCK_TOPIC in topics
    if clock == 'auto':
        clock = 'recorded' if has_recorded else ('own' if clock_rate_hz > 0 else 'none')
    elif clock == 'recorded':
        if CLOCK_TOPIC not in available:
            raise BagError('--clock recorded: the bag has no /clock (use --clock own)')
        if wanted and not has_recorded:
            raise BagError('--clock recorded: --topics leaves /clock out')
        topics.add(CLOCK_TOPIC)
    elif clock == 'own':
        if not clock_rate_hz > 0:
            raise BagError('--clock own needs a positive --clock-rate')
        if wanted and has_recorded:
            raise BagError('--topics /clock with --clock own would publish two clocks; '
                           'use --clock recorded')
    if clock != 'recorded':
        topics.discard(CLOCK_TOPIC)     # one clock: the recorded one goes out only as the clock
    published = sorted(topics) + ([CLOCK_TOPIC] if clock == 'own' else [])
    unknown = [name for name in remaps if name not in published]
    if unknown:
        raise BagError(f'--remap {unknown[0]}: not a published topic (published: '
                       f'{", ".join(published) or "none"})')
    names = {t: remaps.get(t, t) for t in published}
    seen: dict[str, str] = {}
    for source, target in names.items():
        if target in seen:
            raise BagError(f'--remap: {seen[target]} and {source} would both publish {target}')
        seen[target] = source
    clock_name = names.pop(CLOCK_TOPIC) if clock == 'own' else names.get(CLOCK_TOPIC, CLOCK_TOPIC)
    return TopicPlan(sorted(topics), names, clock, clock_name)
