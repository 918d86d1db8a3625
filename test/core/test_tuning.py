"""The default gains and estimator meet the project's targets and keep their margins.

Targets (docs/tuning.md): with the lockstep set, every robot and axis at most
4.5e-10 m^2 undisturbed and 1e-6 m^2 disturbed, over the whole run from rest and after
settling (samples from SETTLED_AFTER = 5 s on); on the disturbed scenarios, after the first
second, the torque-change RMS and the yaw-rate error std at most 0.05 (N m, rad/s), the torque
RMS at most 1.2x the friction-only run's, no wheel running backwards on the circle. The
real-time set is stable with a one-period delay and +-20 % model error. Whole-run figures come
from full-length runs except where a 20 s run's figure is an upper bound of the full run's
(the error after 20 s is negligible and the shorter run divides the same transient by fewer
samples).
"""

from __future__ import annotations

import math

import pytest

from ddmr_formation_ros.core.control import ControllerGains
from ddmr_formation_ros.core.metrics import SETTLED_AFTER, RobotMetrics, robot_metrics
from ddmr_formation_ros.jobs.tuning import closed_loop, team_metrics
from ddmr_formation_ros.settings import SPECS, load_settings

UNDISTURBED_TARGET = 4.5e-10  # m^2
DISTURBED_TARGET = 1e-6  # m^2
SMOOTH_TARGET = 0.05  # N m (torque change RMS) and rad/s (yaw-rate error std)
NO_NOISE = {"noise.position_stddev": 0.0, "noise.heading_stddev": 0.0,
            "noise.wheel_speed_stddev": 0.0}


def _realtime_gains() -> ControllerGains:
    settings, _ = load_settings("eight", overrides={"scenario.time_mode": "realtime"})
    return settings.gains


def _metrics(scenario: str, duration: float, **options: object) -> list[RobotMetrics]:
    settings, _ = load_settings(scenario, overrides={"scenario.duration": duration})
    return team_metrics(settings, **options)


def test_defaults_agree_between_schema_and_dataclass() -> None:
    gains = ControllerGains()
    assert SPECS["controller.outer_gain"].default == list(gains.outer_gain)
    assert SPECS["controller.kp"].default == gains.kp
    assert SPECS["controller.kd"].default == gains.kd
    assert SPECS["controller.control_point"].default == gains.control_point == 0.05


def test_realtime_mode_uses_the_realtime_gains() -> None:
    lockstep, _ = load_settings("eight")
    realtime = _realtime_gains()
    assert lockstep.gains == ControllerGains()
    assert (list(realtime.outer_gain), realtime.kp, realtime.kd) == (
        SPECS["controller.realtime.outer_gain"].default, SPECS["controller.realtime.kp"].default,
        SPECS["controller.realtime.kd"].default)
    assert realtime != lockstep.gains


@pytest.mark.parametrize(("scenario", "duration"), [("circle", 188.5), ("eight", 125.7)])
def test_undisturbed_targets_whole_run_and_settled(scenario: str, duration: float) -> None:
    """The full run (the whole-run MSE divides by all of its samples): about 3 s here."""
    for m in _metrics(scenario, duration):
        assert max(m.mse_x, m.mse_y) <= UNDISTURBED_TARGET
        assert max(m.mse_x_settled, m.mse_y_settled) <= UNDISTURBED_TARGET
        # The start from rest is what the whole-run figure holds; it is still there.
        assert m.mse_x + m.mse_y > m.mse_x_settled + m.mse_y_settled


@pytest.fixture(scope="module", params=[("circle_disturbed", 188.5), ("eight_disturbed", 125.7)],
                ids=["circle_disturbed", "eight_disturbed"])
def disturbed(request: pytest.FixtureRequest) -> tuple[str, list[RobotMetrics],
                                                       list[RobotMetrics]]:
    """A whole disturbed run and the same run with the noise off (friction only)."""
    scenario, duration = request.param
    settings, _ = load_settings(scenario, overrides={"scenario.duration": duration})
    quiet, _ = load_settings(scenario, overrides={"scenario.duration": duration, **NO_NOISE})
    return scenario, team_metrics(settings), team_metrics(quiet)


def test_disturbed_targets_whole_run_and_settled(disturbed) -> None:
    _, metrics, _ = disturbed
    for m in metrics:
        assert max(m.mse_x, m.mse_y) <= DISTURBED_TARGET
        assert max(m.mse_x_settled, m.mse_y_settled) <= DISTURBED_TARGET


def test_disturbed_runs_are_smooth(disturbed) -> None:
    """The noise reaches neither the torques nor the turn rate: every robot after the first
    second (before the pose estimator: 0.63-0.70 N m, 0.36-0.39 rad/s)."""
    scenario, metrics, quiet = disturbed
    for m, q in zip(metrics, quiet, strict=True):
        assert m.torque_change_rms <= SMOOTH_TARGET
        assert m.yaw_rate_error_std <= SMOOTH_TARGET
        assert m.torque_rms <= 1.2 * q.torque_rms
        if scenario.startswith("circle"):
            assert m.min_wheel_speed > 0.0  # no wheel runs backwards (true wheel speeds)


