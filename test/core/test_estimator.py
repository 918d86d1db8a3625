"""The controller's pose EKF (core.estimator) on the team's own closed loop.

The plant draws white pose noise (0.5 mm, 1 mrad in circle_disturbed) and exact encoder
angles; the filter assumes exactly that noise, so its estimate must beat the measurement and
its innovations must look like the covariance it predicts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr_formation_ros.core.control import CtcController
from ddmr_formation_ros.core.estimator import EstimatorSettings, PoseEstimator
from ddmr_formation_ros.core.types import Pose2D, WheelState
from ddmr_formation_ros.settings import load_settings


def _trace(scenario: str, duration: float, overrides: dict | None = None,
           assumed_scale: float = 1.0) -> dict[str, np.ndarray]:
    """Run the team; per robot and step: truth, measurement, estimate, NIS, innovation, S."""
    settings, _ = load_settings(
        scenario, overrides={"scenario.duration": duration, **(overrides or {})}
    )
    stepper = settings.stepper()
    if assumed_scale != 1.0:  # the filter assumes a noise ``assumed_scale`` times the true one
        est = settings.estimator
        assert est is not None
        wrong = EstimatorSettings(est.position_stddev * assumed_scale,
                                  est.heading_stddev * assumed_scale,
                                  est.position_process_stddev, est.heading_process_stddev)
        for c in stepper.controllers:
            assert isinstance(c, CtcController)
            c.estimator = PoseEstimator(settings.robot, wrong)
    out: dict[str, list] = {k: [] for k in ("truth", "measured", "estimate", "nis", "nu")}
    for step in stepper:
        row = {k: [] for k in out}
        for s, c in zip(step.robots, stepper.controllers, strict=True):
            e = c.estimator
            gt, od = s.ground_truth, s.odom
            row["truth"].append((gt.x, gt.y, gt.yaw))
            row["measured"].append((od.x, od.y, od.yaw))
            row["estimate"].append(e.estimate if e is not None and e.estimate else (od.x, od.y,
                                                                                    od.yaw))
            row["nis"].append(math.nan if e is None or e.nis is None else e.nis)
            row["nu"].append((math.nan,) * 3 if e is None or e.innovation is None
                             else e.innovation)
        for k in out:
            out[k].append(row[k])
    return {k: np.array(v, dtype=float) for k, v in out.items()}


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def noisy() -> dict[str, np.ndarray]:
    return _trace("circle_disturbed", 20.0)


def test_estimate_beats_the_measurement(noisy: dict[str, np.ndarray]) -> None:
    """After the first second the estimate's error is about 20x smaller than the measurement's
    (measured 2026-12-17: position RMS 0.70 mm raw, 0.034 mm estimated, 20.7x; heading 1.00
    mrad against 0.051 mrad, 19.8x); asserted >= 10x, the margin for other seeds."""
    late = slice(100, None)
    d_raw = noisy["measured"][late] - noisy["truth"][late]
    d_est = noisy["estimate"][late] - noisy["truth"][late]
    pos_raw = np.sqrt(np.mean(d_raw[..., 0] ** 2 + d_raw[..., 1] ** 2))
    pos_est = np.sqrt(np.mean(d_est[..., 0] ** 2 + d_est[..., 1] ** 2))
    head_raw = np.sqrt(np.mean(_wrap(d_raw[..., 2]) ** 2))
    head_est = np.sqrt(np.mean(_wrap(d_est[..., 2]) ** 2))
    assert pos_raw == pytest.approx(0.5e-3 * math.sqrt(2), rel=0.05)  # the noise drawn
    assert pos_raw / pos_est >= 10.0
    assert head_raw / head_est >= 10.0


def test_innovations_match_the_noise_it_assumes(noisy: dict[str, np.ndarray]) -> None:
    """NIS = nu^T S^-1 nu is chi-square with 3 degrees of freedom when the assumed noise is the
    true one: mean 3, std of the mean over the 5997 samples sqrt(6 / 5997) = 0.032."""
    nis = noisy["nis"][1:].ravel()
    assert nis.size == 3 * 2000
    assert abs(np.mean(nis) - 3.0) < 0.15
    # per axis: the innovations' spread is the measurement noise (P is small against R)
    nu = noisy["nu"][1:].reshape(-1, 3)
    assert np.std(nu[:, 0]) == pytest.approx(0.5e-3, rel=0.05)
    assert np.std(nu[:, 2]) == pytest.approx(1e-3, rel=0.05)


def test_innovation_check_sees_a_wrong_noise_model() -> None:
    """The same check fails when the filter assumes twice the true noise (NIS mean ~ 3/4;
    measured 0.73)."""
    nis = _trace("circle_disturbed", 5.0, assumed_scale=2.0)["nis"][1:].ravel()
    assert np.mean(nis) == pytest.approx(0.75, rel=0.1)


def test_without_noise_it_changes_nothing() -> None:
    """Noise off: the filter is off, the commands are bit for bit those of no estimator."""
    cmds = {}
    for est in ("ekf", "none"):
        settings, _ = load_settings("eight", overrides={"scenario.duration": 3.0,
                                                        "estimator.type": est})
        cmds[est] = [tuple((c.tau_r, c.tau_l, c.eta_d_r, c.eta_d_l) for c in s.commands)
                     for s in settings.stepper()]
    assert cmds["ekf"] == cmds["none"]
    settings, _ = load_settings("circle_disturbed", overrides={"estimator.type": "none"})
    assert settings.estimator is None


def test_friction_alone_changes_nothing() -> None:
    """circle_disturbed with the noise off (friction on): the same bits with and without."""
    off = {"scenario.duration": 2.0, "noise.position_stddev": 0.0, "noise.heading_stddev": 0.0,
           "noise.wheel_speed_stddev": 0.0}
    runs = []
    for est in ("ekf", "none"):
        settings, _ = load_settings("circle_disturbed", overrides={**off, "estimator.type": est})
        runs.append([s.commands for s in settings.stepper()])
    assert runs[0] == runs[1]


def test_update_and_reset() -> None:
    settings, _ = load_settings("circle_disturbed")
    assert settings.estimator is not None
    e = PoseEstimator(settings.robot, settings.estimator)
    first = Pose2D(1.0, 2.0, 0.5, 0.1, 0.0)
    wheels = WheelState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert e.update(first, wheels) is first  # starts from its first measurement
    # at rest, a second measurement is averaged with the first (equal weights: P0 = R)
    second = Pose2D(1.002, 2.0, 0.5, 0.0, 0.0)
    got = e.update(second, wheels)
    assert got.x == pytest.approx(1.001, abs=1e-6)
    # encoders turning forward: the prediction moves along the heading by r dphi
    e.reset()
    e.update(Pose2D(0.0, 0.0, 0.0, 0.0, 0.0), wheels)
    turned = WheelState(0.4, 0.4, 0.0, 0.0, 0.0, 0.0)
    got = e.update(Pose2D(0.0, 0.0, 0.0, 0.0, 0.0), turned)
    assert e.innovation is not None
    assert e.innovation[0] == pytest.approx(-0.4 * settings.robot.wheel_radius, rel=1e-12)
    assert math.isfinite(got.x) and e.nis is not None and e.nis > 0
