"""Reference trajectories c(s) of the virtual structure (docs/model.md section 2).

A trajectory maps the structure's own time s (s) to a planar position (m). Each one is written
once as formulas of a :class:`~ddmr_formation_ros.core.jet.Jet`, so velocity, acceleration and
higher derivatives come out exact. ``sample`` gives plain floats for plotting and tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from ..params import TRAJECTORY_TYPES, default
from . import jet as J
from .errors import ParameterError, check_number
from .jet import Jet


class Trajectory(Protocol):
    """A planar path parametrized by time."""

    def position(self, s: Jet) -> tuple[Jet, Jet]:
        """(x, y) as jets (m) of the jet time s."""
        ...


def sample(traj: Trajectory, s: float, order: int = 2) -> list[tuple[float, float]]:
    """[(x, y), (x', y'), ...] at time s up to the given derivative order (SI units)."""
    x, y = traj.position(Jet.variable(s, 1.0, order))
    return list(zip(x.derivatives(), y.derivatives(), strict=True))


def _positive(name: str, value: float) -> float:
    return check_number(name, value, 0.0, strict=True)


def _finite(name: str, value: float) -> float:
    return check_number(name, value)


@dataclass(frozen=True, slots=True)
class Lissajous:
    """x = cx + ax sin(s / tx), y = cy + ay cos(s / ty).

    The paper's circle is ax = ay = 4 m, tx = ty = 30 s (one lap 60 pi s); its figure-eight is
    ax = 5 m, ay = 10 m, tx = 10 s, ty = 20 s (one period 40 pi s).
    """

    amplitude_x: float
    amplitude_y: float
    time_scale_x: float
    time_scale_y: float
    center_x: float = default("trajectory.center")[0]
    center_y: float = default("trajectory.center")[1]

    def __post_init__(self) -> None:
        _positive("trajectory.amplitude", self.amplitude_x)
        _positive("trajectory.amplitude", self.amplitude_y)
        _positive("trajectory.time_scale", self.time_scale_x)
        _positive("trajectory.time_scale", self.time_scale_y)
        _finite("trajectory.center", self.center_x)
        _finite("trajectory.center", self.center_y)

    def position(self, s: Jet) -> tuple[Jet, Jet]:
        sx, _ = J.sincos(s / self.time_scale_x)
        _, cy = J.sincos(s / self.time_scale_y)
        return self.center_x + self.amplitude_x * sx, self.center_y + self.amplitude_y * cy


@dataclass(frozen=True, slots=True)
class Line:
    """A straight line at constant speed: c(s) = start + speed s (cos heading, sin heading)."""

    speed: float
    heading: float = default("trajectory.heading")
    start_x: float = default("trajectory.center")[0]
    start_y: float = default("trajectory.center")[1]

    def __post_init__(self) -> None:
        _positive("trajectory.speed", self.speed)
        _finite("trajectory.heading", self.heading)
        _finite("trajectory.center", self.start_x)
        _finite("trajectory.center", self.start_y)

    def position(self, s: Jet) -> tuple[Jet, Jet]:
        ux, uy = math.cos(self.heading), math.sin(self.heading)
        return self.start_x + (self.speed * ux) * s, self.start_y + (self.speed * uy) * s


@dataclass(frozen=True, slots=True)
class Lemniscate:
    """Lemniscate of Bernoulli with half-width a (m), one lap every 2 pi time_scale (s).

    x = cx + a cos(u) / (1 + sin(u)^2),  y = cy + a sin(u) cos(u) / (1 + sin(u)^2),
    u = s / time_scale - pi / 2, so that it starts at the crossing point (cx, cy) heading
    -45 degrees (towards +x, -y, velocity a / (2 time_scale) (1, -1)), first round the right
    (x > cx) lobe counter-clockwise, then the left lobe clockwise.
    """

    amplitude: float
    time_scale: float
    center_x: float = default("trajectory.center")[0]
    center_y: float = default("trajectory.center")[1]

    def __post_init__(self) -> None:
        _positive("trajectory.amplitude", self.amplitude)
        _positive("trajectory.time_scale", self.time_scale)
        _finite("trajectory.center", self.center_x)
        _finite("trajectory.center", self.center_y)

    def position(self, s: Jet) -> tuple[Jet, Jet]:
        su, cu = J.sincos(s / self.time_scale - 0.5 * math.pi)
        den = 1.0 + su * su
        return (
            self.center_x + self.amplitude * (cu / den),
            self.center_y + self.amplitude * (su * cu / den),
        )




def make_trajectory(
    kind: str,
    amplitude: tuple[float, float],
    time_scale: tuple[float, float],
    center: tuple[float, float] = default("trajectory.center"),
    speed: float = default("trajectory.speed"),
    heading: float = default("trajectory.heading"),
) -> Trajectory:
    """Build a trajectory by name (see TRAJECTORY_TYPES); lengths in m, times in s."""
    if kind in ("circle", "figure_eight"):
        return Lissajous(amplitude[0], amplitude[1], time_scale[0], time_scale[1], *center)
    if kind == "line":
        return Line(speed, heading, *center)
    if kind == "lemniscate":
        return Lemniscate(amplitude[0], time_scale[0], *center)
    choices = ", ".join(TRAJECTORY_TYPES)
    raise ParameterError("trajectory.type", f"unknown trajectory {kind!r}; choose one of {choices}")
