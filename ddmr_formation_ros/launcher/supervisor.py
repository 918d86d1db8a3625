"""Process supervision: start node processes, watch them, stop every one of them by its pid.

Each child runs in its own session (so a Ctrl-C at the terminal reaches only the launcher, which
then stops the graph in order, recorder last) and gets SIGTERM if the launcher itself dies
(PR_SET_PDEATHSIG), so no process outlives a launch. No shell is ever used.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .graph import NodeSpec

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class Child:
    """A running node process, its log file and the last lines it printed."""

    spec: NodeSpec
    process: subprocess.Popen
    log_path: Path
    tail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=20))
    reader: threading.Thread | None = None

    @property
    def returncode(self) -> int | None:
        """Exit status once it has ended, else None."""
        return self.process.poll()

    def describe_exit(self) -> str:
        """'exited with status 3' or 'was killed by SIGKILL'."""
        rc = self.process.returncode
        if rc is None:
            return "is still running"
        if rc < 0:
            try:
                return f"was killed by {signal.Signals(-rc).name}"
            except ValueError:
                return f"was killed by signal {-rc}"
        return f"exited with status {rc}"

    def is_stopped(self) -> bool:
        """True while the process is stopped (SIGSTOP, SIGTSTP: state T in /proc/<pid>/stat)."""
        try:
            stat = Path(f"/proc/{self.process.pid}/stat").read_text()
        except OSError:
            return False
        return stat.rpartition(")")[2].split()[0] in ("T", "t")

    def last_error(self) -> str:
        """The most telling line of its output: the last error line, else the last line."""
        for line in reversed(self.tail):
            if "error" in line.lower() or "Error" in line:
                return line
        return self.tail[-1] if self.tail else "(no output)"


class Supervisor:
    """Starts NodeSpecs as processes and stops them, with logs under ``log_dir``.

    Args:
        log_dir: one ``<namespace>.<node>.log`` per process is written here.
        env: the environment of every child.
        on_line: called with (child, line) for each output line (e.g. to parse progress).
    """

    def __init__(self, log_dir: Path, env: Mapping[str, str],
                 on_line: Callable[[Child, str], None] | None = None) -> None:
        self.log_dir = log_dir
        self.env = dict(env)
        self.on_line = on_line
        self.children: list[Child] = []

    def start(self, spec: NodeSpec, params_file: Path | None) -> Child:
        """Start one node process."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        name = (spec.namespace.strip("/") + "." if spec.namespace else "") + spec.executable
        log_path = self.log_dir / f"{name}.log"
        proc = subprocess.Popen(
            spec.command(params_file),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,
            preexec_fn=_die_with_parent,
            text=True,
            bufsize=1,
        )
        child = Child(spec, proc, log_path)
        child.reader = threading.Thread(target=self._pump, args=(child,), daemon=True)
        child.reader.start()
        self.children.append(child)
        return child

    def _pump(self, child: Child) -> None:
        with child.log_path.open("w", encoding="utf-8") as log:
            for line in child.process.stdout:
                log.write(line)
                log.flush()
                line = line.rstrip("\n")
                child.tail.append(line)
                if self.on_line is not None:
                    self.on_line(child, line)

    def running(self) -> list[Child]:
        """Children that have not ended yet."""
        return [c for c in self.children if c.returncode is None]

    def stop(self, children: list[Child], grace: float = 5.0) -> None:
        """SIGINT, then SIGTERM after ``grace`` s, then SIGKILL; waits until each has ended.

        Each signal is followed by SIGCONT: a stopped process (SIGSTOP) acts on SIGINT and
        SIGTERM only once continued, so without it a stopped node would wait for the SIGKILL.
        """
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 5.0)):
            alive = [c for c in children if c.returncode is None]
            if not alive:
                break
            for c in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(c.process.pid, sig)
                    os.kill(c.process.pid, signal.SIGCONT)
            deadline = time.monotonic() + wait
            for c in alive:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.process.wait(timeout=max(0.0, deadline - time.monotonic()))
        for c in children:
            if c.reader is not None:
                c.reader.join(timeout=2.0)

    def stop_all(self) -> None:
        """Stop every child (whatever state it is in)."""
        self.stop(self.children)
