"""What every node of the graph shares: parameters, identity, ending, the process loop.

A node reads top to bottom: ``FormationNode.__init__`` declares every scenario parameter (with
its description) and validates them with the same loader as ``simulate``; the subclass builds its
core object, publishers and subscriptions and picks its time policy (nodes/lockstep.py,
nodes/realtime.py); callbacks call the core. ``run_node`` is the whole ``main()``: init, spin
until the node says it is done, clean shutdown, exit status.

Exit status: 0 done, 2 bad parameter or input at start, 3 lockstep timeout, 4 the plant's state
diverged (not finite), 130 interrupted (in real time, being stopped is the normal end: 0).
"""

from __future__ import annotations

import array
import math
import os
import re
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import InvalidHandle, RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .. import protocol as proto
from ..core.errors import ParameterError
from ..exit_codes import EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_OK, EXIT_TIMEOUT  # noqa: F401
from ..ros_env import apply_ros_defaults
from ..settings import (
    DOUBLE,
    INTEGER,
    PARAMETERS,
    SPECS,
    ParamSpec,
    Settings,
    live_parameters,
    settings_from_values,
    unused_gain_note,
)
from .lockstep import StartGate, StepWait
from .rejects import RejectLog


class NodeStartError(Exception):
    """The node cannot start: one line saying why (bad parameter, missing namespace...)."""


