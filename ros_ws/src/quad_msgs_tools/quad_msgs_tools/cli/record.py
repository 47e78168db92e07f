"""
record: write topics to a rosbag2 (Jazzy) MCAP bag that ros2 bag, Foxglove and rosbags read.

Records every topic it discovers (polled continuously) or the --topics given, serialized as
received (no deserialization), with QoS matched to what the publishers offer (latched
topics such as robot_description included), in keep-all history: the reader never
overwrites a message it has not taken. Log time is the DDS receive time. Messages are taken
as they arrive and written by a thread of their own. A chunk is written and fsynced at least
every chunk interval, so a killed recorder loses at most that much (and what it had not yet
received); SIGINT/SIGTERM first take everything DDS still holds, then close the bag; a write
failure (disk full, permissions) stops the recording with one line and leaves what was
written readable. Stamped topics (a header, a clock, a ``stamp=`` label) have their sequence
checked: the closing report says per topic how many states are missing and where, and
``--report FILE`` writes it as JSON.
"""

import collections
import dataclasses
import datetime
import json
import os
import signal
import sys
import threading
import time
from typing import Sequence

import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from quad_msgs_tools.cli._common import (
    ArgumentParser, EXIT_FAILED, run_guarded, user_args)
from quad_msgs_tools.config import load_config, RecordConfig
from quad_msgs_tools.errors import BagError, BagWriteError, UnknownMessageTypeError
from quad_msgs_tools.mcap_format import COMPRESSIONS
from quad_msgs_tools.metadata import TopicMetadata
from quad_msgs_tools.msgdefs import message_definition
from quad_msgs_tools.qos import request_for_offers
from quad_msgs_tools.recording import bag_directory, check_writable, TopicSelection
from quad_msgs_tools.ros_adapters import from_rclpy, message_class, to_rclpy
from quad_msgs_tools.sequence import SequenceCheck, stamp_reader
from quad_msgs_tools.writer import BagWriter

# Wall seconds the pump waits for messages before it looks for new subscriptions or a stop.
PUMP_PERIOD = 0.05


class RecordingStopped(Exception):
    """Raised out of a callback to end spinning after a write failure."""


class RecordingFinished(Exception):
    """Raised out of the stop guard's callback when SIGINT or SIGTERM arrived."""


class _PumpedGroup(CallbackGroup):
    """The executor serves the subscriptions' events and timers, never their messages."""

    def can_execute(self, entity) -> bool:
        """Refuse subscriptions (the pump takes their messages), accept anything else."""
        return not isinstance(entity, Subscription)

    def beginning_execution(self, entity) -> bool:
        """Refuse subscriptions, accept anything else."""
        return not isinstance(entity, Subscription)

    def ending_execution(self, entity) -> None:
        """Nothing to release."""


class _TopicStats:
    """What one topic delivered: the sequence of its stamps, and how late it arrived."""

    def __init__(self, reader) -> None:
        self.reader = reader
        self.check = SequenceCheck()
        self.max_lag_ns = 0

    def add(self, data: bytes, info: dict, log_time: int) -> None:
        self.check.add(self.reader(data) if self.reader is not None else None)
        source = info.get('source_timestamp')
        if source:
            self.max_lag_ns = max(self.max_lag_ns, log_time - source)

    def summary(self) -> dict:
        out = self.check.summary()
        out['max_lag_ms'] = self.max_lag_ns / 1e6
        return out


