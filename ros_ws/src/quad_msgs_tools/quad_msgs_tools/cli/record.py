"""
record: write topics to a rosbag2 (Jazzy) MCAP bag that ros2 bag, Foxglove and rosbags read.

Records every topic it discovers (polled continuously) or the --topics given, serialized as
received (no deserialization), with QoS matched to what the publishers offer (latched
topics such as robot_description included). Log time is the DDS receive time. A chunk is
written and fsynced at least every chunk interval, so a killed recorder loses at most that
much; SIGINT/SIGTERM close the bag cleanly; a write failure (disk full, permissions) stops
the recording with one line and leaves what was written readable.
"""

import dataclasses
import datetime
import signal
import sys
import time
from typing import Sequence

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from quad_msgs_tools.cli._common import (
    ArgumentParser, EXIT_FAILED, run_guarded, user_args)
from quad_msgs_tools.config import load_config, RecordConfig
from quad_msgs_tools.errors import BagError, BagWriteError, UnknownMessageTypeError
from quad_msgs_tools.mcap_format import COMPRESSIONS
from quad_msgs_tools.metadata import TopicMetadata
from quad_msgs_tools.qos import request_for_offers
from quad_msgs_tools.recording import bag_directory, TopicSelection
from quad_msgs_tools.ros_adapters import from_rclpy, message_class, to_rclpy
from quad_msgs_tools.writer import BagWriter


class RecordingStopped(Exception):
    """Raised out of a callback to end spinning after a write failure."""


class RecordingFinished(Exception):
    """Raised out of the stop guard's callback when SIGINT or SIGTERM arrived."""


class BagRecorder(Node):
    """
    Subscribes to the selected topics and hands every serialized message to a BagWriter.

    :param writer: the open bag.
    :param selection: which topics to record.
    :param config: discovery period, queue depth, chunk interval.
    """

    def __init__(self, writer: BagWriter, selection: TopicSelection,
                 config: RecordConfig) -> None:
        super().__init__('bag_recorder')
        self._bag_writer = writer
        self._topic_selection = selection
        self._queue_depth = config.queue_depth
        self._recorded = {}
        self._unusable: set[str] = set()
        self.dds_lost: dict[str, int] = {}
        self.failure: str | None = None
        self.get_logger().info(f'writing {writer.path}')
        self.create_timer(config.discovery_period_s, self._discover)
        # The writer closes a chunk on its own when messages arrive; this tick closes it
        # when they stop, so the last chunk never stays open longer than the interval.
        self.create_timer(min(0.1, config.chunk_interval_s / 4), self._tick)
        self._discover()

    def _discover(self) -> None:
        graph = self.get_topic_names_and_types()
        for name, type_name in self._topic_selection.choose(graph, self._recorded):
            if name in self._unusable:
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue    # only subscribers so far: nothing to record, no QoS to match
            try:
                cls = message_class(type_name)
                offers = tuple(from_rclpy(p.qos_profile) for p in publishers)
                type_hash = str(publishers[0].topic_type_hash)
                topic = TopicMetadata(name, type_name, 'cdr', offers,
                                      type_hash if type_hash.startswith('RIHS01_') else '')
                self._bag_writer.add_topic(topic)
            except UnknownMessageTypeError as exc:
                self.get_logger().warning(f'not recording {name}: {exc}')
                self._unusable.add(name)
                continue
            except BagWriteError as exc:
                self._stop(str(exc))
            request = to_rclpy(request_for_offers(offers, self._queue_depth))
            self._recorded[name] = self.create_subscription(
                cls, name, self._make_callback(name), request, raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    message_lost=self._make_lost_callback(name)))
            self.get_logger().info(
                f'recording {name} [{type_name}] ({request.reliability.name.lower()}, '
                f'{request.durability.name.lower()})')

    def _make_callback(self, topic: str):
        write = self._bag_writer.write

        def on_message(data: bytes, info: dict) -> None:
            log_time = info.get('received_timestamp') or time.time_ns()
            try:
                write(topic, data, log_time, info.get('source_timestamp') or log_time)
            except BagWriteError as exc:
                self._stop(str(exc))

        return on_message

    def _make_lost_callback(self, topic: str):
        def on_lost(status) -> None:
            self.dds_lost[topic] = self.dds_lost.get(topic, 0) + status.total_count_change

        return on_lost

    def _tick(self) -> None:
        try:
            self._bag_writer.tick()
        except BagWriteError as exc:
            self._stop(str(exc))

    def _stop(self, message: str) -> None:
        self.failure = message
        raise RecordingStopped(message)


