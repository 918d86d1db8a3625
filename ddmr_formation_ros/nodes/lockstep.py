"""The lockstep time policy, as objects a node composes (docs/time-and-qos.md, Lockstep).

- :class:`StartGate`: step 0 waits until every gated publisher has its consumers matched
  (a real-time plant with a recorder waits for it as well).
- :class:`StepWait`: what the node waits for now and since when; the start and step
  timeouts, whose error line names the missing input.
- :class:`LockstepInputs`: a step's inputs, collected until every one stamped t_k is in;
  :class:`LockstepInput`: a node with one input per step, acted on as it comes.

A message of another step, a second one of a step and one that cannot be decoded are rejected
(the node's rate-limited :class:`~ddmr_formation_ros.nodes.rejects.RejectLog`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rclpy.publisher import Publisher

    from .base import FormationNode

Decode = Callable[[bytes], tuple[int, Any]]
"""A wire decoder: serialized CDR -> (stamp ns, value); ValueError for a message it refuses."""


class StartGate:
    """Holds step 0 until every gated publisher has its consumers (and the recorder) matched.

    Args:
        node: the node whose publishers are gated.
    """

    def __init__(self, node: FormationNode) -> None:
        self.node = node
        self.recorder = 1 if node.settings.graph.record else 0
        self.gated: list[tuple[Publisher, int]] = []
        self.opened = False
        self.started = time.monotonic()
        self._pending: tuple[Callable[..., None], tuple[Any, ...]] | None = None
        self._retry = None

    def add(self, publisher: Publisher, consumers: int) -> None:
        """Step 0 waits until ``publisher`` has its ``consumers`` (and the recorder) matched."""
        self.gated.append((publisher, consumers + self.recorder))

    def is_open(self) -> bool:
        """True once every gated publisher is matched (stays True)."""
        if not self.opened:
            self.opened = all(p.get_subscription_count() >= n for p, n in self.gated)
            if self.opened:
                self.node.get_logger().info("all peers matched: starting")
        return self.opened

    def when_open(self, action: Callable[..., None], *args: Any) -> None:
        """Call ``action(*args)`` now if the gate is open, else as soon as it opens (10 ms
        polling)."""
        if self.opened or self.is_open():
            action(*args)
            return
        self._pending = (action, args)
        if self._retry is None:
            self._retry = self.node.create_timer(0.01, self._retry_pending)

    def _retry_pending(self) -> None:
        if self.node.exit_code is None and self.is_open():
            self.node.destroy_timer(self._retry)
            self._retry = None
            pending, self._pending = self._pending, None
            if pending is not None:
                pending[0](*pending[1])

    def missing(self) -> str:
        """Which publishers still lack subscribers, for the start timeout message."""
        return ", ".join(
            f"{p.topic_name} ({p.get_subscription_count()}/{n} subscribers)"
            for p, n in self.gated
            if p.get_subscription_count() < n
        )


class StepWait:
    """What a lockstep node waits for and since when: the start and step timeouts.

    :func:`~ddmr_formation_ros.nodes.base.run_nodes` calls :meth:`check` every
    ``HOUSEKEEPING_PERIOD`` (not per message). ``describe`` (set by the node's inputs) says
    which inputs of the current step are missing.

    Args:
        node: the node (its step ``k``, ``settings``, ``rejects`` and ``subscriptions``).
        gate: the node's start gate.
        on_timeout: called with the error line when a wait took too long.
    """

    def __init__(self, node: FormationNode, gate: StartGate,
                 on_timeout: Callable[[str], None]) -> None:
        self.node = node
        self.gate = gate
        self.on_timeout = on_timeout
        self.describe: Callable[[], str] | None = None
        self._waiting_for: Callable[[], str] | None = None
        self._since = time.monotonic()
        self._announced = False

    def expect(self) -> None:
        """The node now waits for the current step's inputs; restarts the timeout clock."""
        self._waiting_for = self.describe
        self._since = time.monotonic()

    def pause(self) -> None:
        """The node waits for nothing (every input is in; it waits on its own, e.g. pacing)."""
        self._waiting_for = None
        self._since = time.monotonic()

    def check(self) -> None:
        """Fail with a message naming the missing input when a wait took too long."""
        node = self.node
        now = time.monotonic()
        if not self._announced:
            self._announced = True
            self.announce()
        graph = node.settings.graph
        if not self.gate.opened:
            if now - self.gate.started > graph.start_timeout:
                # Name the unmatched subscribers and the step-0 inputs not come (a publisher's
                # node that never started leaves its subscribers matched but waiting).
                missing = self.gate.missing()
                what = "; ".join([*([f"peers: {missing}"] if missing else []),
                                  *([self._waiting_for()] if self._waiting_for else [])])
                self.on_timeout(f"timed out after {graph.start_timeout:g} s waiting for {what}")
            return
        # A peer still starting (its gate not open yet) holds every node at step 0 or 1 (the
        # planner couples all robots each step): those waits are the start, bounded by
        # graph.start_timeout as well.
        timeout = node.settings.scenario.step_timeout
        if node.k <= 1:
            timeout = max(timeout, graph.start_timeout)
        if self._waiting_for is not None and now - self._since > timeout:
            self.on_timeout(f"timed out after {timeout:g} s waiting for "
                            f"{self._waiting_for()}{node.rejects.summary()}")

    def announce(self) -> None:
        """Log once, at the start of a lockstep run, which peers and inputs step 0 waits for
        (a node started alone otherwise waits silently for graph.start_timeout)."""
        if self.gate.is_open():
            return
        node = self.node
        inputs = ", ".join(sorted({s.topic_name for s in node.subscriptions}))
        missing = self.gate.missing()
        first = self._waiting_for() if self._waiting_for else ""
        node.get_logger().info(
            f"lockstep: waiting up to {node.settings.graph.start_timeout:g} s for the peers: "
            f"subscribers of {missing or 'nothing'}; publishers of {inputs or 'nothing'}"
            f"{f'; first input {first}' if first else ''}"
        )


class _StepInputs:
    """What both input collections share: the node, and the check that a message is of the
    node's current step."""

    def __init__(self, node: FormationNode) -> None:
        self.node = node
        node.wait.describe = self.missing

    def current(self, topic: str, stamp: int) -> bool:
        """True if a message stamped ``stamp`` (ns) belongs to the node's current step;
        otherwise it is rejected (rate-limited warning): a stale or repeated message of a past
        step, or one of a step not reached yet (in lockstep no input can be ahead)."""
        node = self.node
        expected = node.clock.stamp(node.k)
        if stamp == expected:
            return True
        when = "a past step" if stamp < expected else "a step not reached yet"
        node.rejects.reject(topic, f"stamped {stamp * 1e-9:.3f} s, from {when} "
                                   f"(expected {expected * 1e-9:.3f} s)")
        return False

    def missing(self) -> str:
        """The step timeout's words for the inputs of step k not in yet."""
        raise NotImplementedError


class LockstepInput(_StepInputs):
    """A lockstep node's one input per step (the plant's command): a good message stamped t_k
    is handed to ``on_input(stamp, value)`` as it comes; the node then moves on to the next
    step or ends, so a repeat of t_k is one of a past step.

    Args:
        node: the node (its step ``k``, ``clock``, ``rejects`` and ``wait``).
        topic: the input's full topic name, for the reject and timeout lines.
        decode: the wire decoder of the input.
        on_input: called with (stamp ns, decoded value) for the message of step k.
    """

    def __init__(self, node: FormationNode, topic: str, decode: Decode,
                 on_input: Callable[[int, Any], None]) -> None:
        super().__init__(node)
        self.topic = topic
        self.decode = decode
        self.on_input = on_input

    def receive(self, data: bytes) -> None:
        """The subscription callback (serialized CDR)."""
        try:
            stamp, value = self.decode(data)
        except ValueError as exc:
            self.node.rejects.reject(self.topic, str(exc))
            return
        if self.current(self.topic, stamp):
            self.on_input(stamp, value)

    def missing(self) -> str:
        """The step timeout's words for what is missing: the input stamped t_k."""
        return f"{self.topic} stamped {self.node.clock.stamp(self.node.k) * 1e-9:.3f} s"


class LockstepInputs(_StepInputs):
    """A lockstep node's several inputs of a step (the controller's odom, joint_states and
    reference; the planner's ground truths): once every one stamped t_k is in, and the start
    gate is open, ``on_complete(stamp, values)`` with a dict name -> decoded value. The first
    message of a step counts; a second one is rejected.

    Args:
        node: the node (its step ``k``, ``clock``, ``rejects``, ``gate`` and ``wait``).
        topics: input name -> full topic name (the reject and timeout lines name it).
        on_complete: called with (stamp ns, {name: value}) for each complete step.
        ahead: the name of an input that may come one step early (kept for the next step):
            a follower's leader odom, whose plant does not wait for this controller.
    """

    def __init__(self, node: FormationNode, topics: dict[str, str],
                 on_complete: Callable[[int, dict[str, Any]], None],
                 ahead: str | None = None) -> None:
        super().__init__(node)
        self.topics = topics
        self.count = len(topics)
        self.on_complete = on_complete
        self.ahead = ahead
        self.steps: dict[int, dict[str, Any]] = {}

    def receive(self, name: str, data: bytes, decode: Decode) -> None:
        """One message of input ``name`` (serialized CDR), decoded by ``decode``."""
        topic = self.topics[name]
        try:
            stamp, value = decode(data)
        except ValueError as exc:
            self.node.rejects.reject(topic, str(exc))
            return
        early = name == self.ahead and stamp == self.node.clock.stamp(self.node.k + 1)
        if not early and not self.current(topic, stamp):
            return
        have = self.steps.setdefault(stamp, {})
        if name in have:  # the first message of a step counts, as in the plant
            self.node.rejects.reject(topic, f"a second message stamped {stamp * 1e-9:.3f} s")
            return
        have[name] = value
        if len(have) == self.count:
            del self.steps[stamp]
            self.node.gate.when_open(self.on_complete, stamp, have)

    def missing(self) -> str:
        """The step timeout's words for what is missing: the inputs not in for t_k."""
        stamp = self.node.clock.stamp(self.node.k)
        have = self.steps.get(stamp, {})
        missing = [topic for name, topic in self.topics.items() if name not in have]
        return f"{', '.join(missing)} stamped {stamp * 1e-9:.3f} s"