class BagRecorder(Node):
    """
    Subscribes to the selected topics and hands every serialized message to a BagWriter.

    An executor (in a thread of its own) serves discovery, the chunk timer and the
    subscriptions' events; :meth:`pump` (the main thread) takes every message as soon as it
    arrives and, once stopped, everything still pending; a writer thread
    (:meth:`write_queued`) writes them, so that a slow write or fsync never keeps messages in
    DDS, where the publisher's history bounds how long they wait.

    :param writer: the open bag.
    :param selection: which topics to record.
    :param config: discovery period, chunk interval.
    """

    def __init__(self, writer: BagWriter, selection: TopicSelection,
                 config: RecordConfig) -> None:
        super().__init__('bag_recorder')
        self._bag_writer = writer
        self._topic_selection = selection
        selection.in_namespace(self.get_namespace())
        self._queue_depth = config.queue_depth
        self._recorded = {}
        self._unusable: set[str] = set()
        self._group = _PumpedGroup()
        self._lock = threading.Lock()
        self._pumped: tuple[tuple[str, Subscription], ...] = ()
        self.stats: dict[str, _TopicStats] = {}
        self.dds_lost: dict[str, int] = {}
        self.failure: str | None = None
        self.stop_event = threading.Event()
        self._queue: collections.deque = collections.deque()
        self._queued = threading.Event()
        self._taking = True
        self.max_backlog = 0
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
                definition = message_definition(type_name).text
            except UnknownMessageTypeError as exc:
                self.get_logger().warning(f'not recording {name}: {exc}')
                self._unusable.add(name)
                continue
            except BagWriteError as exc:
                self._stop(str(exc))
                return
            # Keep all: the reader never overwrites a sample it has not taken; when it is full
            # it stops acknowledging, and the publisher's own history bounds the backlog.
            request = to_rclpy(request_for_offers(offers, self._queue_depth, 'keep_all'))
            self.stats[name] = _TopicStats(stamp_reader(type_name, definition))
            sub = self.create_subscription(
                cls, name, lambda _msg: None, request, raw=True, callback_group=self._group,
                event_callbacks=SubscriptionEventCallbacks(
                    message_lost=self._make_lost_callback(name)))
            self._recorded[name] = sub
            with self._lock:
                self._pumped += ((name, sub),)
            self.get_logger().info(
                f'recording {name} [{type_name}] ({request.reliability.name.lower()}, '
                f'{request.durability.name.lower()})')

    def _take(self, topic: str, sub: Subscription) -> int:
        """Take every message pending on one subscription into the queue; return how many."""
        put = self._queue.append
        n = 0
        with sub.handle:
            while True:
                taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                put((topic, taken[0], taken[1]))
                n += 1
        if n:
            self.max_backlog = max(self.max_backlog, len(self._queue))
            self._queued.set()
        return n

    def write_queued(self) -> None:
        """Write what the pump takes, until it has stopped and the queue is empty."""
        write = self._bag_writer.write
        stats = self.stats
        queue = self._queue
        while True:
            try:
                topic, data, info = queue.popleft()
            except IndexError:
                if not self._taking:
                    return
                self._queued.wait(PUMP_PERIOD)
                self._queued.clear()
                continue
            log_time = info.get('received_timestamp') or time.time_ns()
            stats[topic].add(data, info, log_time)
            try:
                write(topic, data, log_time, info.get('source_timestamp') or log_time)
            except BagWriteError as exc:
                # Raised once; what follows counts as not written.
                self._stop(str(exc))

    def take_all(self) -> int:
        """Take every pending message of every subscription; return how many."""
        with self._lock:
            subs = self._pumped
        return sum(self._take(topic, sub) for topic, sub in subs)

    def pump(self) -> None:
        """Take messages as they arrive until :attr:`stop_event`, then what is pending."""
        try:
            self._pump()
        finally:
            self._taking = False
            self._queued.set()

    def _pump(self) -> None:
        context = self.context
        wait_set, size = None, -1
        while not self.stop_event.is_set() and context.ok():
            with self._lock:
                subs = self._pumped
            if not subs:
                self.stop_event.wait(PUMP_PERIOD)
                continue
            if len(subs) != size:
                wait_set, size = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, context.handle), \
                    len(subs)
            try:
                with context.handle:
                    wait_set.clear_entities()
                    for _, sub in subs:
                        with sub.handle:
                            wait_set.add_subscription(sub.handle)
                    wait_set.wait(int(PUMP_PERIOD * 1e9))
            except (InvalidHandle, _rclpy.RCLError):
                if self.stop_event.is_set() or not context.ok():
                    break
                raise
            for topic, sub in subs:
                self._take(topic, sub)
        # Stopped: what DDS holds for us is part of the recording.
        while self.take_all():
            pass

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
        self.stop_event.set()

    def report(self) -> dict:
        """Per topic: what arrived, the stamps' sequence and what DDS reported lost."""
        out = {}
        for topic, stats in sorted(self.stats.items()):
            entry = stats.summary()
            entry['lost_in_transport'] = self.dds_lost.get(topic, 0)
            out[topic] = entry
        return out


