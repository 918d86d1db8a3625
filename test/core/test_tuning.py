"""The default gains meet the project's targets and keep their stability margins.

Targets (README, "Controller tuning"): with the default (lockstep) gains, every robot and axis
at most 4.5e-10 m^2 undisturbed and 1e-6 m^2 disturbed, over the whole run from rest and after
settling (samples from SETTLED_AFTER = 5 s on). Whole-run figures come from full-length runs
except where a 20 s run's figure is an upper bound of the full run's (the error after 20 s is
negligible and the shorter run divides the same transient by fewer samples).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ddmr_formation_ros.core.control import ControllerGains, CtcController
from ddmr_formation_ros.core.metrics import SETTLED_AFTER, RobotMetrics, robot_metrics
from ddmr_formation_ros.settings import SPECS, load_settings

UNDISTURBED_TARGET = 4.5e-10  # m^2
DISTURBED_TARGET = 1e-6  # m^2


ROBUST_GAINS = {"controller.outer_gain": [20.0, 20.0], "controller.kp": 600.0,
                "controller.kd": 37.5}
"""The delay-tolerant gain set of the README ("Controller tuning")."""


def _run(
    scenario: str, duration: float, delay: int = 0, model_scale: float = 1.0,
    gains: dict | None = None,
) -> tuple[list[RobotMetrics], np.ndarray]:
    """Run a scenario (default gains unless ``gains`` overrides them); returns each robot's
    metrics and the error |e| (m), shape (robots, samples).

    ``delay = 1`` applies every torque one period late (the previous step's command, zero
    torque over the first period): a sustained one-period delay. ``model_scale`` multiplies
    the body mass and inertia the controller believes in (the plant keeps the true ones).
    """
    settings, _ = load_settings(
        scenario, overrides={"scenario.duration": duration, **(gains or {})}
    )
    period = settings.scenario.control_period
    model = dataclasses.replace(
        settings.robot,
        body_mass=settings.robot.body_mass * model_scale,
        body_inertia=settings.robot.body_inertia * model_scale,
    )
    units = [settings.robot_unit(r) for r in settings.robots]
    planner = settings.virtual_structure()
    controllers = [CtcController(model, settings.gains, period) for _ in settings.robots]
    n, k_end = len(units), settings.scenario.steps
    cols = {key: np.zeros((n, k_end + 1)) for key in ("x", "y", "yaw", "xd", "yd", "thd")}
    held = [(0.0, 0.0)] * n
    for k in range(k_end + 1):
        samples = [u.sample() for u in units]
        _, refs = planner.step([(s.ground_truth.x, s.ground_truth.y) for s in samples])
        cmds = [
            c.compute(ref, s.odom, s.wheels)
            for c, ref, s in zip(controllers, refs, samples, strict=True)
        ]
        for i, (s, ref) in enumerate(zip(samples, refs, strict=True)):
            gt = s.ground_truth
            for key, value in (("x", gt.x), ("y", gt.y), ("yaw", gt.yaw),
                               ("xd", ref.x), ("yd", ref.y), ("thd", ref.theta)):
                cols[key][i, k] = value
        if not all(math.isfinite(v) for c in cmds for v in (c.tau_r, c.tau_l)):
            break
        now = [(c.tau_r, c.tau_l) for c in cmds]
        if k < k_end:
            for u, tau in zip(units, held if delay else now, strict=True):
                u.apply(tau[0], tau[1], k * period, period)
        held = now
    t = np.arange(k_end + 1) * period
    metrics = [
        robot_metrics(t, *(cols[key][i] for key in ("x", "y", "yaw", "xd", "yd", "thd")))
        for i in range(n)
    ]
    err = np.hypot(cols["xd"] - cols["x"], cols["yd"] - cols["y"])
    return metrics, err


def test_defaults_agree_between_schema_and_dataclass() -> None:
    gains = ControllerGains()
    assert SPECS["controller.outer_gain"].default == list(gains.outer_gain) == [30.0, 30.0]
    assert SPECS["controller.kp"].default == gains.kp == 2500.0
    assert SPECS["controller.kd"].default == gains.kd == 120.0
    assert SPECS["controller.control_point"].default == gains.control_point == 0.05
    # real time has its own (delay-tolerant) set, the one ROBUST_GAINS names
    assert [SPECS[k.replace("controller.", "controller.realtime.")].default
            for k in ROBUST_GAINS] == list(ROBUST_GAINS.values())


def test_realtime_mode_uses_the_realtime_gains() -> None:
    lockstep, _ = load_settings("eight")
    realtime, _ = load_settings("eight", overrides={"scenario.time_mode": "realtime"})
    assert lockstep.gains == ControllerGains()
    assert (realtime.gains.outer_gain, realtime.gains.kp, realtime.gains.kd) == (
        (20.0, 20.0), 600.0, 37.5)


@pytest.mark.parametrize(("scenario", "duration"), [("circle", 188.5), ("eight", 125.7)])
def test_undisturbed_targets_whole_run_and_settled(scenario: str, duration: float) -> None:
    """The full run (the whole-run MSE divides by all of its samples): about 3 s here."""
    metrics, _ = _run(scenario, duration)
    for m in metrics:
        assert max(m.mse_x, m.mse_y) <= UNDISTURBED_TARGET
        assert max(m.mse_x_settled, m.mse_y_settled) <= UNDISTURBED_TARGET
        # The start from rest is what the whole-run figure holds; it is still there.
        assert m.mse_x + m.mse_y > m.mse_x_settled + m.mse_y_settled


@pytest.mark.parametrize("scenario", ["circle_disturbed", "eight_disturbed"])
def test_disturbed_targets_whole_run_and_settled(scenario: str) -> None:
    # The eight's friction transient is too large for a 20 s window's whole-run figure to
    # bound the full run's: run it whole (125.7 s, about 2.5 s here).
    metrics, _ = _run(scenario, 125.7 if scenario == "eight_disturbed" else 20.0)
    for m in metrics:
        assert max(m.mse_x, m.mse_y) <= DISTURBED_TARGET
        assert max(m.mse_x_settled, m.mse_y_settled) <= DISTURBED_TARGET


@pytest.mark.parametrize("model_scale", [0.8, 1.2])
def test_stable_with_one_period_delay_and_model_error(model_scale: float) -> None:
    """The robust gain set on the figure-eight (turning, so both wheel modes are excited) with
    every torque one period late and the controller's mass and inertia off by -20 % or +20 %:
    still converges (the defaults K = 10, kp = 900, kd = 60 diverge here within 3 s at +10 %)."""
    _, err = _run("eight", 10.0, delay=1, model_scale=model_scale, gains=ROBUST_GAINS)
    assert np.all(np.isfinite(err))
    assert err.max() < 0.02  # m: the start-from-rest transient, nothing more
    assert err[:, -100:].max() < 1e-5  # m, over the last second


def test_one_period_delay_bound_on_the_first_sample() -> None:
    """With a one-period delay nothing moves the robot over [0, D], so the first sampled error
    is the slot's own displacement, about v0 D = 5 mm on the eight: the bound of the README
    (whole-run MSE >= (v0 D)^2 / K = 2.0e-9 m^2 for robot1 on the eight)."""
    _, err = _run("eight", 0.05, delay=1)
    settings, _ = load_settings("eight")
    slot = settings.virtual_structure()
    refs0 = slot.step([(0.0, 0.0)] * 3)[1]
    refs1 = slot.step([(0.0, 0.0)] * 3)[1]
    shift = math.hypot(refs1[0].x - refs0[0].x, refs1[0].y - refs0[0].y)
    assert shift == pytest.approx(0.005, rel=1e-3)
    assert err[0, 1] == pytest.approx(shift, rel=1e-12)
    assert err[0, 1] ** 2 / 12571 > UNDISTURBED_TARGET


def test_settled_fields_are_the_tail_means() -> None:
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
    _, err = _run("eight", 10.0, model_scale=model_scale)
    assert np.all(np.isfinite(err))
    assert err[:, -100:].max() < 1e-6  # m, over the last second
