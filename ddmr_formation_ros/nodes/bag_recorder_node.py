"""bag_recorder_node: records every topic of the graph to a rosbag2 MCAP bag.

Like ``ros2 bag record -a -s mcap``: it subscribes to every topic as it appears (raw, so the
serialized bytes go to the bag unchanged), keeps the QoS each topic's publishers offer, and
closes the bag completely on SIGINT or SIGTERM after taking the messages already delivered.

Log time: in lockstep, the recorder's clock is the sim time of the step a message belongs to,
read from its header stamp (every topic of the graph is stamped t_k); a message without a stamp
gets the latest /clock. In real time, log time is the time of receipt. /rosout is left out by
default (parameter ``bag.exclude``): it carries wall-clock logs that would make two identical
runs differ.

/parameter_events is recorded, in both time modes, but only the events that change or delete a
parameter: a live change (``ros2 param set``) is in the bag with the node, the parameter, its
new value and the node's time of the change (the event's stamp); its log time is the step
(lockstep: the latest /clock) or the time (real time) it was recorded at. The events a node
publishes while it declares its parameters at start are left out: the scenario's parameters
are the bag's own (metadata), and which of those events reach the recorder depends on
discovery, so keeping them would make two identical lockstep runs differ.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterEvent
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from .. import protocol as proto
from ..bag.errors import BagError
from ..bag.writer import BagWriter, check_options, qos_yaml
from ..core.errors import ParameterError
from ..exit_codes import EXIT_BAD_INPUT, EXIT_OK
from ..params import RECORDER_PARAMETERS, check_value
from ..provenance import check_custom_data
from ..ros_env import apply_ros_defaults
from .base import StopRequest

_TIME = struct.Struct("<iI")
# Offset of the first builtin_interfaces/Time in the CDR payload, after the 4-byte encapsulation
# header: types that begin with a Header (or a Time) have it at 4; MarkerArray's first marker
# and TFMessage's first transform after the 4-byte sequence length.
_STAMP_OFFSET = {
    "nav_msgs/msg/Odometry": 4,
    "sensor_msgs/msg/JointState": 4,
    "sensor_msgs/msg/TimeReference": 4,
    "trajectory_msgs/msg/MultiDOFJointTrajectory": 4,
    "rosgraph_msgs/msg/Clock": 4,
    "geometry_msgs/msg/PoseStamped": 4,
    "geometry_msgs/msg/Vector3Stamped": 4,
    "visualization_msgs/msg/MarkerArray": 8,
    "tf2_msgs/msg/TFMessage": 8,
}
_DRAIN_MAX = 5.0
"""After a stop request, the longest the recorder goes on taking delivered messages (s)."""


PARAMETER_EVENTS = "/parameter_events"


def is_parameter_change(data: bytes) -> bool:
    """Whether a serialized rcl_interfaces/msg/ParameterEvent changes or deletes a parameter
    (and is not only a node declaring its parameters at start)."""
    event = deserialize_message(data, ParameterEvent)
    return bool(event.changed_parameters or event.deleted_parameters)


def message_class(msgtype: str) -> type:
    """The rclpy message class of 'pkg/msg/Name'."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


@dataclass(slots=True)
class _Recorded:
    """A recorded topic: its name, type, offered QoS (YAML), where its stamp is (None: it
    has none), whether it is /clock, an optional test its messages must pass (``keep``) and
    its handle in the bag (None until it is registered)."""

    topic: str
    msgtype: str
    qos: str
    offset: int | None
    is_clock: bool
    keep: Callable[[bytes], bool] | None = None
    handle: int | None = None


def _plain(value: Any) -> Any:
    """A parameter value as the schema's check takes it (rclpy gives arrays as array.array)."""
    return value.tolist() if hasattr(value, "tolist") else value


