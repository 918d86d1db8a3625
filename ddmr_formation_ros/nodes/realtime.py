"""The real-time input policy, as objects a node composes (docs/time-and-qos.md, Real time).

Nothing waits in real time: a node keeps the latest good value of each input and acts on
its own timer or on a plant's tick.

- :class:`LatestInputs`: the latest good (stamp, value) of each input (the planner's ground
  truths: a robot keeps its last good position).
- :class:`RealtimeInputs`: the same, aged: when each input was measured, whether every one is
  younger than graph.input_timeout, and a call once per plant tick (the controller's).
- :class:`Watchdog`: zero torque (the safe stop) while an input is stale, said once, and the
  return to control when the inputs are back.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from .lockstep import Decode

if TYPE_CHECKING:
    from .base import FormationNode


class LatestInputs:
    """The latest good (stamp ns, value) of each input; a message that cannot be used is
    rejected (rate-limited warning) and the last good one kept.

    Args:
        node: the node (its ``rejects``).
        topics: input name -> full topic name, for the reject lines.
    """

    def __init__(self, node: FormationNode, topics: dict[str, str]) -> None:
        self.node = node
        self.topics = topics
        self.latest: dict[str, tuple[int, Any]] = {}

    def receive(self, name: str, data: bytes, decode: Decode) -> None:
        """One message of input ``name`` (serialized CDR), decoded by ``decode``."""
        try:
            self.latest[name] = decode(data)
        except ValueError as exc:
            self.node.rejects.reject(self.topics[name], str(exc))

    def complete(self) -> bool:
        """True once every input has come (a good message) at least once."""
        return len(self.latest) == len(self.topics)


class RealtimeInputs:
    """The latest value of each input and when it was measured, and ``on_tick(stamp)`` once
    per tick of the publisher of the ``tick`` inputs (a plant's odom and joint_states of one
    stamp): the plant applies the command over the period that tick began, so acting on the
    measurement (not on another node's timer) adds no delay.

    A message that cannot be used is rejected (rate-limited warning); the last good one is
    kept until it is older than graph.input_timeout (:meth:`fresh` is then None).

    Args:
        node: the node (its ``rejects``, ``settings`` and ROS clock).
        topics: input name -> full topic name, for the reject lines.
        on_tick: called with the tick's stamp (ns) once both ``tick`` inputs of it are in.
        tick: the two inputs that one tick of their publisher sends with one stamp.
    """

    def __init__(self, node: FormationNode, topics: dict[str, str],
                 on_tick: Callable[[int], None], tick: tuple[str, str]) -> None:
        self.node = node
        self.topics = topics
        self.on_tick = on_tick
        self.tick = tick
        self.first, self.second = tick
        self.latest: dict[str, tuple[float, Any]] = {}  # value and when measured (monotonic s)
        self.stamps: dict[str, int] = {}  # each input's latest stamp (ns)
        self.acted: int | None = None  # the tick stamp last acted on (ns)

    def receive(self, name: str, data: bytes, decode: Decode) -> None:
        """One message of input ``name`` (serialized CDR), decoded by ``decode``."""
        try:
            stamp, value = decode(data)
        except ValueError as exc:
            self.node.rejects.reject(self.topics[name], str(exc))
            return
        self.latest[name] = (self.measured_at(stamp), value)
        self.stamps[name] = stamp
        if name in self.tick and self.stamps.get(self.first) == self.stamps.get(
            self.second
        ) != self.acted:
            self.acted = stamp
            self.on_tick(stamp)

    def measured_at(self, stamp: int) -> float:
        """When (monotonic s) an input stamped ``stamp`` (ns, ROS clock) was measured: its
        arrival, earlier by its age when it comes late (held up by a lost packet that DDS sent
        again), so a late input is as stale as its stamp says. Across hosts this needs the
        hosts' clocks synchronized (as every stamp-based check in ROS does)."""
        age = (self.node.get_clock().now().nanoseconds - stamp) * 1e-9
        return time.monotonic() - max(0.0, age)

    def fresh(self) -> dict[str, Any] | None:
        """The latest inputs if every one is younger than graph.input_timeout, else None."""
        limit = time.monotonic() - self.node.settings.graph.input_timeout
        stale = any(t < limit for t, _ in self.latest.values())
        if len(self.latest) < len(self.topics) or stale:
            return None
        return {name: value for name, (_, value) in self.latest.items()}

    def stale(self) -> list[str]:
        """The inputs not come yet or older than graph.input_timeout, in ``topics`` order."""
        now, limit = time.monotonic(), self.node.settings.graph.input_timeout
        ages = {n: now - t for n, (t, _) in self.latest.items()}
        return [n for n in self.topics if n not in ages or ages[n] > limit]


class Watchdog:
    """Zero wheel torque (the robot coasts to rest under its friction) while any input is older
    than graph.input_timeout: checked every control period and before each action.

    Args:
        node: the node (its ``settings``, logger, ROS clock and context).
        inputs: the node's aged inputs.
        stop: publishes the safe stop stamped (ns).
        resume: called when control starts again after a stop (e.g. the controller's reset).
    """

    def __init__(self, node: FormationNode, inputs: RealtimeInputs,
                 stop: Callable[[int], None], resume: Callable[[], None]) -> None:
        self.node = node
        self.inputs = inputs
        self.stop = stop
        self.resume = resume
        self.stopped = False
        self.tracked = False  # has it ever had every input (else: still starting)
        node.create_timer(node.settings.scenario.control_period, self.check)

    def check(self) -> None:
        """The timer: the safe stop while any input is stale."""
        if not self.node.context.ok():  # being stopped: rclpy's SIGINT handler shut it down
            return
        if self.inputs.latest and self.inputs.fresh() is None:
            self.trip(self.node.get_clock().now().nanoseconds)

    def fresh(self) -> dict[str, Any] | None:
        """The inputs to act on, or None: the node is being stopped, or an input is stale
        (then the safe stop, stamped now: computed from no input). After a stop, says that
        control starts (or resumes) and calls ``resume``."""
        if not self.node.context.ok():  # being stopped: rclpy's SIGINT handler shut it down
            return None
        have = self.inputs.fresh()
        if have is None:
            self.trip(self.node.get_clock().now().nanoseconds)
            return None
        if self.stopped:
            self.node.get_logger().info("inputs are back: control resumes" if self.tracked
                                        else "every input is in: control starts")
            self.stopped = False
            self.resume()
        self.tracked = True
        return have

    def trip(self, stamp: int) -> None:
        """The safe stop stamped ``stamp`` (ns); the first of a run of them says why."""
        if not self.stopped:
            missing = self.inputs.stale()
            timeout = self.node.settings.graph.input_timeout
            if self.tracked:
                self.node.get_logger().warning(
                    f"stale inputs {missing} (older than {timeout:g} s): commanding zero torque"
                )
            else:  # the start: the first reference is on its way
                self.node.get_logger().info(f"waiting for {missing}: zero torque until they come")
            self.stopped = True
        self.stop(stamp)
