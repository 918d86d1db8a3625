"""What every node of the graph shares: parameters, the lockstep start gate, timeouts, exit.

A node reads top to bottom: ``FormationNode.__init__`` declares every scenario parameter (with
its description) and validates them with the same loader as ``simulate``; the subclass builds its
core object, publishers and subscriptions; callbacks call the core. ``run_node`` is the whole
``main()``: init, spin until the node says it is done, clean shutdown, exit status.

Exit status: 0 done, 2 bad parameter or input at start, 3 lockstep timeout, 130 interrupted.
"""

from __future__ import annotations

import array
import math
import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher

from ..core.errors import ParameterError
from ..settings import PARAMETERS, Settings, settings_from_values

EXIT_OK, EXIT_BAD_INPUT, EXIT_TIMEOUT, EXIT_INTERRUPTED = 0, 2, 3, 130


class NodeStartError(Exception):
    """The node cannot start: one line saying why (bad parameter, missing namespace...)."""


class FormationNode(Node):
    """Base of every node of the graph.

    Attributes:
        settings: the validated scenario settings.
        exit_code: None while running; set by ``finish`` or ``fail``.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.settings = declare_settings(self)
        self.exit_code: int | None = None
        self._gate: list[tuple[Publisher, int]] = []
        self._gate_open = False
        self._pending: Callable[[], None] | None = None
        self._retry = None
        self._gate_started = time.monotonic()
        self._waiting_since = time.monotonic()
        self._waiting_for: Callable[[], str] | None = None
        self.lockstep = self.settings.scenario.time_mode == "lockstep"

    # -- identity -------------------------------------------------------------------------
    def robot_name(self) -> str:
        """The robot this node serves, from its namespace (/robot2 -> robot2)."""
        ns = self.get_namespace().strip("/")
        if not ns:
            raise NodeStartError(
                f"{self.get_name()} needs a robot namespace, e.g. --ros-args -r __ns:=/robot1"
            )
        if ns not in self.settings.robots:
            raise NodeStartError(
                f"namespace /{ns} is not a robot of formation.robots {list(self.settings.robots)}"
            )
        return ns

    def subscribers_expected(self, consumers: int) -> int:
        """Matched subscriptions a publisher waits for: its consumers, plus the recorder."""
        return consumers + (1 if self.settings.graph.record else 0)

    # -- the start gate -------------------------------------------------------------------
    def gate_on(self, publisher: Publisher, consumers: int) -> None:
        """Step 0 waits until ``publisher`` has its consumers (and the recorder) matched."""
        self._gate.append((publisher, self.subscribers_expected(consumers)))

    def gate_open(self) -> bool:
        """True once every gated publisher is matched (stays True)."""
        if not self._gate_open:
            self._gate_open = all(p.get_subscription_count() >= n for p, n in self._gate)
            if self._gate_open:
                self.get_logger().info("all peers matched: starting")
        return self._gate_open

    def when_open(self, action: Callable[[], None]) -> None:
        """Run ``action`` now if the gate is open, else as soon as it opens (10 ms polling)."""
        if self.gate_open():
            action()
            return
        self._pending = action
        if self._retry is None:
            self._retry = self.create_timer(0.01, self._retry_pending)

    def _retry_pending(self) -> None:
        if self.exit_code is None and self.gate_open():
            self.destroy_timer(self._retry)
            self._retry = None
            action, self._pending = self._pending, None
            if action is not None:
                action()

    def gate_missing(self) -> str:
        """Which publishers still lack subscribers, for the start timeout message."""
        return ", ".join(
            f"{p.topic_name} ({p.get_subscription_count()}/{n} subscribers)"
            for p, n in self._gate
            if p.get_subscription_count() < n
        )

    # -- lockstep waiting -----------------------------------------------------------------
    def waiting(self, describe: Callable[[], str] | None) -> None:
        """Say what the node now waits for (None: nothing); restarts the timeout clock."""
        self._waiting_for = describe
        self._waiting_since = time.monotonic()

    def check_timeouts(self) -> None:
        """Fail with a message naming the missing input when a lockstep wait took too long."""
        if not self.lockstep or self.exit_code is not None:
            return
        now = time.monotonic()
        if not self._gate_open:
            if now - self._gate_started > self.settings.graph.start_timeout:
                self.fail(
                    EXIT_TIMEOUT,
                    f"timed out after {self.settings.graph.start_timeout:g} s waiting for peers: "
                    f"{self.gate_missing()}",
                )
            return
        timeout = self.settings.scenario.step_timeout
        if self._waiting_for is not None and now - self._waiting_since > timeout:
            self.fail(
                EXIT_TIMEOUT, f"timed out after {timeout:g} s waiting for {self._waiting_for()}"
            )

    # -- ending ---------------------------------------------------------------------------
    def finish(self, publishers: Sequence[Publisher] = ()) -> None:
        """The run is over: wait until the last messages are acknowledged, then exit 0."""
        for p in publishers:
            p.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        self.get_logger().info("run complete")
        self.exit_code = EXIT_OK

    def fail(self, code: int, message: str) -> None:
        """Stop with an error line and a non-zero exit status."""
        self.get_logger().error(message)
        print(
            f"{self.get_namespace().rstrip('/')}/{self.get_name()}: error: {message}",
            file=sys.stderr,
            flush=True,
        )
        self.exit_code = code


def declare_settings(node: Node) -> Settings:
    """Declare every scenario parameter on ``node`` and validate them into Settings.

    Parameters are declared with dynamic typing so that the package's own checks, the same as
    ``simulate``'s, produce the error message (naming the parameter) rather than rclpy.
    """
    values = {}
    for spec in PARAMETERS:
        descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True)
        value = node.declare_parameter(spec.name, spec.default, descriptor).value
        if isinstance(value, array.array):
            value = value.tolist()
        values[spec.name] = value
    try:
        return settings_from_values(values)
    except ParameterError as exc:
        raise NodeStartError(str(exc)) from None


def make_executor(settings: Settings | None):
    """The executor the settings ask for (EventsExecutor only with a spin_once loop)."""
    if settings is not None and settings.graph.executor == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], FormationNode], args: Sequence[str] | None = None) -> int:
    """init, build the node, spin until it is done, shut down; returns the exit status."""
    rclpy.init(args=args)
    node = None
    executor = None
    code = EXIT_OK
    try:
        try:
            node = factory()
        except NodeStartError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return EXIT_BAD_INPUT
        executor = make_executor(node.settings)
        executor.add_node(node)
        while node.exit_code is None and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            node.check_timeouts()
        code = node.exit_code if node.exit_code is not None else EXIT_INTERRUPTED
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_INTERRUPTED
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


def finite(*values: float) -> bool:
    """True when every value is a finite number."""
    return all(math.isfinite(v) for v in values)
