"""
The replay schedule: which message (or clock tick) goes out when, as plain data.

Recorded time maps to wall time by ``wall = wall_start + (t - bag_start) / rate``. The
player sleeps until each event's wall deadline (absolute deadlines on a monotonic clock, so
errors do not accumulate) and publishes it. Clock ticks fall every ``rate / clock_rate_hz``
seconds of recorded time, i.e. ``clock_rate_hz`` times per wall second, and carry the
recorded time they stand for.
"""

from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

from quad_msgs_tools.errors import BagError
from quad_msgs_tools.reader import BagMessage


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
