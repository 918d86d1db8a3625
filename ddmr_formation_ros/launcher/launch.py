"""``ddmr-formation launch``: run a scenario through the full ROS graph and record it.

Order of events: validate the settings (bad input stops here, nothing started); pick the DDS
environment (localhost discovery and a free domain id unless the user set them); start the
recorder, the planner, the controllers and the plants; wait until the planner, controllers and
plants have all ended; stop the recorder (it closes the bag); print the metrics from the bag.
If a node fails, the launcher names it and its last error line, stops the rest, keeps the bag
readable and exits 1. Ctrl-C stops everything the same way and exits 130.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..bag.writer import LOG_DIR_NAME, bag_directory
from ..exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from ..progress import Progress
from ..ros_env import apply_ros_defaults
from ..settings import Settings
from ..view.process import wait_ready
from .graph import HELPERS, graph_nodes
from .supervisor import Child, Supervisor

_TIME_KEEPERS = ("formation_planner_node", "formation_container")
PROGRESS_PREFIX = "progress t="


@dataclass
class LaunchResult:
    """How a launch ended: exit code, the bag (if any) and a one-line reason when it failed."""

    code: int
    bag: Path | None
    reason: str = ""
    first_progress: tuple[float, float] | None = None
    last_progress: tuple[float, float] | None = None

    @property
    def real_time_factor(self) -> float | None:
        """Sim seconds per wall second between the first and last progress report (steady
        state: start-up and shutdown left out)."""
        if self.first_progress is None or self.last_progress is None:
            return None
        (w0, t0), (w1, t1) = self.first_progress, self.last_progress
        return (t1 - t0) / (w1 - w0) if w1 > w0 else None


@contextlib.contextmanager
def ros_environment() -> Iterator[dict[str, str]]:
    """The children's environment: localhost discovery and a domain id of our own by default."""
    env = dict(apply_ros_defaults(dict(os.environ)))
    env["PYTHONUNBUFFERED"] = "1"
    if "ROS_DOMAIN_ID" in env:
        yield env
        return
    try:
        import domain_coordinator
    except ImportError:
        env["ROS_DOMAIN_ID"] = str(os.getpid() % 100 + 1)
        yield env
        return
    with domain_coordinator.domain_id() as domain:
        env["ROS_DOMAIN_ID"] = str(domain)
        yield env


class _Interrupted(Exception):
    pass


def _ends_when_stopped(settings: Settings, workers: Sequence[Child]) -> bool:
    """Whether being stopped (SIGINT/SIGTERM) is the normal end of this host's part of the
    graph: a host with only the recorder, or, in real time, a host without the planner (the
    time keeper runs on another host, see docs/multi-host.md)."""
    if not workers:
        return True
    realtime = settings.scenario.time_mode == "realtime"
    return realtime and not any(c.spec.executable in _TIME_KEEPERS for c in workers)


