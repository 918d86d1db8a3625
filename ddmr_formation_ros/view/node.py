"""view_node: every topic of the ROS domain, served live to Foxglove clients (Foxglove SDK).

Like ``foxglove_bridge``, it joins whatever graph runs on its ``ROS_DOMAIN_ID``: every 0.5 s it
looks at the graph (``get_topic_names_and_types``) and bridges each topic not bridged yet, so
topics that appear later are added. A topic is subscribed raw (the serialized CDR bytes) and
forwarded unchanged on a Foxglove channel with message encoding ``cdr`` and a ``ros2msg``
schema, the same definition text the bag writer stores (:func:`bag.writer.message_definition`).

Lazy, as foxglove_bridge: a topic is advertised as soon as it is seen, but subscribed in ROS
only while a client subscribes to its channel (the SDK's ``on_subscribe`` / ``on_unsubscribe``,
noted in the SDK's thread, applied in the node's every ``REQUEST_PERIOD``), so a view nobody
watches costs the graph nothing per message and a client watching three topics costs it three
subscriptions. The node spins an EventsExecutor (rclpy's C++ one): a forwarded message costs a
fraction of the Python SingleThreadedExecutor's wait-set rebuild.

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
import threading
import time
from typing import Any

import foxglove
import rclpy
from rclpy.experimental import EventsExecutor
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
from .parameters import ParameterBridge
from .process import READY_PREFIX

NODE_NAME = "view_node"
DISCOVERY_PERIOD = 0.5
"""How often the graph is looked at for new topics (s)."""
REQUEST_PERIOD = 0.05
"""How often the clients' subscriptions and parameter requests are applied (s): the SDK calls
in from its own thread, and the EventsExecutor has no guard conditions to wake it with."""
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


class _Listener(foxglove.websocket.ServerListener):
    """The SDK's calls (from its thread): which clients watch which topic (``changed`` is set
    then; the node's thread follows it), and the
    parameters, through ``parameters`` (a :class:`ParameterBridge`, set by the node)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.by_topic: dict[str, set[int]] = {}
        self.changed = threading.Event()
        self.parameters: ParameterBridge | None = None

    def on_get_parameters(self, client: foxglove.websocket.Client, param_names: list[str],
                          request_id: str | None = None) -> list[foxglove.websocket.Parameter]:
        if self.parameters is None:
            return []
        got = self.parameters.get(param_names)
        return [foxglove.websocket.Parameter(n, value=v) for n, v in got]

    def on_set_parameters(self, client: foxglove.websocket.Client,
                          parameters: list[foxglove.websocket.Parameter],
                          request_id: str | None = None) -> list[foxglove.websocket.Parameter]:
        if self.parameters is None:
            return []
        values = [(p.name, p.get_value()) for p in parameters]
        return [foxglove.websocket.Parameter(n, value=v) for n, v in self.parameters.set(values)]

    def on_subscribe(self, client: foxglove.websocket.Client,
                     channel: foxglove.websocket.ChannelView) -> None:
        with self.lock:
            self.by_topic.setdefault(channel.topic, set()).add(client.id)
        self.changed.set()

    def on_unsubscribe(self, client: foxglove.websocket.Client,
                       channel: foxglove.websocket.ChannelView) -> None:
        with self.lock:
            self.by_topic.get(channel.topic, set()).discard(client.id)
        self.changed.set()

    def watched(self) -> set[str]:
        """The topics at least one client subscribes to now."""
        with self.lock:
            return {t for t, clients in self.by_topic.items() if clients}


class ViewNode(Node):
    """Bridges every topic of the domain to a Foxglove SDK WebSocket server.

    Raises:
        AddressError: the server cannot listen on ``address`` (in use, not a local address).
    """

    def __init__(self, address: ViewAddress) -> None:
        super().__init__(NODE_NAME)
        self.context_fg = foxglove.Context()
        self.watchers = _Listener()
        try:
            self.server = foxglove.start_server(
                name="ddmr_formation_ros view", host=address.host, port=address.port,
                context=self.context_fg, server_listener=self.watchers,
                capabilities=[foxglove.websocket.Capability.Parameters],
            )
        except RuntimeError as err:
            raise AddressError(f"cannot listen on {address}: {err}") from None
        self.address = address
        self.channels: dict[str, foxglove.Channel] = {}
        self.skipped: set[str] = set()
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.msg_classes: dict[str, Any] = {}
        sim = self.get_parameter("use_sim_time").value
        self.now_ns = (lambda: self.get_clock().now().nanoseconds) if sim else time.time_ns
        self.watchers.parameters = ParameterBridge(self, self.refused)
        self.discover()
        self.create_timer(DISCOVERY_PERIOD, self.discover)
        self.create_timer(REQUEST_PERIOD, self.apply_requests)

    @property
    def url(self) -> str:
        """The URL clients open (with the port actually bound)."""
        return self.address.url(self.server.port)

    def refused(self, reason: str) -> None:
        """Tell the clients (a status message) and the log why a parameter was not set."""
        self.get_logger().warning(reason)
        self.server.publish_status(reason, foxglove.websocket.StatusLevel.Warning)

    def discover(self) -> None:
        """Bridge every topic that has a publisher and is not bridged (or skipped) yet; know
        the nodes whose parameters the clients may ask for."""
        self.watchers.parameters.discover()
        for topic, types in self.get_topic_names_and_types():
            if topic in self.channels or topic in self.skipped:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:  # nothing to forward, and no QoS to match yet
                continue
            self.bridge(topic, types[0], publishers)

    def bridge(self, topic: str, msgtype: str, publishers: list[TopicEndpointInfo]) -> None:
        """Advertise ``topic`` to the clients (subscribed once a client watches it)."""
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
        self.msg_classes[topic] = msg_class
        self.follow_watchers()

    def apply_requests(self) -> None:
        """What the clients asked since the last period: subscriptions, parameter clients."""
        if self.watchers.changed.is_set():
            self.watchers.changed.clear()
            self.follow_watchers()
        self.watchers.parameters.discover_if_asked()

    def follow_watchers(self) -> None:
        """Subscribe raw to every advertised topic a client watches, drop the others."""
        watched = self.watchers.watched() & self.channels.keys()
        for topic in self.subscriptions_by_topic.keys() - watched:
            self.destroy_subscription(self.subscriptions_by_topic.pop(topic))
        for topic in watched - self.subscriptions_by_topic.keys():
            channel = self.channels[topic]
            self.subscriptions_by_topic[topic] = self.create_subscription(
                self.msg_classes[topic], topic, lambda data, ch=channel: self.forward(ch, data),
                view_qos(self.get_publishers_info_by_topic(topic)), raw=True,
            )

    def forward(self, channel: foxglove.Channel, data: bytes) -> None:
        """Queue one serialized message for the clients subscribed to ``channel``.

        Log time: the node's clock at receipt (wall time; sim time with use_sim_time).
        """
        if channel.has_sinks():
            channel.log(data, log_time=self.now_ns())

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
    executor = EventsExecutor()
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