def _custom_data(text: str) -> dict[str, str]:
    """``bag.custom_data``: the bag's metadata custom_data, a JSON object of strings
    (:mod:`ddmr_formation_ros.provenance`; ``launch`` sets it); '': none."""
    name = "bag.custom_data"
    if not text:
        return {}
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ParameterError(name, f"not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ParameterError(name, "must be a JSON object of strings")
    try:
        return check_custom_data(data, f"parameter '{name}'")
    except ValueError as exc:
        raise BagError(str(exc)) from None


class BagRecorderNode(Node):
    """Subscribes to every topic it discovers and writes what arrives into one bag."""

    def __init__(self) -> None:
        super().__init__("bag_recorder_node")
        v = {spec.name: check_value(spec, _plain(self.declare_parameter(
                 spec.name, spec.default,
                 ParameterDescriptor(description=spec.description, dynamic_typing=True),
             ).value)) for spec in RECORDER_PARAMETERS}
        if not v["bag.path"]:
            raise ParameterError("bag.path", "is required (the bag directory to create)")
        try:
            self.exclude = re.compile(v["bag.exclude"])
        except re.error as exc:
            raise ParameterError("bag.exclude", f"not a regular expression: {exc}") from None
        self.lockstep = v["scenario.time_mode"] == "lockstep"
        options = {name: v[f"bag.{name}"] for name in (
            "max_bag_size", "max_bag_duration", "chunk_size", "compression")}
        check_options(**options, label=lambda name: f"parameter 'bag.{name}'")
        self.bag = BagWriter(v["bag.path"], **options,
                             custom_data=_custom_data(v["bag.custom_data"]))
        self.subs: dict[str, object] = {}
        self._takers: list[tuple[Callable, type, _Recorded]] = []
        self.clock_ns = 0
        # Real time: the log time is the node's clock, the system clock unless use_sim_time
        # (time.time_ns reads the same clock as rclpy's without building a Time per message).
        sim = self.get_parameter("use_sim_time").value
        self.now_ns = (lambda: self.get_clock().now().nanoseconds) if sim else time.time_ns
        self.received = 0
        self.last_receipt = time.monotonic()
        self.discover()

    def discover(self) -> None:
        """Subscribe to every new topic that has a publisher."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or self.exclude.search(topic) or len(types) != 1:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            profiles = [i.qos_profile for i in infos]
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
            rel, dur = ReliabilityPolicy, DurabilityPolicy
            qos = QoSProfile(
                depth=proto.RECORDER_DEPTH,
                reliability=rel.RELIABLE if reliable else rel.BEST_EFFORT,
                durability=dur.TRANSIENT_LOCAL if latched else dur.VOLATILE,
            )
            msgtype = types[0]
            rec = _Recorded(topic, msgtype, qos_yaml(*profiles), _STAMP_OFFSET.get(msgtype),
                            topic == proto.CLOCK_TOPIC)
            if topic == PARAMETER_EVENTS:
                rec.keep = is_parameter_change  # registered in the bag at its first change
            else:
                rec.handle = self.bag.add_topic(topic, msgtype, rec.qos)
            sub = self.create_subscription(
                message_class(msgtype), topic, lambda data, r=rec: self.on_message(r, data),
                qos, raw=True,
            )
            self.subs[topic] = sub
            self._takers.append((sub.handle.take_message, sub.msg_type, rec))

    def drain(self) -> int:
        """Take every message waiting in every subscription (oldest first per topic)."""
        n = 0
        for take, msg_type, rec in self._takers:
            while True:
                got = take(msg_type, True)
                if got is None:
                    break
                self.on_message(rec, got[0])
                n += 1
        return n

    def on_message(self, rec: _Recorded, data: bytes) -> None:
        """Write one message of a recorded topic (unless the topic's ``keep`` refuses it)."""
        if rec.keep is not None and not rec.keep(data):
            return
        if rec.handle is None:
            rec.handle = self.bag.add_topic(rec.topic, rec.msgtype, rec.qos)
        handle, offset, is_clock = rec.handle, rec.offset, rec.is_clock
        stamp = None
        if self.lockstep and offset is not None and len(data) >= offset + 8:
            sec, nsec = _TIME.unpack_from(data, offset)
            stamp = sec * 1_000_000_000 + nsec
            if is_clock:
                self.clock_ns = stamp
        if stamp is None:
            stamp = self.clock_ns if self.lockstep else self.now_ns()
        self.bag.write(handle, stamp, data)
        self.received += 1
        self.last_receipt = time.monotonic()

    def close(self) -> None:
        """Close the bag (metadata.yaml written; the MCAP file complete)."""
        self.bag.close()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``bag_recorder_node``: record until SIGINT/SIGTERM, then close the bag.

    With DDMR_PROFILE_DIR set it runs under cProfile (CPU time), like the other nodes.
    """
    profile_dir = os.environ.get("DDMR_PROFILE_DIR")
    if profile_dir:
        import cProfile

        profiler = cProfile.Profile(time.process_time)
        try:
            profiler.runcall(_main, args)
        finally:
            profiler.dump_stats(os.path.join(profile_dir, f"{os.getpid()}.prof"))
        return
    _main(args)


def _main(args: list[str] | None) -> None:
    apply_ros_defaults()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    try:
        node = BagRecorderNode()
    except (BagError, ParameterError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        rclpy.shutdown()
        sys.exit(EXIT_BAD_INPUT)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        # A polling loop, not an event per message: nothing waits for the recorder in lockstep,
        # and taking every 2 ms whatever has arrived costs a fraction of waking up per message.
        # The executor only serves the node's parameter services between polls.
        next_discovery = 0.0
        while not stop.requested:
            if node.drain() == 0:
                time.sleep(0.002)
            now = time.monotonic()
            if now >= next_discovery:
                node.discover()
                executor.spin_once(timeout_sec=0.0)
                next_discovery = now + 0.1
        # Take what DDS has already delivered: stop once nothing came for 0.3 s, or after
        # 5 s at most (publishers on other hosts may go on: real time across hosts; a
        # recorder that fell behind under load needs the time to catch up).
        node.last_receipt = stopping = time.monotonic()
        while (time.monotonic() - node.last_receipt < 0.3
               and time.monotonic() - stopping < _DRAIN_MAX):
            if node.drain() == 0:
                time.sleep(0.01)
    finally:
        node.close()
        print(f"recorded {node.received} messages on {len(node.subs)} topics to {node.bag.path}",
              flush=True)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    sys.exit(EXIT_OK)


if __name__ == "__main__":
    main()
