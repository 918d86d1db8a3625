"""Reference trajectories: exact derivatives against finite differences, paper geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.trajectory import (
    Lemniscate,
    Line,
    Lissajous,
    make_trajectory,
    sample,
)

TRAJECTORIES = {
    "circle": make_trajectory("circle", (4.0, 4.0), (30.0, 30.0)),
    "figure_eight": make_trajectory("figure_eight", (5.0, 10.0), (10.0, 20.0)),
    "line": make_trajectory("line", (4.0, 4.0), (30.0, 30.0), (1.0, -2.0), 0.5, 0.6),
    "lemniscate": make_trajectory("lemniscate", (3.0, 0.0), (8.0, 0.0), (0.5, 0.5)),
}
TIMES = [0.0, 1.3, 17.0, 55.5, 100.0]


def pos(traj, s: float) -> np.ndarray:
    return np.array(sample(traj, s, order=0)[0])


def derivs(traj, s: float, order: int = 3) -> np.ndarray:
    return np.array(sample(traj, s, order=order))  # shape (order + 1, 2)


@pytest.mark.parametrize("name", TRAJECTORIES)
@pytest.mark.parametrize("s", TIMES)
def test_derivatives_match_finite_differences(name: str, s: float) -> None:
    traj = TRAJECTORIES[name]
    d = derivs(traj, s)
    np.testing.assert_allclose(d[0], pos(traj, s), rtol=0, atol=1e-14)
    h = 1e-3
    pm, p0, pp = pos(traj, s - h), pos(traj, s), pos(traj, s + h)
    vel_fd = (pp - pm) / (2 * h)
    acc_fd = (pp - 2 * p0 + pm) / h**2
    np.testing.assert_allclose(d[1], vel_fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(d[2], acc_fd, rtol=0, atol=1e-6)
    # jerk: central difference of the exact acceleration
    h = 1e-4
    jerk_fd = (derivs(traj, s + h, 2)[2] - derivs(traj, s - h, 2)[2]) / (2 * h)
    np.testing.assert_allclose(d[3], jerk_fd, rtol=0, atol=1e-9)
    # and a 4-point position stencil for the jerk, h = 1e-2
    h = 1e-2
    p = [pos(traj, s + k * h) for k in (-2, -1, 1, 2)]
    jerk_pos = (p[3] - 2 * p[2] + 2 * p[1] - p[0]) / (2 * h**3)
    np.testing.assert_allclose(d[3], jerk_pos, rtol=0, atol=1e-6)


def test_circle_geometry() -> None:
    traj = TRAJECTORIES["circle"]
    for s in np.linspace(0.0, 200.0, 37):
        x, y = pos(traj, s)
        assert math.hypot(x, y) == pytest.approx(4.0, rel=1e-14)
        v = derivs(traj, s, 1)[1]
        assert np.linalg.norm(v) == pytest.approx(4.0 / 30.0, rel=1e-13)
    period = 60 * math.pi
    assert period == pytest.approx(188.5, abs=0.01)
    np.testing.assert_allclose(pos(traj, period), pos(traj, 0.0), atol=1e-12)
    np.testing.assert_allclose(pos(traj, 10 + period), pos(traj, 10.0), atol=1e-12)
    assert np.linalg.norm(pos(traj, period / 2) - pos(traj, 0.0)) == pytest.approx(8.0)
    np.testing.assert_allclose(pos(traj, 0.0), [0.0, 4.0], atol=1e-15)  # paper: (4 sin, 4 cos)


def test_figure_eight_geometry() -> None:
    traj = TRAJECTORIES["figure_eight"]
    period = 40 * math.pi
    assert period == pytest.approx(125.7, abs=0.05)
    for s in (0.0, 3.0, 50.0):
        np.testing.assert_allclose(pos(traj, s + period), pos(traj, s), atol=1e-12)
    assert np.linalg.norm(pos(traj, period / 2) - pos(traj, 0.0)) > 1.0  # not a shorter period
    xs = [pos(traj, s) for s in np.linspace(0, period, 400)]
    arr = np.array(xs)
    assert arr[:, 0].max() == pytest.approx(5.0, abs=1e-3)
    assert arr[:, 1].max() == pytest.approx(10.0, abs=1e-3)
    # x = 5 sin(s/10) crosses zero twice per y-period: a figure eight crossing at (0, 0)
    np.testing.assert_allclose(pos(traj, 10 * math.pi), [0.0, 0.0], atol=1e-12)


def test_line_is_straight_at_constant_speed() -> None:
    traj = Line(speed=0.5, heading=0.6, start_x=1.0, start_y=-2.0)
    d = derivs(traj, 7.0)
    np.testing.assert_allclose(d[0], [1 + 3.5 * math.cos(0.6), -2 + 3.5 * math.sin(0.6)])
    np.testing.assert_allclose(d[1], [0.5 * math.cos(0.6), 0.5 * math.sin(0.6)])
    np.testing.assert_allclose(d[2:], 0.0, atol=1e-15)


def test_lemniscate_starts_at_crossing_and_is_periodic() -> None:
    traj = Lemniscate(amplitude=3.0, time_scale=8.0)
    np.testing.assert_allclose(pos(traj, 0.0), [0.0, 0.0], atol=1e-15)
    v = derivs(traj, 0.0, 1)[1]
    # It leaves the crossing heading -45 deg (+x, -y); the docstring says '+x/+y' (doubtful).
    assert v[0] > 0
    assert v[1] == pytest.approx(-v[0], rel=1e-12)
    np.testing.assert_allclose(pos(traj, 2 * math.pi * 8.0), [0.0, 0.0], atol=1e-12)
    # Bernoulli: (x^2 + y^2)^2 = a^2 (x^2 - y^2)
    for s in np.linspace(0, 50, 17):
        x, y = pos(traj, s)
        assert (x * x + y * y) ** 2 == pytest.approx(9.0 * (x * x - y * y), abs=1e-12)


def test_unknown_type() -> None:
    with pytest.raises(ParameterError) as info:
        make_trajectory("spiral", (1.0, 1.0), (1.0, 1.0))
    assert info.value.name == "trajectory.type"
    assert "'trajectory.type'" in str(info.value) and "spiral" in str(info.value)


@pytest.mark.parametrize(
    ("build", "name"),
    [(lambda: Lissajous(0.0, 1.0, 1.0, 1.0), "trajectory.amplitude"),
     (lambda: Lissajous(1.0, 1.0, -1.0, 1.0), "trajectory.time_scale"),
     (lambda: Lissajous(1.0, 1.0, 1.0, math.nan), "trajectory.time_scale"),
     (lambda: Lissajous(1.0, 1.0, 1.0, 1.0, math.inf), "trajectory.center"),
     (lambda: Line(0.0), "trajectory.speed"),
     (lambda: Line(1.0, math.nan), "trajectory.heading"),
     (lambda: Lemniscate(1.0, 0.0), "trajectory.time_scale"),
     (lambda: Lemniscate(-1.0, 1.0), "trajectory.amplitude")],
)
def test_rejects_bad_parameters(build, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        build()
    assert info.value.name == name
