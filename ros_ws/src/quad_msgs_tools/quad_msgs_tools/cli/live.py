"""
live: a Foxglove WebSocket server that carries the ROS 2 graph's topics, for Foxglove.

For the pip environment, where there is no RViz and no foxglove_bridge: Foxglove (desktop or
app.foxglove.dev, "Open connection", ``ws://localhost:8765``) shows the same topics as RViz,
with the layout of config/foxglove/quad_layout.json. Needs the optional ``foxglove-sdk``
package (``pip install foxglove-sdk==0.30.3``).

Every topic the graph has (polled continuously; ``--topics`` to choose) is subscribed to
serialized, with QoS matched to its publishers, and forwarded as it arrives on a channel with
message encoding ``cdr`` and schema encoding ``ros2msg`` (the schema text is the message
definition, as a bag stores it), so Foxglove decodes it as it decodes a bag. Latched
(transient-local) topics such as ``robot_description`` are sent again to each client that
subscribes after their message went out.
"""

import sys
import threading
import time
from typing import Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from quad_msgs_tools.cli._common import ArgumentParser, EXIT_BAD_INPUT, run_guarded, user_args
from quad_msgs_tools.errors import BagError, UnknownMessageTypeError
from quad_msgs_tools.msgdefs import message_definition
from quad_msgs_tools.qos import request_for_offers
from quad_msgs_tools.ros_adapters import from_rclpy, message_class, to_rclpy

INSTALL_HINT = 'pip install foxglove-sdk==0.30.3'
# Subscription history per topic (keep last): a slow forwarder drops the oldest.
_DEPTH = 100


class LiveBridge(Node):
    """
    Subscribes to the graph's topics and forwards each message to the Foxglove server.

    :param foxglove: the foxglove module.
    :param context: the foxglove Context the server serves.
    :param topics: the topics to forward (None: every topic but hidden ones).
    :param discovery_period_s: how often the graph is polled for new topics.
    """

    def __init__(self, foxglove, context, topics: Sequence[str] | None,
                 discovery_period_s: float) -> None:
        super().__init__('foxglove_live')
        self._fox = foxglove
        self._fox_context = context
        self._wanted = set(topics) if topics else None
        self._channels: dict[str, object] = {}
        self._subscriptions_by_topic: dict[str, object] = {}
        self._unusable: set[str] = set()
        self._latched: dict[str, bytes] = {}
        self._resend: set[str] = set()
        self._lock = threading.Lock()
        self.forwarded = 0
        self.create_timer(discovery_period_s, self._discover)
        self.create_timer(0.1, self._resend_latched)

    def on_subscribe(self, topic: str) -> None:
        """Note a client's new subscription (called from the server's thread)."""
        with self._lock:
            self._resend.add(topic)

    def _resend_latched(self) -> None:
        with self._lock:
            topics, self._resend = self._resend, set()
        for topic in topics:
            data = self._latched.get(topic)
            if data is not None:
                self._channels[topic].log(data, log_time=time.time_ns())

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._channels or name in self._unusable:
                continue
            if self._wanted is not None and name not in self._wanted:
                continue
            if self._wanted is None and any(p.startswith('_') for p in name.split('/')):
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers or len(types) != 1:
                continue
            type_name = types[0]
            try:
                cls = message_class(type_name)
                definition = message_definition(type_name)
            except UnknownMessageTypeError as exc:
                self.get_logger().warning(f'not forwarding {name}: {exc}')
                self._unusable.add(name)
                continue
            offers = tuple(from_rclpy(p.qos_profile) for p in publishers)
            request = request_for_offers(offers, _DEPTH)
            latched = request.durability == 'transient_local'
            schema = self._fox.Schema(name=type_name, encoding=definition.encoding,
                                      data=definition.text.encode())
            channel = self._fox.Channel(name, schema=schema, message_encoding='cdr',
                                        context=self._fox_context)
            self._channels[name] = channel
            self._subscriptions_by_topic[name] = self.create_subscription(
                cls, name, self._forwarder(name, channel, latched), to_rclpy(request), raw=True)
            self.get_logger().info(f'forwarding {name} [{type_name}]')

    def _forwarder(self, name: str, channel, latched: bool):
        def forward(data: bytes) -> None:
            data = bytes(data)
            if latched:
                self._latched[name] = data
            channel.log(data, log_time=time.time_ns())
            self.forwarded += 1
        return forward


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog='live', description=__doc__.split('\n\n')[0])
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to listen on (default: %(default)s; 0.0.0.0 for all)')
    parser.add_argument('--port', type=int, default=8765,
                        help='TCP port (default: %(default)s; 0: any free port)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='forward only these topics (default: every topic)')
    parser.add_argument('--discovery-period', type=float, default=0.5, metavar='SECONDS',
                        help='how often to look for new topics (default: %(default)s)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Serve the graph's topics to Foxglove until SIGINT; exit 2 with one line on bad input."""
    full_argv = list(sys.argv if argv is None else argv)
    prepared: dict = {}

    def prepare() -> int:
        args = _parser().parse_args(user_args(full_argv))
        if not 0 <= args.port <= 65535:
            raise BagError(f'--port must be 0 to 65535, got {args.port}')
        if not args.discovery_period > 0:
            raise BagError(f'--discovery-period must be positive, got {args.discovery_period}')
        try:
            import foxglove
        except ImportError:
            sys.stderr.write(f'live: error: the Foxglove server needs the foxglove-sdk '
                             f'package: {INSTALL_HINT}\n')
            return EXIT_BAD_INPUT
        prepared.update(args=args, foxglove=foxglove)
        return 0

    status = run_guarded('live', prepare)
    if status:
        return status
    args, foxglove = prepared['args'], prepared['foxglove']
    topics = [t if t.startswith('/') else '/' + t for t in args.topics or ()]
    context = foxglove.Context()
    rclpy.init(args=full_argv)
    node = LiveBridge(foxglove, context, topics or None, args.discovery_period)

    class Listener:
        def on_subscribe(self, client, channel) -> None:
            node.on_subscribe(channel.topic)

    try:
        server = foxglove.start_server(name='quad_bg_sim live', host=args.host, port=args.port,
                                       context=context, server_listener=Listener())
    except Exception as exc:  # noqa: B902 (the server reports a busy port etc. as its own error)
        sys.stderr.write(f'live: error: cannot listen on {args.host}:{args.port}: {exc}\n')
        node.destroy_node()
        rclpy.try_shutdown()
        return EXIT_BAD_INPUT
    print(f'live: Foxglove WebSocket server on ws://{args.host}:{server.port} '
          '(Foxglove: Open connection; layout: quad_bg_sim share/foxglove/quad_layout.json)',
          flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        server.stop()
        print(f'live: forwarded {node.forwarded} messages', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