class FormationNode(Node):
    """Base of every node of the graph.

    In real time only the time keeper (the planner) ends a run; plants and controllers run
    until they are stopped (SIGINT, after which they exit 0).

    The time policy is composed (nodes/lockstep.py, nodes/realtime.py): every node has a
    :class:`~ddmr_formation_ros.nodes.lockstep.StartGate` (``gate``) and a
    :class:`~ddmr_formation_ros.nodes.lockstep.StepWait` (``wait``, lockstep's timeouts);
    a subclass adds the input policy of its time mode.

    Attributes:
        settings: the validated scenario settings.
        exit_code: None while running; set by ``finish`` or ``fail``.
        k: the lockstep step the node is at (real time: the planner's tick count).
    """

    keeps_time = False
    """True for the node whose end is the end of a real-time run (the planner)."""
    role = ""
    """What the node is for :func:`~ddmr_formation_ros.settings.live_parameters`:
    ``controller``, ``planner`` or '' (no parameter changes while it runs)."""

    def __init__(self, name: str, **node_options: Any) -> None:
        super().__init__(name, **node_options)
        self.settings = declare_settings(self, self.role)
        self.live = frozenset(live_parameters(self.role, self.settings.scenario.time_mode))
        self._retuned: Settings | None = None
        self.exit_code: int | None = None
        self.rejects = RejectLog(self.get_logger().warning)
        self._flush: list[Publisher] = []
        self.gate = StartGate(self)
        self.wait = StepWait(self, self.gate, lambda message: self.fail(EXIT_TIMEOUT, message))
        self.lockstep = self.settings.scenario.time_mode == "lockstep"
        sc = self.settings.scenario
        self.clock = proto.StepClock.of(sc)
        self.steps = sc.steps
        self.k = 0  # the lockstep step this node is at

    # -- live parameters ------------------------------------------------------------------
    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Set parameters (what ``ros2 param set`` asks through ~/set_parameters): the scenario
        parameters are checked first, all together, by the settings loader; a refusal's
        reason is its one line naming the parameter. A parameter that is not live on this
        node is refused as read-only. Accepted values take effect at the next control step
        (:meth:`step_boundary`); rclpy then stores them and publishes /parameter_events."""
        updates = {p.name: _plain(p.value) for p in parameter_list if p.name in SPECS}
        fixed = [name for name in updates if name not in self.live]
        if fixed:
            live = ", ".join(sorted(self.live)) or "none"
            return SetParametersResult(successful=False, reason=str(ParameterError(
                fixed[0], f"is read-only while {self.get_name()} runs (live here: {live})")))
        retuned = None
        if updates:
            try:
                retuned = (self._retuned or self.settings).changed(updates)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        result = super().set_parameters_atomically(parameter_list)
        if result.successful and retuned is not None:
            self._retuned = retuned
            self.get_logger().info(
                "set " + ", ".join(f"{n} = {v}" for n, v in updates.items())
                + ": takes effect at the next control step")
        return result

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """Set parameters one at a time, each as :meth:`set_parameters_atomically`."""
        return [self.set_parameters_atomically([p]) for p in parameter_list]

    def step_boundary(self) -> None:
        """Called before each control step: settings changed since the last one take effect
        (``self.settings`` becomes them and :meth:`retune` applies them)."""
        if self._retuned is not None:
            self.settings, self._retuned = self._retuned, None
            self.retune(self.settings)

    def retune(self, settings: Settings) -> None:
        """Apply changed live settings to the node's core objects (a node with live
        parameters overrides this)."""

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

    def topic(self, name: str) -> str:
        """Full name of a topic of this node (wheel_torque_cmd -> /robot1/wheel_torque_cmd)."""
        return self.resolve_topic_name(name)

    def publish(self, publisher: Publisher, data: bytes) -> bool:
        """Publish ``data``; False (nothing sent) once the context is shut down.

        ``run_nodes`` ends its loop on SIGINT before it shuts the context down, so no timer of
        its own runs then; a context shut down from elsewhere (``rclpy.shutdown`` by a host
        process) makes rcl refuse the publish ("publisher's context is invalid"): that is an
        end, not an error, and is ignored; the same error with the context up is raised.
        """
        try:
            publisher.publish(data)
        except (RCLError, InvalidHandle):
            if self.context.ok():
                raise
            return False
        return True

    # -- lockstep steps --------------------------------------------------------------------
    def check_timeouts(self) -> None:
        """Lockstep: fail with a message naming the missing input when a wait took too long
        (:class:`~ddmr_formation_ros.nodes.lockstep.StepWait`; run_nodes calls it every
        HOUSEKEEPING_PERIOD)."""
        if self.lockstep and self.exit_code is None:
            self.wait.check()

    def next_step(self) -> None:
        """Lockstep: on to step k + 1, whose inputs the step timeout now waits for."""
        self.k += 1
        self.wait.expect()

    # -- ending ---------------------------------------------------------------------------
    def finish(self, publishers: Sequence[Publisher] = ()) -> None:
        """The run is over: exit 0 once ``publishers`` have their last messages acknowledged.

        The wait happens after the executor stops (``run_nodes``), so that nodes sharing a
        process keep running meanwhile.
        """
        self.get_logger().info("run complete")
        self._flush = list(publishers)
        self.exit_code = EXIT_OK

    def wait_acknowledged(self) -> None:
        """Wait until the recorder (and any subscriber) acknowledged the last messages.

        The lockstep already proves that the peers got every step; this covers the recorder,
        which may lag behind. FastDDS acknowledges within its heartbeat period (about a second).
        One deadline for all publishers (30 s with a recorder), not one each: a recorder that
        stopped acknowledging must not hold the planner's 7 publishers for 210 s.
        """
        deadline = time.monotonic() + (30.0 if self.settings.graph.record else 0.2)
        for p in self._flush:
            left = rclpy.duration.Duration(seconds=max(0.0, deadline - time.monotonic()))
            if not p.wait_for_all_acked(left):
                self.get_logger().warning(f"{p.topic_name}: not every message was acknowledged")

    def fail(self, code: int, message: str) -> None:
        """Stop with an error line and a non-zero exit status."""
        self.get_logger().error(message)
        print(
            f"{self.get_namespace().rstrip('/')}/{self.get_name()}: error: {message}",
            file=sys.stderr,
            flush=True,
        )
        self.exit_code = code


def declare_settings(node: Node, role: str = "") -> Settings:
    """Validate the scenario parameters of ``node`` into Settings, then declare every one.

    The values (``-p`` and ``--params-file`` overrides, else the defaults) are validated
    first, by the same loader as ``simulate``, so that a bad one stops the node with the
    loader's line naming it rather than rclpy's range message. Parameters are declared with
    dynamic typing (the loader checks types too), the loader's minimum as their range and,
    except for the :func:`~ddmr_formation_ros.settings.live_parameters` of ``role``,
    read-only (:func:`descriptor`).
    """
    overrides = getattr(node, "_parameter_overrides", {})  # -p and --params-file values
    values = {spec.name: _plain(overrides[spec.name].value) if spec.name in overrides
              else spec.default for spec in PARAMETERS}
    try:
        settings = settings_from_values(values)
    except ParameterError as exc:
        raise NodeStartError(str(exc)) from None
    live = live_parameters(role, settings.scenario.time_mode)
    for spec in PARAMETERS:
        node.declare_parameter(spec.name, spec.default,
                               descriptor(spec, settings.scenario.time_mode, spec.name in live))
    unknown = sorted(n for n in overrides if not node.has_parameter(n))
    if unknown:  # as ROS nodes do, but say so: it may be a typo
        node.get_logger().warning(
            f"ignored parameters {', '.join(unknown)}: {node.get_name()} has no such parameter"
        )
    return settings


def _plain(value: Any) -> Any:
    """A parameter value as the loader takes it (rclpy gives arrays as array.array)."""
    return value.tolist() if isinstance(value, array.array) else value


def descriptor(spec: ParamSpec, time_mode: str, live: bool) -> ParameterDescriptor:
    """What ``ros2 param describe`` shows of one parameter: its description (saying whether
    it can change while the node runs, and for a gain of the set this time mode does not
    run, which parameter it runs instead), read_only for the fixed ones, and the loader's
    minimum as a FloatingPointRange or IntegerRange (to +inf, or the largest int64)."""
    note = unused_gain_note(spec.name, time_mode) or (
        "Live: ros2 param set takes effect at the next control step" if live
        else "Read-only once the node runs")
    ranges: dict[str, Any] = {}
    if spec.minimum is not None and spec.type == DOUBLE:
        ranges["floating_point_range"] = [
            FloatingPointRange(from_value=spec.minimum, to_value=math.inf, step=0.0)]
    elif spec.minimum is not None and spec.type == INTEGER:
        ranges["integer_range"] = [
            IntegerRange(from_value=math.ceil(spec.minimum), to_value=2**63 - 1, step=1)]
    bound = "" if spec.minimum is None else f"{'>' if spec.strict else '>='} {spec.minimum:g}"
    if bound and not spec.description.endswith(bound):
        bound = f"; {bound}"
    else:
        bound = ""
    return ParameterDescriptor(
        description=f"{spec.description}{bound}. {note}.", dynamic_typing=True,
        read_only=not live, **ranges,
    )


def rcl_reason(exc: Exception) -> str:
    """rcl's error text on one line, without its source locations (', at file.c:123')."""
    text = re.sub(r",? at [^\s,]+:\d+", "", str(exc).splitlines()[0] if str(exc) else repr(exc))
    return text.removeprefix("failed to initialize rcl: ")