def launch(
    settings: Settings,
    params_file: Path,
    overrides: Mapping[str, Any],
    bag: Path | None,
    only: Sequence[str] = (),
    show_progress: bool = True,
    log_dir: Path | None = None,
    composed: bool = False,
    view: str | None = None,
) -> LaunchResult:
    """Run the graph to the end of the scenario; returns how it ended (never leaves a process).

    ``view`` (``[[HOST:]PORT]``) also runs the live view (``view_node``): started first and
    waited for until it listens, stopped once the graph has ended, before the recorder.

    Node logs go to ``log_dir``, by default into the bag directory, ``<bag>/logs/`` (nothing
    is written outside the directory the user named), or ``runs/logs`` without a bag.
    """
    if bag is not None:
        bag = bag_directory(bag)
    if log_dir is None:
        log_dir = bag / LOG_DIR_NAME if bag is not None else Path("runs") / "logs"
    progress = Progress(f"launch {settings.scenario.name}", settings.scenario.duration,
                        enabled=show_progress)

    marks: list[tuple[float, float]] = []

    def on_line(child: Child, line: str) -> None:
        if line.startswith(PROGRESS_PREFIX):
            with contextlib.suppress(ValueError):
                t = float(line[len(PROGRESS_PREFIX):])
                marks.append((time.monotonic(), t))
                progress.update(t)

    def result(code: int, reason: str = "") -> LaunchResult:
        return LaunchResult(code, bag, reason, marks[0] if marks else None,
                            marks[-1] if marks else None)

    def interrupt(signum, frame) -> None:
        raise _Interrupted

    previous = signal.signal(signal.SIGINT, interrupt)
    previous_term = signal.signal(signal.SIGTERM, interrupt)
    with ros_environment() as env:
        sup = Supervisor(log_dir, env, on_line)
        try:
            specs = graph_nodes(settings, overrides, bag, only, composed, view)
            for spec in specs:
                child = sup.start(spec, params_file)
                if spec.executable == "view_node":
                    wait_ready(child)  # if it failed, the loop below names it
            workers = [c for c in sup.children if c.spec.executable not in HELPERS]
            recorders = [c for c in sup.children if c.spec.executable == "bag_recorder_node"]
            viewers = [c for c in sup.children if c.spec.executable == "view_node"]
            # Lockstep: every worker ends by itself. Real time: the process of the planner
            # (the time keeper) ends the run; the others are then stopped with SIGINT.
            realtime = settings.scenario.time_mode == "realtime"
            keepers = [c for c in workers if c.spec.executable in _TIME_KEEPERS] or workers
            awaited = keepers if realtime else workers
            # A host with only the recorder (--only recorder) records until it is stopped
            # (SIGINT/SIGTERM), which is then its normal end (_ends_when_stopped).
            failed = None
            while True:
                for c in sup.children:
                    if c.returncode not in (None, 0):
                        failed = c
                        break
                if failed is not None or (awaited and all(c.returncode == 0 for c in awaited)):
                    break
                time.sleep(0.05)
            if failed is None and realtime:
                sup.stop([c for c in workers if c not in awaited])
                failed = next((c for c in workers if c.returncode != 0), None)
            progress.done()
            if failed is not None:
                reason = f"node {failed.spec.label} {failed.describe_exit()}: {failed.last_error()}"
                print(f"launch: {reason}", file=sys.stderr, flush=True)
                for c in sup.running():
                    if c.is_stopped():  # the likely cause of a timeout: say so
                        print(f"launch: node {c.spec.label} is stopped (SIGSTOP): it did not "
                              "run since", file=sys.stderr, flush=True)
                print("launch: stopping the other nodes", file=sys.stderr, flush=True)
                sup.stop([c for c in workers + viewers if c is not failed])
                sup.stop(recorders, grace=10.0)
                return result(EXIT_FAILED, reason)
            sup.stop(viewers)
            sup.stop(recorders, grace=30.0)
            bad = [c for c in recorders if c.returncode != 0]
            if bad:
                reason = f"node {bad[0].spec.label} {bad[0].describe_exit()}: {bad[0].last_error()}"
                print(f"launch: {reason}", file=sys.stderr, flush=True)
                return result(EXIT_FAILED, reason)
            return result(EXIT_OK)
        except _Interrupted:
            progress.done()
            workers = [c for c in sup.children if c.spec.executable not in HELPERS]
            if _ends_when_stopped(settings, workers):
                sup.stop(workers)
                sup.stop([c for c in sup.children if c not in workers], grace=30.0)
                if all(c.returncode == 0 for c in sup.children):
                    return result(EXIT_OK)
            print("launch: interrupted, stopping the graph", file=sys.stderr, flush=True)
            sup.stop(workers)
            sup.stop([c for c in sup.children if c not in workers], grace=10.0)
            return result(EXIT_INTERRUPTED, "interrupted")
        finally:
            signal.signal(signal.SIGINT, previous)
            signal.signal(signal.SIGTERM, previous_term)
            sup.stop_all()
