"""
play BAG: republish a bag's topics with the recorded timing, and one /clock of recorded time.

Messages go out serialized, exactly as recorded, with the QoS their publishers offered;
each at an absolute deadline on the monotonic clock (wall = start + recorded offset / rate).

Exactly one /clock publisher (``--clock``): by default the bag's recorded /clock when the bag
has one (and ``--topics`` keeps it), else the player's own ticks (``--clock-rate`` per wall
second, carrying the recorded time they stand for); ``--clock own`` or ``recorded`` forces one,
``none`` publishes no clock. ``--remap FROM:=TO`` (repeatable) publishes a topic under another
name (``--remap /clock:=/replay/clock`` moves the clock too).
"""

import sys
import time
from typing import Sequence

from builtin_interfaces.msg import Time
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from quad_msgs_tools.cli._common import ArgumentParser, run_guarded, user_args
from quad_msgs_tools.config import load_config, PlayConfig
from quad_msgs_tools.errors import BagError
from quad_msgs_tools.playback import (CLOCK_MODES, loop_passes, parse_remaps, plan_topics,
                                      PlaybackOptions, TopicPlan)
from quad_msgs_tools.qos import offer_for_playback
from quad_msgs_tools.reader import BagReader
from quad_msgs_tools.ros_adapters import message_class, to_rclpy

# Longest single sleep, so a shutdown request is noticed quickly during long gaps.
_MAX_SLEEP_S = 0.05
# How long the player waits at the end for subscribers to acknowledge the last messages.
_DELIVERY_TIMEOUT_S = 5.0


