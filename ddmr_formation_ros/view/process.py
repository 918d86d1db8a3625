"""Run the live view (``view_node``) as a process beside a graph or a player.

The view runs in its own process, so the CPU it takes to forward messages never holds up the
nodes of the graph or the player (no shared interpreter lock). It is started before them and
waited for until it listens, so the first messages already reach a client connected early.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from ..launcher.graph import view_spec
from ..launcher.supervisor import Child, Supervisor
from ..ros_env import apply_ros_defaults
from .address import AddressError

READY_PREFIX = "view: serving "
"""Start of the line view_node prints once its server listens (what :func:`wait_ready` reads)."""
READY_TIMEOUT = 20.0
"""Longest wait for the view to listen (s): rclpy and the SDK start in about a second."""


def wait_ready(child: Child, timeout: float = READY_TIMEOUT) -> bool:
    """Wait until the view printed that it listens; False if it ended or timed out first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(line.startswith(READY_PREFIX) for line in list(child.tail)):
            return True
        if child.returncode is not None:
            return False
        time.sleep(0.05)
    return False


@contextlib.contextmanager
def view_beside(address: str) -> Iterator[Child]:
    """Run the view for the duration of the ``with`` block; its output goes to stderr.

    Raises:
        AddressError: the view did not start listening (its last error line says why).
    """
    def echo(child: Child, line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="ddmr-view-") as logs:
        sup = Supervisor(Path(logs), apply_ros_defaults(dict(os.environ)), echo)
        child = sup.start(view_spec(address), None)
        try:
            if not wait_ready(child):
                reason = child.last_error().removeprefix("error: ")
                raise AddressError(f"the view did not start: {reason}")
            yield child
        finally:
            sup.stop_all()
