"""Short closed-loop runs of the four shipped scenarios through Settings.stepper()."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr_formation_ros.core.noise import MeasurementNoise, NoiseSettings
from ddmr_formation_ros.core.robot import RobotParams
from ddmr_formation_ros.core.types import Pose2D, WheelState
from ddmr_formation_ros.settings import load_settings

DURATION = 5.0


def run(scenario: str, **overrides) -> dict[str, np.ndarray]:
    settings, _ = load_settings(scenario, overrides={"scenario.duration": DURATION, **overrides})
    rows, odom, cmds, s_vals = [], [], [], []
    for step in settings.stepper():
        rows.append([[r.ground_truth.x, r.ground_truth.y, r.ground_truth.yaw, ref.x, ref.y]
                     for r, ref in zip(step.robots, step.references, strict=True)])
        odom.append([[r.odom.x, r.odom.y, r.odom.yaw, r.wheels.speed_r] for r in step.robots])
        cmds.append([[c.tau_r, c.tau_l] for c in step.commands])
        s_vals.append(step.structure.s)
    return {"truth": np.array(rows), "odom": np.array(odom), "cmd": np.array(cmds),
            "s": np.array(s_vals)}


@pytest.fixture(scope="module")
def runs() -> dict[str, dict[str, np.ndarray]]:
    return {name: run(name) for name in ("circle", "circle_disturbed", "eight",
                                          "eight_disturbed")}


# The eight's peak is the start from rest: its slot moves at 0.5 m/s from t = 0 (5 mm a period);
# a few mm with the default gains (docs/tuning.md).
@pytest.mark.parametrize(("name", "limit"), [("circle", 5e-3), ("eight", 6e-3),
                                             ("circle_disturbed", 3e-2),
                                             ("eight_disturbed", 3e-2)])
def test_errors_small_and_finite(runs, name: str, limit: float) -> None:
    r = runs[name]
    for arr in r.values():
        assert np.all(np.isfinite(arr))
    truth = r["truth"]
    assert truth.shape == (round(DURATION / 0.01) + 1, 3, 5)
    err = np.hypot(truth[..., 3] - truth[..., 0], truth[..., 4] - truth[..., 1])
    assert err[0].max() == 0.0  # robots start exactly on their slots
    assert err.max() < limit
    # the robots really moved along the path (not a trivially frozen run)
    travelled = np.hypot(*(truth[-1, :, :2] - truth[0, :, :2]).T)
    assert np.all(travelled > 0.3)
    np.testing.assert_allclose(r["s"], np.arange(len(r["s"])) * 0.01, atol=1e-12)


def test_after_the_start_transient_tracking_is_tight(runs) -> None:
    """The largest error is the start (robots at rest, slots already moving); from t = 3 s on
    the undisturbed team tracks to micrometres, the disturbed one to a fraction of a mm."""

    def late_max_err(name: str) -> float:
        t = runs[name]["truth"][300:]
        return float(np.max(np.hypot(t[..., 3] - t[..., 0], t[..., 4] - t[..., 1])))

    assert late_max_err("circle") < 1e-5
    assert late_max_err("eight") < 1e-5
    for name in ("circle_disturbed", "eight_disturbed"):
        assert 1e-5 < late_max_err(name) < 2e-3


def test_noise_only_in_disturbed_runs_and_truth_never_noisy(runs) -> None:
    clean, noisy = runs["circle"], runs["circle_disturbed"]
    np.testing.assert_array_equal(clean["odom"][..., :3], clean["truth"][..., :3])
    diff = noisy["odom"][..., :2] - noisy["truth"][..., :2]
    assert 2e-4 < diff.std() < 1e-3  # sigma 0.5 mm
    heading = noisy["odom"][..., 2] - noisy["truth"][..., 2]
    assert 5e-4 < heading.std() < 2e-3  # sigma 1 mrad


def test_runs_are_deterministic(runs) -> None:
    again = run("eight_disturbed")
    for key, arr in runs["eight_disturbed"].items():
        np.testing.assert_array_equal(again[key], arr)


def test_seed_changes_the_noise(runs) -> None:
    other = run("eight_disturbed", **{"noise.seed": 2})
    base = runs["eight_disturbed"]
    assert not np.array_equal(other["odom"], base["odom"])
    np.testing.assert_array_equal(other["truth"][0], base["truth"][0])


def test_noise_differs_between_robots_and_seeds() -> None:
    ns = NoiseSettings(0.0005, 0.001, 0.01, seed=1)
    p = RobotParams()
    pose = Pose2D(1.0, 2.0, 0.3, 0.0, 0.0)
    wheels = WheelState(0.5, 0.6, 1.0, 1.0, 0.0, 0.0)

    def draws(seed: int, index: int) -> np.ndarray:
        noise = MeasurementNoise(NoiseSettings(0.0005, 0.001, 0.01, seed), index, p)
        out = []
        for _ in range(50):
            m_pose, m_wheels = noise.measure(pose, wheels)
            out.append([m_pose.x, m_pose.y, m_pose.yaw, m_wheels.speed_r, m_wheels.speed_l])
            assert (m_wheels.angle_r, m_wheels.angle_l) == (0.5, 0.6)  # encoders exact
        return np.array(out)

    a, b, c = draws(1, 0), draws(1, 1), draws(2, 0)
    assert not np.array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(a, draws(1, 0))
    assert abs(np.corrcoef(a[:, 0], b[:, 0])[0, 1]) < 0.5
    # zero-mean with the configured sigmas (loose: 50 samples)
    big = MeasurementNoise(ns, 0, p)
    samples = np.array([[q.x, q.yaw] for q, _ in (big.measure(pose, wheels)
                                                   for _ in range(4000))])
    assert samples[:, 0].std() == pytest.approx(0.0005, rel=0.1)
    assert samples[:, 1].std() == pytest.approx(0.001, rel=0.1)
    assert abs(samples[:, 0].mean() - 1.0) < 5e-5
    # twist recomputed from the noisy wheels
    q, w = MeasurementNoise(ns, 3, p).measure(pose, wheels)
    assert q.v == pytest.approx(p.wheel_radius * (w.speed_r + w.speed_l) / 2)
    assert not math.isclose(w.speed_r, 1.0, abs_tol=1e-9)


def test_disabled_noise_returns_truth() -> None:
    noise = MeasurementNoise(NoiseSettings(), 0, RobotParams())
    pose, wheels = Pose2D(1, 2, 3, 4, 5), WheelState(1, 2, 3, 4, 5, 6)
    assert noise.measure(pose, wheels) == (pose, wheels)


def test_stepper_has_n_plus_one_steps_and_stops() -> None:
    settings, _ = load_settings("circle", overrides={"scenario.duration": 0.05})
    stepper = settings.stepper()
    steps = list(stepper)
    assert [s.k for s in steps] == [0, 1, 2, 3, 4, 5]
    assert steps[-1].t == pytest.approx(0.05)
    with pytest.raises(StopIteration):
        stepper.step()