class BagPlayer(Node):
    """
    Publishes a bag's messages on schedule.

    :param reader: the open bag.
    :param plan: the topics to replay, their published names and the clock.
    :param options: rate, offset, loop, clock rate (used only for the player's own clock).
    :param depth: publisher history when the bag gives none.
    """

    def __init__(self, reader: BagReader, plan: TopicPlan, options: PlaybackOptions,
                 depth: int) -> None:
        super().__init__('bag_player')
        self._bag_reader = reader
        self._play_topics = plan.topics
        own = plan.clock == 'own'
        self._play_options = PlaybackOptions(options.rate, options.start_offset_s,
                                             options.clock_rate_hz if own else 0.0,
                                             options.loop)
        self._topic_publishers = {}
        for name in plan.topics:
            info = reader.metadata.topic(name)
            recorded = info.topic_metadata.offered_qos_profiles if info else ()
            qos = to_rclpy(offer_for_playback(recorded, depth))
            self._topic_publishers[name] = self.create_publisher(
                message_class(reader.topics[name]), plan.names[name], qos)
        # Reliable, so both reliable and best-effort /clock subscribers match.
        self._clock_publisher = self.create_publisher(
            Clock, plan.clock_name, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)) \
            if own else None
        self.published = 0

    def wait_for_subscribers(self, timeout_s: float) -> None:
        """
        Wait until every replayed topic has a matched subscriber.

        :param timeout_s: give up after this long.
        :raises BagError: some topic still has none (one line naming them).
        """
        end = time.monotonic() + timeout_s
        while self.context.ok():
            waiting = [name for name, pub in self._topic_publishers.items()
                       if pub.get_subscription_count() == 0]
            if not waiting:
                return
            if time.monotonic() > end:
                raise BagError(f'no subscriber on {", ".join(waiting)} after {timeout_s:g} s')
            time.sleep(0.01)

    def wait_for_delivery(self, timeout_s: float) -> list[str]:
        """
        Wait until subscribers acknowledged everything published (reliable topics).

        Exiting right after the last publish would otherwise cut off the retransmission of
        samples a busy subscriber has not confirmed yet.

        :param timeout_s: the longest wait, for all topics together.
        :return: topics still unacknowledged when the time ran out.
        """
        end = time.monotonic() + timeout_s
        pending = []
        for name, pub in self._topic_publishers.items():
            left = max(0.0, end - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                pending.append(name)
        return pending

    def _sleep_until(self, deadline: float) -> bool:
        while True:
            if not self.context.ok():
                return False
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return True
            time.sleep(min(remaining, _MAX_SLEEP_S))

    def play(self) -> None:
        """Replay every pass; return at the end or when the context shuts down."""
        start = self._bag_reader.metadata.starting_time_ns

        def messages():
            return self._bag_reader.messages(self._play_topics)

        wall0 = time.monotonic()
        for events in loop_passes(messages, start, self._play_options):
            last = 0.0
            for event in events:
                if not self._sleep_until(wall0 + event.wall_offset_s):
                    return
                last = event.wall_offset_s
                if event.message is None:
                    stamp = Time(sec=event.bag_time_ns // 10**9,
                                 nanosec=event.bag_time_ns % 10**9)
                    self._clock_publisher.publish(Clock(clock=stamp))
                else:
                    self._topic_publishers[event.message.topic].publish(event.message.data)
                    self.published += 1
            wall0 += last


def _parser(config: PlayConfig) -> ArgumentParser:
    parser = ArgumentParser(prog='play', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('-r', '--rate', type=float, default=config.rate,
                        help='playback speed factor (default: %(default)s)')
    parser.add_argument('-l', '--loop', action='store_true', help='replay endlessly')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='SECONDS',
                        help='skip this much of the beginning of the bag')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='replay only these topics')
    parser.add_argument('--clock', choices=CLOCK_MODES, default='auto',
                        help="which one /clock to publish: the bag's recorded one, the "
                        "player's own ticks, or none (default auto: recorded if the bag "
                        'has /clock, else own)')
    parser.add_argument('--clock-rate', type=float, default=config.clock_rate_hz,
                        metavar='HZ', help="the player's own /clock ticks per wall second "
                        '(0: none; default: %(default)s)')
    parser.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                        help='publish topic FROM as TO (repeatable)')
    parser.add_argument('--delay', type=float, default=config.delay_s, metavar='SECONDS',
                        help='wait this long before playing')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='SECONDS',
                        help='first wait (at most this long) until every replayed topic has '
                        'a subscriber, so none misses the beginning')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Replay a bag; exit 2 with a one-line error for a bad bag or options."""
    full_argv = list(sys.argv if argv is None else argv)
    prepared: dict = {}

    def prepare() -> int:
        _, play_config = load_config()
        args = _parser(play_config).parse_args(user_args(full_argv))
        options = PlaybackOptions(args.rate, args.start_offset, args.clock_rate, args.loop)
        options.check()
        if not args.delay >= 0 or not args.wait_for_subscribers >= 0:
            raise BagError('--delay and --wait-for-subscribers must not be negative')
        remaps = parse_remaps(args.remap)
        reader = BagReader(args.bag)
        wanted = [t if t.startswith('/') else '/' + t for t in args.topics or ()]
        try:
            plan = plan_topics(reader.topics, wanted or None, args.clock, args.clock_rate,
                               remaps)
        except BagError as exc:
            raise BagError(f'{args.bag}: {exc}' if str(exc).startswith('has no topic')
                           else str(exc)) from None
        for name in plan.topics:
            message_class(reader.topics[name])   # unknown types fail before ROS starts
        prepared.update(reader=reader, plan=plan, options=options, delay=args.delay,
                        wait=args.wait_for_subscribers, depth=play_config.queue_depth)
        return 0

    status = run_guarded('play', prepare)
    if status:
        return status
    rclpy.init(args=full_argv)
    node = None
    try:
        node = BagPlayer(prepared['reader'], prepared['plan'], prepared['options'],
                         prepared['depth'])
        plan = prepared['plan']
        clock = {'recorded': "the bag's recorded /clock", 'none': 'no /clock',
                 'own': f"the player's own clock at {prepared['options'].clock_rate_hz:g} Hz"}
        where = f' on {plan.clock_name}' if plan.clock_name != '/clock' else ''
        print(f'play: {len(plan.topics)} topics, {clock[plan.clock]}{where}', flush=True)
        if prepared['wait']:
            node.wait_for_subscribers(prepared['wait'])
        time.sleep(prepared['delay'])
        node.play()
        pending = node.wait_for_delivery(_DELIVERY_TIMEOUT_S)
        if pending:
            sys.stderr.write(f'play: warning: not acknowledged by every subscriber: '
                             f'{", ".join(pending)}\n')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        sys.stderr.write(f'play: error: {exc}\n')
        status = 2
    finally:
        if node is not None:
            print(f'play: published {node.published} messages', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
