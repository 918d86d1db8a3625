"""view_node: every topic of the ROS domain, served live to Foxglove clients (Foxglove SDK).

Like ``foxglove_bridge``, it joins whatever graph runs on its ``ROS_DOMAIN_ID``: every 0.5 s it
looks at the graph (``get_topic_names_and_types``) and bridges each topic not bridged yet, so
topics that appear later are added. A topic is subscribed raw (the serialized CDR bytes) and
forwarded unchanged on a Foxglove channel with message encoding ``cdr`` and a ``ros2msg``
schema, the same definition text the bag writer stores (:func:`bag.writer.message_definition`).

QoS (what the topic's publishers offer, :func:`view_qos`): a topic whose publishers are all
reliable and transient local (``/tf_static``-like, latched) is read reliable + transient local,
so a late view still gets its last messages; every other topic best effort, volatile, keep last
10. A best-effort reader never makes a publisher resend or wait, and the graph's publishers keep
last N (never keep all), so the view cannot slow the graph down.

Never blocking: the SDK forwards a channel's messages only to the clients subscribed to it, and
queues them per client (``message_backlog_size``, 1024 by default): when a slow client's queue
is full the oldest data message is dropped; if its control queue fills, that client is
disconnected. ``Channel.log`` only queues, so the ROS callbacks never wait for a client.

Usage: ``python -m ddmr_formation_ros.view.node [[HOST:]PORT] [--ros-args ...]``.
"""

from __future__ import annotations

import sys
from typing import Any

import foxglove
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_endpoint_info import TopicEndpointInfo

from ..bag.errors import BagError
from ..bag.writer import message_definition
from ..exit_codes import EXIT_BAD_INPUT, EXIT_OK
from ..nodes.bag_recorder_node import message_class
from ..nodes.base import StopRequest
from ..ros_env import apply_ros_defaults
from .address import AddressError, ViewAddress, parse_address
from .process import READY_PREFIX

NODE_NAME = "view_node"
DISCOVERY_PERIOD = 0.5
"""How often the graph is looked at for new topics (s)."""
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

_BEST_EFFORT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
_LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def view_qos(publishers: list[TopicEndpointInfo]) -> QoSProfile:
    """The QoS the view reads a topic with, given its publishers (see the module docstring)."""
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        and p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        for p in publishers
    )
    return _LATCHED if latched else _BEST_EFFORT


class ViewNode(Node):
    """Bridges every topic of the domain to a Foxglove SDK WebSocket server.

    Raises:
        AddressError: the server cannot listen on ``address`` (in use, not a local address).
    """

    def __init__(self, address: ViewAddress) -> None:
        super().__init__(NODE_NAME)
        self.context_fg = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name="ddmr_formation_ros view", host=address.host, port=address.port,
                context=self.context_fg,
            )
        except RuntimeError as err:
            raise AddressError(f"cannot listen on {address}: {err}") from None
        self.address = address
        self.channels: dict[str, foxglove.Channel] = {}
        self.skipped: set[str] = set()
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.discover()
        self.create_timer(DISCOVERY_PERIOD, self.discover)

    @property
    def url(self) -> str:
        """The URL clients open (with the port actually bound)."""
        return self.address.url(self.server.port)

    def discover(self) -> None:
        """Bridge every topic that has a publisher and is not bridged (or skipped) yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or topic in self.skipped:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:  # nothing to forward, and no QoS to match yet
                continue
            self.bridge(topic, types[0], publishers)

    def bridge(self, topic: str, msgtype: str, publishers: list[TopicEndpointInfo]) -> None:
        """Advertise ``topic`` to the clients and subscribe to it raw."""
        try:
            definition = message_definition(msgtype)
            msg_class = message_class(msgtype)
        except (BagError, ImportError, AttributeError, ValueError) as err:
            self.get_logger().warning(f"{topic}: not bridged, type {msgtype} unknown ({err})")
            self.skipped.add(topic)
            return
        schema = foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING,
                                 data=definition.encode("utf-8"))
        channel = foxglove.Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                   context=self.context_fg)
        self.channels[topic] = channel
        self.subscriptions_by_topic[topic] = self.create_subscription(
            msg_class, topic, lambda data, ch=channel: self.forward(ch, data),
            view_qos(publishers), raw=True,
        )

    def forward(self, channel: foxglove.Channel, data: bytes) -> None:
        """Queue one serialized message for the clients subscribed to ``channel``.

        Log time: the node's clock at receipt (wall time; sim time with use_sim_time).
        """
        if channel.has_sinks():
            channel.log(data, log_time=self.get_clock().now().nanoseconds)

    def close(self) -> None:
        """Stop the server (clients see the connection close) and drop the channels."""
        self.server.stop()
        for channel in self.channels.values():
            channel.close()


def run_view(address: ViewAddress, args: list[str] | None = None) -> int:
    """Serve the domain's topics until SIGINT/SIGTERM; returns the exit status.

    Raises:
        AddressError: the server cannot listen on ``address`` (after ROS is shut down).
    """
    stop = StopRequest()
    apply_ros_defaults()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: ViewNode | None = None
    executor = SingleThreadedExecutor()
    try:
        node = ViewNode(address)
        executor.add_node(node)
        print(f"{READY_PREFIX}{node.url} (Foxglove WebSocket, subprotocol foxglove.sdk.v1)",
              flush=True)
        while not stop.requested:
            executor.spin_once(timeout_sec=0.1)
        return EXIT_OK
    finally:
        executor.shutdown()
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.shutdown()
        stop.restore()


def main(args: list[str] | None = None) -> None:
    """Entry point: an optional ``[[HOST:]PORT]`` before ``--ros-args``."""
    argv = list(sys.argv if args is None else args)
    own = rclpy.utilities.remove_ros_args(argv)[1:]
    try:
        if len(own) > 1:
            raise AddressError(f"expected at most one [[HOST:]PORT], got {' '.join(own)}")
        code = run_view(parse_address(own[0] if own else None), argv)
    except AddressError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_INPUT
    sys.exit(code)


if __name__ == "__main__":
    main()
