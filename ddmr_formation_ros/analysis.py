"""Metrics of a recorded run: the bag reader's arrays through the core's metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .bag.reader import read_run
from .core.metrics import Metrics, edge_metrics, robot_metrics


def metrics_from_bag(path: str | Path) -> Metrics:
    """Per-robot tracking metrics and the formation's edge errors of the bag at ``path``."""
    run = read_run(Path(path))
    robots = {}
    for name, r in run.robots.items():
        robots[name] = robot_metrics(r.t, r.x, r.y, r.yaw, r.xd, r.yd, r.thetad)
    names = list(run.robots)
    edges = []
    if len(names) > 1:
        k = min(run.robots[n].t.size for n in names)
        actual = np.stack(
            [np.column_stack([run.robots[n].x[:k], run.robots[n].y[:k]]) for n in names]
        )
        desired = np.stack(
            [np.column_stack([run.robots[n].xd[:k], run.robots[n].yd[:k]]) for n in names]
        )
        edges = edge_metrics(names, actual, desired)
    return Metrics(robots, edges)