def report(writer: BagWriter, dds_lost: dict[str, int],
           received: dict[str, dict] | None = None) -> str:
    """
    Describe what was recorded, per topic, with what is known to be lost.

    :param writer: the closed bag.
    :param dds_lost: messages DDS reported lost, per topic.
    :param received: the recorder's per-topic report (states missing from the sequence).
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
        missing = (received or {}).get(name, {}).get('missing')
        if missing:
            lost.append(f'{missing} missing from the sequence of stamps')
        tail = f' (lost: {", ".join(lost)})' if lost else ''
        lines.append(f'  {name} [{t.topic_metadata.type_name}]: {t.message_count} messages{tail}')
    return '\n'.join(lines)


def write_report(path: str, writer: BagWriter, received: dict[str, dict],
                 failure: str | None, max_backlog: int = 0) -> None:
    """
    Write the recorder's report (``--report``), JSON.

    Per topic: messages received and written, lost (not written, in transport), and for
    stamped topics the states, first and last stamp, period and the gaps in the sequence;
    ``max_backlog``: the most messages taken but not yet written at one time.
    """
    counts = writer.message_counts
    topics = {}
    for name in sorted(set(counts) | set(received)):
        entry = dict(received.get(name, {'messages': 0}))
        entry['written'] = counts.get(name, 0)
        entry['not_written'] = writer.lost.get(name, 0)
        topics[name] = entry
    doc = {'bag': str(writer.path), 'complete': writer.complete, 'failure': failure,
           'max_backlog': max_backlog, 'topics': topics}
    try:
        with open(path, 'w') as f:
            f.write(json.dumps(doc, indent=1) + '\n')
    except OSError as exc:
        sys.stderr.write(f'record: error: --report {path}: cannot write: '
                         f'{exc.strerror or exc}\n')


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
    parser.add_argument('--report', metavar='FILE',
                        help='write a JSON report at the end: per topic the messages received '
                        'and written, what was lost, and for stamped topics the states, first '
                        'and last stamp and the gaps in the sequence of stamps')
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
        check_writable(path, '--output' if args.output else 'bag directory')
        if args.report is not None:
            if not args.report.strip() or os.path.isdir(args.report):
                raise BagError(f"--report '{args.report}': give a file name")
            check_writable(os.path.dirname(os.path.abspath(args.report)), '--report')
        opened['writer'] = BagWriter(
            path, compression=args.compression, chunk_size=record_config.chunk_size_bytes,
            chunk_interval_s=args.chunk_interval, max_file_size=args.max_bag_size,
            max_file_duration_ns=round(args.max_bag_duration * 1e9))
        opened['selection'] = selection
        opened['report'] = args.report
        opened['config'] = dataclasses.replace(record_config,
                                               chunk_interval_s=args.chunk_interval)
        return 0

    status = run_guarded('record', prepare)
    if status:
        return status
    writer = opened['writer']
    # rclpy's own handlers would raise KeyboardInterrupt wherever the main thread is, possibly
    # half way through writing a chunk; ours only set the stop event, which the pump checks
    # between two takes: it then drains what is pending and the bag is closed.
    rclpy.init(args=full_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    spinner = None
    writing = None
    status = 0
    try:
        node = BagRecorder(writer, opened['selection'], opened['config'])
        stop = node.stop_event
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor,), name='executor',
                                   daemon=True)
        spinner.start()
        writing = threading.Thread(target=node.write_queued, name='writer', daemon=True)
        writing.start()
        node.pump()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if writing is not None:
            writing.join()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spinner is not None:
            spinner.join(2.0)
        if node is not None and node.failure:
            status = EXIT_FAILED
        dds_lost = node.dds_lost if node is not None else {}
        received = node.report() if node is not None else {}
        text = report(writer, dds_lost, received)
        if writer.failure:
            status = EXIT_FAILED
            after = ('what was written is readable' if writer.complete
                     else f'run: repair {writer.path}')
            sys.stderr.write(f'record: error: recording stopped: {writer.failure}; {after}\n')
        if opened['report']:
            write_report(opened['report'], writer, received,
                         writer.failure or (node.failure if node else None),
                         node.max_backlog if node is not None else 0)
        print(text, flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def _spin(executor: SingleThreadedExecutor) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, InvalidHandle, RecordingStopped):
        pass


if __name__ == '__main__':
    sys.exit(main())
