"""Tracking and formation metrics on synthetic arrays with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ddmr_formation_ros.core.metrics import (
    PRECISION_LENGTH,
    PRECISION_MSE,
    RECOVERY_BAND,
    SETTLING_FRACTION,
    Metrics,
    edge_metrics,
    format_comparison,
    format_figure,
    format_length,
    format_mse,
    format_table,
    robot_metrics,
    settling_band,
    settling_time,
    stays_below,
    wrap_angle,
)

T = np.arange(0.0, 1.0, 0.1)  # 10 samples


def test_robot_metrics_known_values() -> None:
    x = np.zeros(10)
    y = np.zeros(10)
    xd = np.full(10, 0.003)
    yd = np.array([0.004] * 5 + [0.0] * 5)
    yaw = np.zeros(10)
    thd = np.array([0.1] * 5 + [-0.2] * 5)
    m = robot_metrics(T, x, y, yaw, xd, yd, thd)
    assert m.mse_x == pytest.approx(9e-6, rel=1e-12)
    assert m.mse_y == pytest.approx(0.5 * 16e-6, rel=1e-12)
    assert m.rmse == pytest.approx(math.sqrt(9e-6 + 8e-6), rel=1e-12)
    assert m.max_abs_error == pytest.approx(0.005, rel=1e-12)
    assert m.settling_time == 0.0  # no transient above the steady level
    assert m.rms_heading_error == pytest.approx(math.sqrt((0.01 + 0.04) / 2), rel=1e-12)
    assert m.max_heading_error == pytest.approx(0.2, rel=1e-12)
    assert m.samples == 10


def test_error_sign_is_desired_minus_actual() -> None:
    z = np.zeros(3)
    m = robot_metrics(T[:3], np.array([1.0, 1.0, 1.0]), z, z, z, z, z)
    assert m.mse_x == pytest.approx(1.0)
    assert m.mse_y == 0.0


def test_heading_error_wraps() -> None:
    z = np.zeros(4)
    yaw = np.full(4, math.pi - 0.05)
    thd = np.full(4, -math.pi + 0.05)
    m = robot_metrics(T[:4], z, z, yaw, z, z, thd)
    assert m.max_heading_error == pytest.approx(0.1, abs=1e-12)


def test_stays_below_cases() -> None:
    t = np.arange(6, dtype=float) + 10.0
    band = RECOVERY_BAND
    assert stays_below(t, np.array([0.05, 0.02, 0.001, 0.002, 0.0, 0.0]), band) == 12.0
    assert stays_below(t, np.array([0.05, 0.0, 0.02, 0.0, 0.0, 0.0]), band) == 13.0  # re-exits
    assert stays_below(t, np.zeros(6), band) == 10.0  # always settled -> t[0]
    assert stays_below(t, np.array([0.0] * 5 + [0.02]), band) is None  # never settles
    assert stays_below(t, np.full(6, 1.0), band) is None
    # the band is strict: |e| == band counts as outside
    assert stays_below(t, np.array([RECOVERY_BAND] + [0.0] * 5), band) == 11.0
    assert stays_below(t, np.full(6, 0.5), 1.0) == 10.0
    assert RECOVERY_BAND == 0.01


def test_robot_metrics_settling_from_a_decaying_error() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    e = 0.1 * np.exp(-t)  # falls to 2 % of its peak at ln(50) = 3.912 s
    z = np.zeros_like(t)
    m = robot_metrics(t, z, z, z, e, z, z)
    assert SETTLING_FRACTION == 0.02
    assert m.settling_time == pytest.approx(math.log(50.0), abs=0.01)
    assert m.settling_time >= math.log(50.0)
    # the same shape 1000 times smaller settles at the same time: the band is the run's own
    m = robot_metrics(t, z, z, z, 1e-3 * e, z, z)
    assert m.settling_time == pytest.approx(math.log(50.0), abs=0.01)


def _noise(k: int, level: float, seed: int = 1) -> np.ndarray:
    """|e| of a 2-D Gaussian error of std ``level`` per axis (m), k samples."""
    rng = np.random.default_rng(seed)
    return np.hypot(*rng.normal(0.0, level, (2, k)))


def test_settling_into_a_noise_floor_is_where_the_transient_meets_it() -> None:
    """A transient decaying into noise 1 % of its peak: 2 % of the peak is inside the noise,
    which crosses it until the end; the band is then the noise's own level, and the transient
    is over where it reaches it (about ln(100 / 5) = 3.0 s), not at the last noise spike."""
    t = np.linspace(0.0, 100.0, 10001)
    e = np.hypot(1e-3 * np.exp(-t), _noise(t.size, 1e-5))
    assert stays_below(t, e, SETTLING_FRACTION * e.max()) > 90.0  # the plain 2 % band
    settle = settling_time(t, e)
    assert settle is not None and 2.0 < settle < 4.5
    assert settling_band(t, e) > SETTLING_FRACTION * e.max()


def test_settling_without_a_transient() -> None:
    t = np.linspace(0.0, 100.0, 10001)
    assert settling_time(t, _noise(t.size, 1e-4)) == 0.0  # noise only: nothing settles
    assert settling_time(t + 5.0, _noise(t.size, 1e-4, seed=2)) == 5.0  # t[0]
    assert settling_time(t, _noise(t.size, 1e-15)) == 0.0  # rounding only
    assert settling_time(t, np.zeros(t.size)) == 0.0
    assert settling_time(np.array([0.0]), np.array([0.3])) == 0.0


def test_settling_never() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    assert settling_time(t, 1e-3 * t) is None  # grows to the end
    assert settling_time(t, 1e-3 * np.exp(0.2 * t)) is None  # e-fold in the half-run: grows
    e = 0.1 * np.exp(-t)
    e[-1] = 0.05  # a kick at the last sample: still outside
    assert settling_time(t, e) is None
    assert settling_time(np.array([]), np.array([])) is None
    assert settling_time(t, np.full(t.size, np.nan)) is None


def test_settling_leaves_out_missing_samples() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    e = 0.1 * np.exp(-t)
    e[500] = np.nan
    assert settling_time(t, e) == pytest.approx(math.log(50.0), abs=0.01)


def test_edge_metrics_rigid_and_deformed() -> None:
    names = ["a", "b", "c"]
    k = 5
    base = np.array([[0.0, 0.0], [-0.5, 0.5], [-0.5, -0.5]])
    angles = np.linspace(0.0, 1.0, k)
    rot = np.stack([np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
                    for a in angles])
    shift = np.stack([angles, 2 * angles], axis=1)
    desired = np.einsum("kij,nj->nki", rot, base) + shift  # (N, K, 2)
    # the same triangle rotated and translated differently: still rigid
    actual = np.einsum("kij,nj->nki", rot[::-1], base) - shift
    edges = edge_metrics(names, actual, desired)
    assert [(e.a, e.b) for e in edges] == [("a", "b"), ("a", "c"), ("b", "c")]
    assert all(e.max_error < 1e-14 for e in edges)
    # stretch robot c 0.1 m further away from a along a-c at the last sample only
    deformed = actual.copy()
    d_ac = deformed[2, -1] - deformed[0, -1]
    deformed[2, -1] += 0.1 * d_ac / np.linalg.norm(d_ac)
    edges = edge_metrics(names, deformed, desired)
    ac = edges[1]
    assert ac.max_error == pytest.approx(0.1, rel=1e-12)
    assert ac.rms_error == pytest.approx(0.1 / math.sqrt(k), rel=1e-12)
    assert edges[0].max_error < 1e-14
    assert edges[2].max_error > 0.0
    m = Metrics({}, edges)
    assert m.max_edge_error == pytest.approx(0.1, rel=1e-12)
    want_rms = math.sqrt(sum(e.rms_error**2 for e in edges) / 3)
    assert m.rms_edge_error == pytest.approx(want_rms)
    assert Metrics({}, []).max_edge_error == 0.0 and Metrics({}, []).rms_edge_error == 0.0


def test_to_json_and_table() -> None:
    z = np.zeros(3)
    rm = robot_metrics(T[:3], z, z, z, np.array([0.0, 0.0, 0.5]), z, z)
    m = Metrics({"robot1": rm}, edge_metrics(["robot1", "robot2"], np.zeros((2, 3, 2)),
                                              np.zeros((2, 3, 2))))
    doc = json.loads(json.dumps(m.to_json()))
    assert doc["robots"]["robot1"]["settling_time"] is None
    assert doc["robots"]["robot1"]["max_abs_error"] == pytest.approx(0.5)
    assert doc["formation"]["edges"][0]["a"] == "robot1"
    table = format_table(m)
    assert "robot1" in table and "never" in table and "robot1-robot2" in table


def test_wrap_angle() -> None:
    a = np.array([0.0, math.pi, -math.pi, 3 * math.pi / 2, -3 * math.pi / 2, 7.0, 100.0])
    w = wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert w[1] == pytest.approx(-math.pi)
    assert w[3] == pytest.approx(-math.pi / 2)
    assert w[4] == pytest.approx(math.pi / 2)
    assert wrap_angle(np.array([0.3]))[0] == pytest.approx(0.3, abs=1e-15)


def test_ratio_of_zero_to_zero_says_nothing() -> None:
    from ddmr_formation_ros.core.metrics import ratio

    assert ratio(0.0, 0.0) is None  # printed '-' by --compare, null in its JSON
    assert ratio(0.0, 1.0) is None
    assert ratio(2.0, 1.0) == 0.5
    assert ratio(None, 1.0) is None and ratio(1.0, float("nan")) is None


def test_figures_below_double_precision_print_as_such() -> None:
    assert PRECISION_LENGTH == 1e-12 and PRECISION_MSE == 1e-24
    assert format_mse(1.0362e-30) == "<1e-24"
    assert format_mse(0.0) == "<1e-24"
    assert format_mse(2.1961e-20) == "2.1961e-20"
    assert format_mse(float("nan")) == "-" and format_mse(None) == "-"
    assert format_length(3e-15) == "<1e-12"
    assert format_length(3.333e-4, ".3e") == "3.333e-04"
    assert format_figure(-1e-30, 1e-24) == "<1e-24"


def test_table_and_json_below_precision() -> None:
    """The table says '<1e-24' for a rounding-level MSE; the JSON keeps the number."""
    t = np.linspace(0.0, 10.0, 1001)
    z = np.zeros_like(t)
    xd = np.where(t < 5.0, 1e-3, 1e-16)  # after 5 s only rounding is left
    m = Metrics({"robot1": robot_metrics(t, z, z, z, xd, z, z)}, [])
    row = next(line for line in format_table(m).splitlines() if line.startswith("robot1"))
    cells = row.split()
    assert cells[-2:] == ["<1e-24", "<1e-24"] and len(cells) == 8
    doc = m.to_json()["robots"]["robot1"]
    assert doc["mse_x_settled"] == pytest.approx(1e-32)
    assert doc["mse_y_settled"] == 0.0


def test_comparison_below_precision() -> None:
    t = np.linspace(0.0, 10.0, 101)
    z = np.zeros_like(t)
    a = Metrics({"robot1": robot_metrics(t, z, z, z, np.full(t.size, 1e-16), z, z)}, [])
    b = Metrics({"robot1": robot_metrics(t, z, z, z, np.full(t.size, 3e-16), z, z)}, [])
    rows = {line.split()[1]: line.split() for line in
            format_comparison(a, b, "A", "B").splitlines() if line.startswith("robot1")}
    assert rows["MSE"][-3:] == ["<1e-24", "<1e-24", "-"]  # a ratio of roundings says nothing