def test_the_raw_pose_shakes_the_robots() -> None:
    """The check above can fail: without the estimator the same gains shake the robots."""
    for m in _metrics("circle_disturbed", 10.0, estimator=False):
        assert m.torque_change_rms > 10 * SMOOTH_TARGET
        assert m.yaw_rate_error_std > 5 * SMOOTH_TARGET


@pytest.mark.parametrize("model_scale", [0.8, 1.2])
def test_realtime_set_stable_with_one_period_delay_and_model_error(model_scale: float) -> None:
    """The real-time set on the figure-eight (turning, so both wheel modes are excited) with
    every torque one period late and the controller's mass and inertia off by -20 % or +20 %:
    still converges."""
    settings, _ = load_settings("eight", overrides={"scenario.duration": 10.0})
    trace = closed_loop(settings, gains=_realtime_gains(), delay=True, model_scale=model_scale)
    err = trace.error
    assert err.shape[1] == 1001 and all(math.isfinite(v) for v in err.ravel())
    assert err.max() < 0.02  # m: the start-from-rest transient, nothing more
    assert err[:, -100:].max() < 1e-5  # m, over the last second


def test_lockstep_set_has_no_delay_margin() -> None:
    """Why real time has its own set: the lockstep set diverges with a one-period delay."""
    settings, _ = load_settings("eight", overrides={"scenario.duration": 10.0})
    err = closed_loop(settings, delay=True).error
    assert not (err[:, -1].max() < 1e-3)  # diverged (or NaN)


def test_one_period_delay_bound_on_the_first_sample() -> None:
    """With a one-period delay nothing moves the robot over [0, D], so the first sampled error
    is the slot's own displacement, about v0 D = 5 mm on the eight: the bound of docs/tuning.md
    (whole-run MSE >= (v0 D)^2 / K = 2.0e-9 m^2 for robot1 on the eight)."""
    settings, _ = load_settings("eight", overrides={"scenario.duration": 0.05})
    err = closed_loop(settings, delay=True).error
    slot = settings.virtual_structure()
    refs0 = slot.step([(0.0, 0.0)] * 3)[1]
    refs1 = slot.step([(0.0, 0.0)] * 3)[1]
    shift = math.hypot(refs1[0].x - refs0[0].x, refs1[0].y - refs0[0].y)
    assert shift == pytest.approx(0.005, rel=1e-3)
    assert err[0, 1] == pytest.approx(shift, rel=1e-12)
    assert err[0, 1] ** 2 / 12571 > UNDISTURBED_TARGET


def test_settled_fields_are_the_tail_means() -> None:
    import numpy as np

    t = np.arange(0.0, 10.0, 0.5)
    ex = np.where(t < SETTLED_AFTER, 1.0, 0.1)
    z = np.zeros_like(t)
    m = robot_metrics(t + 3.0, z, z, z, ex, 2.0 * ex, z)  # counted from the first sample
    assert m.mse_x == pytest.approx(np.mean(ex**2))  # whole run: unchanged definition
    assert m.mse_x_settled == pytest.approx(0.01)
    assert m.mse_y_settled == pytest.approx(0.04)
    short = robot_metrics(t[:4], z[:4], z[:4], z[:4], ex[:4], z[:4], z[:4])
    assert math.isnan(short.mse_x_settled) and math.isnan(short.mse_y_settled)


@pytest.mark.parametrize("model_scale", [0.8, 1.25])
def test_default_gains_tolerate_model_error_without_delay(model_scale: float) -> None:
    """The lockstep set with the controller's mass and inertia off by -20 % or +25 %."""
    settings, _ = load_settings("eight", overrides={"scenario.duration": 10.0})
    err = closed_loop(settings, model_scale=model_scale).error
    assert all(math.isfinite(v) for v in err.ravel())
    assert err[:, -100:].max() < 1e-6  # m, over the last second


@pytest.mark.parametrize("scenario", ["eight_disturbed", "circle_push_sbc"])
def test_closed_loop_equals_simulate(scenario: str, tmp_path) -> None:
    """The study's and the sweep's runs are simulate's (and so the graph's), leader-follower
    mode included: the same per-robot metrics to the last bit."""
    from ddmr_formation_ros.analysis import metrics_from_bag
    from ddmr_formation_ros.jobs.simulate import simulate

    settings, _ = load_settings(scenario, overrides={"scenario.duration": 3.0})
    ours = team_metrics(settings)
    theirs = metrics_from_bag(simulate(settings, tmp_path / "bag", show_progress=False))
    for m, name in zip(ours, settings.robots, strict=True):
        other = theirs.robots[name]
        assert (m.mse_x, m.mse_y, m.max_abs_error, m.torque_rms) == (
            other.mse_x, other.mse_y, other.max_abs_error, other.torque_rms), name