HOUSEKEEPING_PERIOD = 0.02
"""s between :func:`run_nodes`'s checks of the lockstep timeouts and of the context."""


def make_executor(settings: Settings | None):
    """The executor the settings ask for (EventsExecutor only with a spin_once loop)."""
    if settings is not None and settings.graph.executor == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], FormationNode], args: Sequence[str] | None = None) -> int:
    """init, build the node, spin until it is done, shut down; returns the exit status."""
    return run_nodes([factory], args)


def run_nodes(factories: Sequence[Callable[[], FormationNode]],
              args: Sequence[str] | None = None) -> int:
    """Run several nodes in one process and one executor until every one is done.

    The exit status is the first non-zero status of a node, else 0. With DDMR_PROFILE_DIR set,
    the process runs under cProfile and writes <dir>/<pid>.prof (``bench`` uses it to say
    where the time goes).
    """
    profile_dir = os.environ.get("DDMR_PROFILE_DIR")
    if profile_dir:
        import cProfile

        profiler = cProfile.Profile(time.process_time)  # CPU time, not wall time
        try:
            return profiler.runcall(_run_nodes, factories, args)
        finally:
            profiler.dump_stats(os.path.join(profile_dir, f"{os.getpid()}.prof"))
    return _run_nodes(factories, args)


def _run_nodes(factories: Sequence[Callable[[], FormationNode]],
               args: Sequence[str] | None) -> int:
    apply_ros_defaults()
    try:
        # SIGINT/SIGTERM only ask the loop below to stop: rclpy's own handler would shut the
        # context down under a timer that is about to publish (rcl then refuses the publish
        # and the executor logs it as FATAL). Here the loop ends first, then the shutdown.
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl refuses the command line, e.g. a malformed --params-file
        print(f"error: {rcl_reason(exc)}", file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT
    nodes: list[FormationNode] = []
    executor = None
    stop = StopRequest()
    try:
        try:
            for factory in factories:
                nodes.append(factory())
        except NodeStartError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return EXIT_BAD_INPUT
        executor = make_executor(nodes[0].settings)
        for node in nodes:
            executor.add_node(node)
        running = list(nodes)
        realtime = not nodes[0].lockstep
        never = Future()  # spin in the executor's own loop, HOUSEKEEPING_PERIOD at a time
        while running and not stop.requested:
            executor.spin_until_future_complete(never, timeout_sec=HOUSEKEEPING_PERIOD)
            if not rclpy.ok():
                break
            for node in running:
                node.check_timeouts()
            failed = [n for n in running if n.exit_code not in (None, EXIT_OK)]
            if failed:
                return failed[0].exit_code
            running = [n for n in running if n.exit_code is None]
            if realtime and any(n.keeps_time for n in nodes) and not any(
                n.keeps_time for n in running
            ):
                running = []  # the time keeper ended the real-time run
        if running or stop.requested:
            # Being stopped is how a real-time plant or controller normally ends.
            return EXIT_OK if not nodes[0].lockstep else EXIT_INTERRUPTED
        for node in nodes:
            node.wait_acknowledged()
        return EXIT_OK
    except (KeyboardInterrupt, ExternalShutdownException):
        # Being stopped is how a real-time plant or controller normally ends.
        return EXIT_OK if nodes and not nodes[0].lockstep else EXIT_INTERRUPTED
    finally:
        stop.restore()
        if executor is not None:
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


class StopRequest:
    """SIGINT and SIGTERM set ``requested`` (the run loop then ends) instead of interrupting.

    Every process of the graph that runs its own loop (nodes, recorder, player, view) takes
    the signals so, with rclpy's own handler off (``SignalHandlerOptions.NO``): rclpy's would
    shut the context down under a running callback. Use it as a context manager, or call
    :meth:`restore` when done."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self._previous = {s: signal.signal(s, self._request) for s in self.SIGNALS}

    def _request(self, signum: int, frame: object) -> None:
        self.requested = True

    def restore(self) -> None:
        """Put the previous handlers back."""
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def __enter__(self) -> StopRequest:
        return self

    def __exit__(self, *exc: object) -> None:
        self.restore()


def finite(*values: float) -> bool:
    """True when every value is a finite number."""
    return all(math.isfinite(v) for v in values)
