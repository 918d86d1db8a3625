"""The graph's ROS parameters on the live view (Foxglove's Parameters panel), as foxglove_bridge.

A Foxglove parameter is ``<node's full name>.<parameter>``, e.g.
``/robot1/ctc_controller_node.controller.realtime.kp``. Getting lists (or reads) the parameters
of every node of the domain through their parameter services; setting one calls its node's
``set_parameters``, so the node's own validation decides: a refused value keeps the old one, and
the node's reason (the loader's one-line error) goes to the clients as a status message.

The SDK calls in from its own thread and wants the answer at once; the service calls are
made from there and completed by the view's executor (spinning in the main thread), each
waited for at most ``CALL_TIMEOUT`` s. The clients themselves are made in the main thread
(:meth:`ParameterBridge.discover`), as every other entity of the node, and only once a client
first asks for parameters: a view nobody asks adds no service clients to the domain.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.task import Future

CALL_TIMEOUT = 2.0
"""s a parameter service call may take before the node is left out of the answer."""


def split_name(name: str) -> tuple[str, str]:
    """('/robot1/ctc_controller_node', 'controller.kp') of a Foxglove parameter name; a node
    name holds no '.', a parameter name no '/'."""
    head, _, tail = name.rpartition("/")
    node, _, param = tail.partition(".")
    return f"{head}/{node}", param


def _wait(future: Future) -> Any:
    """The future's result once the executor completed it, or None after CALL_TIMEOUT."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not done.wait(CALL_TIMEOUT):
        future.cancel()
        return None
    return future.result()


class ParameterBridge:
    """Get and set the parameters of the domain's nodes for the view's clients.

    Args:
        node: the view's node (its executor must spin in another thread than the calls').
        report: called with a one-line reason when a set is refused or a node does not answer.
    """

    def __init__(self, node: Node, report: Callable[[str], None]) -> None:
        self.node = node
        self.report = report
        self.clients: dict[str, AsyncParameterClient] = {}
        self.types: dict[str, type] = {}  # Foxglove name -> the Python type of its ROS value
        self.active = False  # a client asked: keep discovering nodes
        self.present: frozenset[str] = frozenset()  # the nodes on the domain at the last look
        self._discovered = threading.Event()
        self._asked = threading.Event()

    def discover(self) -> None:
        """A parameter client for every node of the domain not yet known (main thread), once
        a client has asked for parameters."""
        if not self.active:
            return
        own = self.node.get_fully_qualified_name()
        present = set()
        for name, ns in self.node.get_node_names_and_namespaces():
            fqn = f"{ns.rstrip('/')}/{name}"
            if fqn != own:
                present.add(fqn)
                if fqn not in self.clients:
                    self.clients[fqn] = AsyncParameterClient(self.node, fqn)
        self.present = frozenset(present)  # one assignment: the SDK thread reads it
        self._discovered.set()

    def discover_if_asked(self) -> None:
        """Main thread, every request period: the first request's discovery."""
        if self._asked.is_set():
            self._asked.clear()
            self.discover()

    def _start(self) -> None:
        """First request (SDK thread): have the main thread make the clients, and wait."""
        if not self.active:
            self.active = True
            self._asked.set()
            self._discovered.wait(CALL_TIMEOUT)

    def get(self, names: Sequence[str]) -> list[tuple[str, Any]]:
        """(name, value) of the named parameters, or of every parameter when ``names`` is empty."""
        self._start()
        wanted: dict[str, list[str]] = {}
        for name in names:
            node, param = split_name(name)
            wanted.setdefault(node, []).append(param)
        out = []
        for fqn, client in list(self.clients.items()):
            if fqn not in self.present or (names and fqn not in wanted):
                continue  # a node that has gone would cost CALL_TIMEOUT per request
            params = wanted.get(fqn)
            if params is None:
                listed = _wait(client.list_parameters())
                if listed is None:
                    continue  # gone, or busy: left out of this answer
                params = list(listed.result.names)
            got = _wait(client.get_parameters(params)) if params else None
            if got is None:
                continue
            for param, value in zip(params, got.values, strict=False):
                native = parameter_value_to_python(value)
                if native is None:
                    continue  # not set
                name = f"{fqn}.{param}"
                self.types[name] = type(native)
                out.append((name, native))
        return out

    def set(self, values: Sequence[tuple[str, Any]]) -> list[tuple[str, Any]]:
        """Set each (name, value) on its node; returns the values the nodes hold afterwards."""
        self._start()
        for name, value in values:
            node, param = split_name(name)
            client = self.clients.get(node)
            if client is None:
                self.report(f"{name}: no node {node} on the domain")
                continue
            if self.types.get(name) is float and isinstance(value, int):
                value = float(value)  # a panel's 900 for a double parameter
            result = _wait(client.set_parameters([Parameter(param, value=value)]))
            if result is None:
                self.report(f"{name}: {node} did not answer within {CALL_TIMEOUT:g} s")
            elif not result.results[0].successful:
                self.report(f"{name} = {value!r} refused: {result.results[0].reason}")
        return self.get([name for name, _ in values])
