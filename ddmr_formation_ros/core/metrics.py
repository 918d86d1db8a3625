"""Tracking and formation metrics (shared/MODEL.md section 4), from ground truth only.

For robot i at every control step: e_x = x_d - x, e_y = y_d - y of the axle midpoint A against
its slot, and the heading error wrap(theta_d - theta). MSE over the whole run from t = 0 (every
sample counts once). Arrays are numpy, shape (K,) over the K samples; lengths in m, time in s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

SETTLING_BAND = 0.01
"""|e| under which a robot counts as settled (m)."""


@dataclass(frozen=True, slots=True)
class RobotMetrics:
    """One robot's tracking figures.

    Attributes:
        mse_x, mse_y: mean of e_x^2, e_y^2 (m^2).
        rmse: sqrt(mean(e_x^2 + e_y^2)) (m).
        max_abs_error: max |e| = max sqrt(e_x^2 + e_y^2) (m).
        settling_time: first time after which |e| stays under SETTLING_BAND (s, counted from
            the first sample); None if the last sample is outside the band.
        rms_heading_error, max_heading_error: of wrap(theta_d - theta) (rad).
        samples: number of samples K.
    """

    mse_x: float
    mse_y: float
    rmse: float
    max_abs_error: float
    settling_time: float | None
    rms_heading_error: float
    max_heading_error: float
    samples: int


@dataclass(frozen=True, slots=True)
class EdgeMetrics:
    """One inter-robot distance against its desired length: RMS and max |error| (m)."""

    a: str
    b: str
    rms_error: float
    max_error: float


@dataclass(frozen=True, slots=True)
class Metrics:
    """All robots' tracking metrics and the formation's shape error."""

    robots: dict[str, RobotMetrics]
    edges: list[EdgeMetrics]

    @property
    def max_edge_error(self) -> float:
        """Largest edge-length error over all edges and samples (m)."""
        return max((e.max_error for e in self.edges), default=0.0)

    @property
    def rms_edge_error(self) -> float:
        """RMS edge-length error over all edges and samples (m)."""
        if not self.edges:
            return 0.0
        return math.sqrt(sum(e.rms_error**2 for e in self.edges) / len(self.edges))

    def to_json(self) -> dict:
        """The JSON shape of shared/INTERFACES.md: {'robots': {name: {...}}, 'formation': ...}."""
        return {
            "robots": {name: asdict(m) for name, m in self.robots.items()},
            "formation": {
                "max_edge_error": self.max_edge_error,
                "rms_edge_error": self.rms_edge_error,
                "edges": [asdict(e) for e in self.edges],
            },
        }


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi) (rad)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def settling_time(t: np.ndarray, err: np.ndarray, band: float = SETTLING_BAND) -> float | None:
    """First time after which err stays below band (s): t[0] if always inside, None if never."""
    outside = np.nonzero(err >= band)[0]
    if outside.size == 0:
        return float(t[0]) if t.size else 0.0
    last = outside[-1]
    if last + 1 >= t.size:
        return None
    return float(t[last + 1])


def robot_metrics(
    t: np.ndarray,
    x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
    xd: np.ndarray, yd: np.ndarray, thd: np.ndarray,
) -> RobotMetrics:
    """Tracking metrics of one robot from aligned samples, shape (K,) each."""
    ex, ey = xd - x, yd - y
    e = np.hypot(ex, ey)
    eh = np.abs(wrap_angle(thd - yaw))
    return RobotMetrics(
        mse_x=float(np.mean(ex * ex)),
        mse_y=float(np.mean(ey * ey)),
        rmse=float(np.sqrt(np.mean(ex * ex + ey * ey))),
        max_abs_error=float(np.max(e)),
        settling_time=settling_time(t - t[0], e) if t.size else None,
        rms_heading_error=float(np.sqrt(np.mean(eh * eh))),
        max_heading_error=float(np.max(eh)),
        samples=int(t.size),
    )


def edge_metrics(
    names: list[str], actual: np.ndarray, desired: np.ndarray
) -> list[EdgeMetrics]:
    """Every pair's distance error; actual and desired have shape (N, K, 2) (m).

    The desired length of an edge is the distance between the two slots at the same sample,
    so a formation that changes size over time is measured against its own schedule.
    """
    out = []
    n = len(names)
    for i in range(n):
        for j in range(i + 1, n):
            da = np.linalg.norm(actual[i] - actual[j], axis=-1)
            dd = np.linalg.norm(desired[i] - desired[j], axis=-1)
            err = np.abs(da - dd)
            out.append(EdgeMetrics(names[i], names[j], float(np.sqrt(np.mean(err**2))),
                                   float(np.max(err))))
    return out


def format_table(m: Metrics) -> str:
    """A plain-text table: one row per robot, then the formation's edge errors."""
    head = (f"{'robot':<10} {'MSE e_x (m^2)':>14} {'MSE e_y (m^2)':>14} {'RMSE (m)':>11} "
            f"{'max |e| (m)':>11} {'settling (s)':>12}")
    lines = [head, "-" * len(head)]
    for name, r in m.robots.items():
        settle = "never" if r.settling_time is None else f"{r.settling_time:.2f}"
        lines.append(
            f"{name:<10} {r.mse_x:>14.4e} {r.mse_y:>14.4e} {r.rmse:>11.3e} "
            f"{r.max_abs_error:>11.3e} {settle:>12}"
        )
    if m.edges:
        lines.append("")
        lines.append(f"{'edge':<20} {'RMS error (m)':>14} {'max error (m)':>14}")
        for e in m.edges:
            lines.append(f"{e.a + '-' + e.b:<20} {e.rms_error:>14.3e} {e.max_error:>14.3e}")
        lines.append(f"{'formation':<20} {m.rms_edge_error:>14.3e} {m.max_edge_error:>14.3e}")
    return "\n".join(lines)
