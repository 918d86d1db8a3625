"""bag_player_node: replays a recorded bag, like ``ros2 bag play``.

Every message is published unchanged (its serialized CDR bytes, ``publisher.publish(bytes)``)
on its topic (or the name it is remapped to), with the QoS its recorded publishers offered
(metadata.yaml ``offered_qos_profiles``; reliable, volatile, keep last 1000 when the bag has
none), and with the recorded timing: messages logged ``dt`` apart are published ``dt / rate``
apart (see :mod:`ddmr_formation_ros.bag.player` for selection, remapping and the schedule).

Runs alone as ``ros2 run`` starts it::

    bag_player_node --ros-args -p bag.path:=runs/circle -p play.rate:=5.0 \\
        -p play.topics:="[/robot1/odom, /clock]" -p play.wait_for_subscribers:=10.0

``ddmr-formation play BAG [options]`` runs the same node inside the ``ddmr-formation`` process.
Parameters: ``bag.path``, ``play.rate``, ``play.loop``, ``play.clock`` (Hz, 0 = off),
``play.topics``, ``play.regex``, ``play.exclude_topics``, ``play.exclude_regex``,
``play.start_offset`` (s), ``play.remap`` (``OLD:=NEW``), ``play.start_paused``,
``play.wait_for_subscribers`` (s).

Services (std_srvs/srv/Trigger): ``~/pause``, ``~/resume``, ``~/toggle_paused``. When stdin is
a terminal the space key toggles pause too.

Exit status: 0 the bag was played to its end, 2 bad input (one line on stderr), 130 stopped by
SIGINT or SIGTERM before the end.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import suppress
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from .. import messages
from ..bag.errors import BagError
from ..bag.player import (
    CLOCK_TOPIC,
    CLOCK_TYPE,
    Keyboard,
    PlaybackClock,
    PlayedTopic,
    PlayOptions,
    QosSpec,
    make_plan,
    options_from_parameters,
)
from ..bag.reader import open_bag
from ..core.errors import ParameterError
from ..exit_codes import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK
from ..params import PLAYER_PARAMETERS
from ..ros_env import apply_ros_defaults
from .base import StopRequest

_SPIN_EVERY = 0.02
"""Serve services at least this often (s), even while catching up on due messages."""
_MAX_WAIT = 0.05
"""Longest single wait of the play loop (s): bounds the reaction to a stop or a key press."""
_ACK_TIMEOUT = 10.0
"""At the end, how long to wait for subscribers to acknowledge the last messages (s)."""


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy QoSProfile of a QosSpec."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if spec.history == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if spec.reliability == "best_effort"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE),
    )


def _say(text: str, error: bool = False) -> None:
    print(text, file=sys.stderr if error else sys.stdout, flush=True)


class BagPlayerNode(Node):
    """Publishes a bag's messages on a schedule; see the module docstring.

    Attributes:
        options: the validated options (from the parameters).
        plan: what is played (topics, names, QoS, start time).
        clock: the bag clock (created paused if ``start_paused``; re-anchored at the start).
        published: messages of the bag published so far (every loop counted).
    """

    def __init__(self, overrides: Mapping[str, Any] | None = None) -> None:
        """Declare the parameters, open the bag, create one publisher per played topic.

        Args:
            overrides: parameter values that take precedence over ``--ros-args`` (the CLI's).

        Raises:
            ParameterError: a bad parameter.
            BagError: not a bag, or a selection that cannot be played.
        """
        super().__init__(
            "bag_player_node",
            parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()],
        )
        defaults = PlayOptions().parameters()
        values = {
            spec.name: self.declare_parameter(
                spec.name, defaults[spec.name],
                ParameterDescriptor(description=spec.description, dynamic_typing=True),
            ).value
            for spec in PLAYER_PARAMETERS
        }
        self.options = options_from_parameters(values)
        self.bag = open_bag(self.options.bag)
        try:
            self.plan = make_plan(self.bag, self.options)
            self._topic_pubs: dict[str, Publisher] = {}
            for topic in self.plan.topics:
                if topic.target not in self._topic_pubs:
                    self._topic_pubs[topic.target] = self.create_publisher(
                        _message_class(topic), topic.target, qos_profile(topic.qos)
                    )
            self._clock_pub: Publisher | None = None
            if self.plan.clock_hz > 0:
                self._clock_pub = self.create_publisher(
                    message_class(CLOCK_TYPE), CLOCK_TOPIC, qos_profile(QosSpec(depth=100))
                )
        except BaseException:
            self.bag.close()
            raise
        self.clock = PlaybackClock(self.options.rate, self.plan.start_ns, time.monotonic(),
                                   paused=self.options.start_paused)
        self.published = 0
        self.loops = 0
        for name, action in (("pause", self.pause), ("resume", self.resume),
                             ("toggle_paused", self.toggle_paused)):
            self.create_service(Trigger, f"~/{name}",
                                lambda request, response, a=action: self._trigger(a, response))

    # -- pause and resume -----------------------------------------------------------------
    def pause(self) -> tuple[bool, str]:
        """Stop the bag clock; (success, message)."""
        if self.clock.pause(time.monotonic()):
            _say("paused")
            return True, "paused"
        return True, "already paused"

    def resume(self) -> tuple[bool, str]:
        """Run the bag clock again; (success, message)."""
        if self.clock.resume(time.monotonic()):
            _say("resumed")
            return True, "resumed"
        return True, "already playing"

    def toggle_paused(self) -> tuple[bool, str]:
        """Pause when playing, resume when paused; (success, message)."""
        return self.resume() if self.clock.paused else self.pause()

    def _trigger(self, action: Callable[[], tuple[bool, str]],
                 response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = action()
        return response

    # -- playing --------------------------------------------------------------------------
    def publishers(self) -> list[Publisher]:
        """Every publisher of the node: one per played topic name, and /clock if published."""
        return [*self._topic_pubs.values(), *([self._clock_pub] if self._clock_pub else [])]

    def unmatched(self) -> list[str]:
        """Topics whose publisher has no matched subscriber yet."""
        return [p.topic_name for p in self.publishers() if p.get_subscription_count() < 1]

    def wait_for_subscribers(self, executor: SingleThreadedExecutor,
                             stopped: Callable[[], bool]) -> None:
        """Wait up to ``wait_for_subscribers`` s until every publisher is matched (0: skip).

        On timeout, warns naming the unmatched topics and plays anyway.
        """
        timeout = self.options.wait_for_subscribers
        if timeout <= 0:
            return
        deadline = time.monotonic() + timeout
        while self.unmatched() and not stopped():
            if time.monotonic() >= deadline:
                missing = self.unmatched()
                _say(f"warning: after {timeout:g} s still no subscriber on "
                     f"{', '.join(missing)}; playing anyway", error=True)
                return
            executor.spin_once(timeout_sec=0.01)

    def _messages(self) -> Iterator[tuple[Publisher, int, bytes]]:
        for topic, log_time, data in self.plan.messages(self.bag):
            yield self._topic_pubs[topic.target], log_time, data

    def play(self, executor: SingleThreadedExecutor, keyboard: Keyboard,
             stopped: Callable[[], bool]) -> int:
        """Wait for subscribers, play the bag (looping if asked), flush; the exit status."""
        plan, options = self.plan, self.options
        for warning in plan.warnings:
            _say(f"warning: {warning}", error=True)
        count = sum(t.count for t in plan.topics)
        _say(f"playing {len(plan.topics)} topics ({count} messages) of {self.bag.path} "
             f"at rate {options.rate:g}" + (", looping" if options.loop else ""))
        self.wait_for_subscribers(executor, stopped)
        if stopped():
            return EXIT_INTERRUPTED
        self.clock.seek(plan.start_ns, time.monotonic())
        if self.clock.paused:
            hint = "press space or call" if keyboard.active else "call"
            _say(f"paused: {hint} {self.get_fully_qualified_name()}/resume to start")
        upcoming = self._messages()
        pending = next(upcoming, None)
        period = 1.0 / plan.clock_hz if plan.clock_hz > 0 else 0.0
        next_tick = time.monotonic()
        last_spin = time.monotonic()
        first_wall: float | None = None
        last_wall = 0.0
        while not stopped():
            now = time.monotonic()
            bag_now = self.clock.bag_ns(now)
            # Publish every message that is due, serving services now and then meanwhile.
            while pending is not None and not self.clock.paused and pending[1] <= bag_now:
                pending[0].publish(pending[2])
                self.published += 1
                last_wall = time.monotonic()
                if first_wall is None:
                    first_wall = last_wall
                pending = next(upcoming, None)
                if last_wall - last_spin > _SPIN_EVERY:
                    break
            if pending is None:
                if not options.loop:
                    break
                self.loops += 1
                upcoming = self._messages()
                pending = next(upcoming, None)
                self.clock.seek(plan.start_ns, time.monotonic())
                continue
            if self._clock_pub is not None and now >= next_tick:
                self._clock_pub.publish(messages.encode_clock(bag_now))
                next_tick = max(next_tick + period, now)
            due = self.clock.wall_at(pending[1])
            wake = min(w for w in (due, next_tick if period else None, now + _MAX_WAIT)
                       if w is not None)
            timeout = min(max(wake - time.monotonic(), 0.0), _MAX_WAIT)
            if timeout > 0 or time.monotonic() - last_spin > _SPIN_EVERY:
                executor.spin_once(timeout_sec=timeout)
                last_spin = time.monotonic()
            for key in keyboard.read():
                if key == " ":
                    self.toggle_paused()
        if stopped():
            _say(f"stopped after {self.published} messages")
            return EXIT_INTERRUPTED
        span = last_wall - first_wall if first_wall is not None else 0.0
        _say(f"played {self.published} messages in {span:.3f} s"
             + (f" ({self.loops + 1} loops)" if self.loops else ""))
        self.flush(stopped)
        return EXIT_OK

    def flush(self, stopped: Callable[[], bool]) -> None:
        """Wait until matched subscribers acknowledged every message (at most _ACK_TIMEOUT s).

        FastDDS acknowledges within its heartbeat period (about 3 s here); a stop request ends
        the wait early.
        """
        pending = [p for p in self.publishers() if p.get_subscription_count() > 0]
        deadline = time.monotonic() + _ACK_TIMEOUT
        while pending and not stopped() and time.monotonic() < deadline:
            pending = [p for p in pending if not p.wait_for_all_acked(Duration(seconds=0.05))]
        for pub in pending:
            _say(f"warning: {pub.topic_name}: not every message was acknowledged", error=True)

    def destroy_node(self) -> None:
        """Close the bag and destroy the node."""
        self.bag.close()
        super().destroy_node()


def message_class(msgtype: str) -> type:
    """The rclpy message class of 'pkg/msg/Name'."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _message_class(topic: PlayedTopic) -> type:
    try:
        return message_class(topic.msgtype)
    except (ImportError, AttributeError, ValueError):
        raise BagError(
            f"{topic.source}: message type {topic.msgtype} is not installed; "
            "leave the topic out with --exclude-topics"
        ) from None


def run_player(options: PlayOptions | None = None, args: list[str] | None = None) -> int:
    """Run a player until the bag's end or SIGINT/SIGTERM; returns the exit status.

    Args:
        options: the options (the CLI); None takes them from the node's parameters only.
        args: command line for rclpy (``--ros-args ...``); None: ``sys.argv``.

    Raises:
        BagError: bad input (after ROS is shut down again), for the caller to print.
    """
    stop = StopRequest()
    apply_ros_defaults()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: BagPlayerNode | None = None
    executor: SingleThreadedExecutor | None = None
    try:
        node = BagPlayerNode(options.parameters() if options is not None else None)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        with Keyboard() as keyboard:
            return node.play(executor, keyboard, lambda: stop.requested)
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        with suppress(Exception):  # rclpy raises its RCLError if already shut down
            rclpy.shutdown()
        stop.restore()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``bag_player_node``."""
    try:
        code = run_player(None, args)
    except (BagError, ParameterError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_INPUT
    sys.exit(code)


if __name__ == "__main__":
    main()