def report(writer: BagWriter, dds_lost: dict[str, int]) -> str:
    """
    Describe what was recorded, per topic, with what is known to be lost.

    :param writer: the closed bag.
    :param dds_lost: messages DDS reported lost, per topic.
    :return: the text.
    """
    meta = writer.close()
    lines = [f'bag {writer.path}: {meta.message_count} messages in '
             f'{len(meta.relative_file_paths)} file(s), {meta.duration_ns / 1e9:.3f} s']
    for t in meta.topics_with_message_count:
        name = t.topic_metadata.name
        lost = []
        if writer.lost.get(name):
            lost.append(f'{writer.lost[name]} not written')
        if dds_lost.get(name):
            lost.append(f'{dds_lost[name]} lost in transport')
        tail = f' (lost: {", ".join(lost)})' if lost else ''
        lines.append(f'  {name} [{t.topic_metadata.type_name}]: {t.message_count} messages{tail}')
    return '\n'.join(lines)


def _parser(config: RecordConfig) -> ArgumentParser:
    parser = ArgumentParser(prog='record', description=__doc__.split('\n\n')[0])
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='record only these topics (default: every topic discovered)')
    parser.add_argument('-o', '--output', help='bag directory (must not exist)')
    parser.add_argument('--name', help=f'bag name, placed under {config.bags_root}/ '
                        '(default: rosbag2_<date>-<time>)')
    parser.add_argument('--compression', choices=COMPRESSIONS, default=config.compression,
                        help='chunk compression (default: %(default)s)')
    parser.add_argument('--max-bag-size', type=int, default=config.max_bag_size_bytes,
                        metavar='BYTES', help='split files at this size (0: never)')
    parser.add_argument('--max-bag-duration', type=float, default=config.max_bag_duration_s,
                        metavar='SECONDS', help='split files at this duration (0: never)')
    parser.add_argument('--chunk-interval', type=float, default=config.chunk_interval_s,
                        metavar='SECONDS',
                        help='close and fsync a chunk at least this often (default: '
                        '%(default)s; bounds what a crash loses)')
    parser.add_argument('--exclude', metavar='REGEX',
                        help='when recording all topics, skip those matching')
    parser.add_argument('--include-hidden', action='store_true',
                        help='when recording all topics, include hidden ones')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM; exit 2 on bad input, 1 if writing failed."""
    full_argv = list(sys.argv if argv is None else argv)
    opened: dict = {}

    def prepare() -> int:
        record_config, _ = load_config()
        args = _parser(record_config).parse_args(user_args(full_argv))
        if args.max_bag_size < 0 or args.max_bag_duration < 0:
            raise BagError('--max-bag-size and --max-bag-duration must not be negative')
        selection = TopicSelection(args.topics, args.exclude, args.include_hidden)
        path = bag_directory(args.output, args.name, record_config.bags_root,
                             datetime.datetime.now())
        opened['writer'] = BagWriter(
            path, compression=args.compression, chunk_size=record_config.chunk_size_bytes,
            chunk_interval_s=args.chunk_interval, max_file_size=args.max_bag_size,
            max_file_duration_ns=round(args.max_bag_duration * 1e9))
        opened['selection'] = selection
        opened['config'] = dataclasses.replace(record_config,
                                               chunk_interval_s=args.chunk_interval)
        return 0

    status = run_guarded('record', prepare)
    if status:
        return status
    writer = opened['writer']
    # rclpy's own handlers would raise KeyboardInterrupt wherever the main thread is, possibly
    # half way through writing a chunk; ours only wake the executor, which then stops
    # between two callbacks, with the bag in a consistent state.
    rclpy.init(args=full_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = 0
    try:
        node = BagRecorder(writer, opened['selection'], opened['config'])

        def finish() -> None:
            raise RecordingFinished()

        stop = node.create_guard_condition(finish)
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.trigger())
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException, RecordingFinished):
        pass
    except RecordingStopped:
        status = EXIT_FAILED
    finally:
        dds_lost = node.dds_lost if node is not None else {}
        text = report(writer, dds_lost)
        if writer.failure:
            status = EXIT_FAILED
            after = ('what was written is readable' if writer.complete
                     else f'run: repair {writer.path}')
            sys.stderr.write(f'record: error: recording stopped: {writer.failure}; {after}\n')
        print(text, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
