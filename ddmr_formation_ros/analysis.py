"""Metrics of a recorded run: the bag reader's arrays through the core's metrics."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import protocol
from .bag.reader import RunData, iter_messages, read_run
from .core.metrics import Metrics, edge_errors, edge_metrics, recovery_time, robot_metrics


def _positions(run: RunData) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Robot names and the actual and desired positions, shape (N, K, 2) (m)."""
    names = list(run.robots)
    k = min(run.robots[n].t.size for n in names)
    actual = np.stack(
        [np.column_stack([run.robots[n].x[:k], run.robots[n].y[:k]]) for n in names]
    )
    desired = np.stack(
        [np.column_stack([run.robots[n].xd[:k], run.robots[n].yd[:k]]) for n in names]
    )
    return names, actual, desired


def metrics_from_bag(path: str | Path) -> Metrics:
    """Per-robot tracking metrics and the formation's edge errors of the bag at ``path``."""
    return metrics_from_run(read_run(Path(path)))


def metrics_from_run(run: RunData) -> Metrics:
    """Per-robot tracking metrics (with the effort and smoothness figures: commanded torques,
    yaw rate against the slot's, measured wheel speeds against the controller's eta_d) and the
    formation's edge errors of a run read from a bag."""
    robots = {}
    for name, r in run.robots.items():
        robots[name] = robot_metrics(
            r.t, r.x, r.y, r.yaw, r.xd, r.yd, r.thetad,
            torque=r.torque, yaw_rate=r.yaw_rate, yaw_rate_d=r.yaw_rate_d,
            wheel_speed=r.wheel_speed, speed_ref=r.speed_ref,
        )
    edges = []
    if len(run.robots) > 1:
        edges = edge_metrics(*_positions(run))
    return Metrics(robots, edges)


@dataclass(frozen=True, slots=True)
class PushFigures:
    """How a formation took a push (from the recorded bag).

    Attributes:
        recovery_time: from the push's start until the largest edge-length error stays under
            1 cm for good (s); None if it never does.
        structure_time: the structure's time s at the end of the run (s, /formation/progress);
            the duration minus it is what waiting for the pushed robot cost in tracking time.
    """

    recovery_time: float | None
    structure_time: float | None


def push_figures(run: RunData, push_start: float) -> PushFigures:
    """Recovery time after a push starting at ``push_start`` (s) and the structure's final s,
    from a run read from a bag (the structure's time from the same bag's /formation/progress)."""
    rec = None
    if len(run.robots) > 1:
        _, actual, desired = _positions(run)
        worst = edge_errors(actual, desired)[1].max(axis=0)
        t = next(iter(run.robots.values())).t[: worst.size]
        rec = recovery_time(t, worst, push_start)
    s_end = None
    for _, _, _, msg in iter_messages(run.path, [protocol.FORMATION_PROGRESS]):
        s_end = msg.time_ref.sec + msg.time_ref.nanosec * 1e-9
    return PushFigures(rec, s_end)
