"""Tracking and formation metrics on synthetic arrays with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ddmr_formation_ros.core.metrics import (
    SETTLING_BAND,
    Metrics,
    edge_metrics,
    format_table,
    robot_metrics,
    settling_time,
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
    assert m.settling_time == 0.0  # always inside 1 cm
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


def test_settling_time_cases() -> None:
    t = np.arange(6, dtype=float) + 10.0
    assert settling_time(t, np.array([0.05, 0.02, 0.001, 0.002, 0.0, 0.0])) == 12.0
    assert settling_time(t, np.array([0.05, 0.0, 0.02, 0.0, 0.0, 0.0])) == 13.0  # re-exits
    assert settling_time(t, np.zeros(6)) == 10.0  # always settled -> t[0]
    assert settling_time(t, np.array([0.0] * 5 + [0.02])) is None  # never settles
    assert settling_time(t, np.full(6, 1.0)) is None
    # the band is strict: |e| == band counts as outside
    assert settling_time(t, np.array([SETTLING_BAND] + [0.0] * 5)) == 11.0
    assert settling_time(t, np.full(6, 0.5), band=1.0) == 10.0
    assert SETTLING_BAND == 0.01


def test_robot_metrics_settling_from_a_decaying_error() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    e = 0.1 * np.exp(-t)  # crosses 1 cm at ln(10) = 2.3026 s
    z = np.zeros_like(t)
    m = robot_metrics(t, z, z, z, e, z, z)
    assert m.settling_time == pytest.approx(math.log(10.0), abs=0.01)
    assert m.settling_time >= math.log(10.0)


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
