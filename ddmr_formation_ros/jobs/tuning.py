"""The controller tuning study: the offline core over a grid of gains, scored on two goals.

For every gain set (K, kp, kd) of the grid it measures, with the same core that ``simulate``
and the graph run:

* ``undisturbed``: the worst whole-run MSE (m^2) over robots and axes of the circle and the
  eight, robots starting at rest (20 s runs scaled to the full runs' sample counts: the error
  after 20 s is below 1e-15 m, so the sum of squares is the full run's);
* ``delay_stable``: whether the team still converges with every torque one period late and
  the controller's mass and inertia off by -20 % and +20 % (the eight, 10 s; settled MSE
  below 1e-8 m^2), i.e. whether the set is fit for real time;
* on eight_disturbed (30 s, friction and noise), with and without the pose estimator: the worst
  whole-run MSE, the worst RMS step-to-step torque change (N m) and the worst yaw-rate error
  std (rad/s) over the robots (core.metrics.effort_figures, after the first second).

``ddmr-formation tune --out DIR`` writes DIR/tuning.csv (a row per gain set) and
DIR/tuning.png (disturbed MSE against torque-change RMS, the trade-off, with the delay-stable
sets marked); docs/tuning.md is made from them.

What a sweep covers: the eight_disturbed columns are figures of ``ddmr-formation sweep``
(:mod:`ddmr_formation_ros.jobs.sweep`, which runs :func:`closed_loop` per seed and grid point), so
``sweep --scenario eight_disturbed --duration 30 --grid controller.outer_gain=K1,K2 --grid
controller.kp=... --grid controller.kd=... --grid estimator.type=ekf,none --seeds N`` gives
them per robot over N seeds (a scalar outer gain K is broadcast to [K, K]; seed 1 is this
study's run: the worst over robots of mse_x and mse_y, torque_change_rms and
yaw_rate_error_std are mse_ekf, torque_change_ekf, yaw_rate_std_ekf, bit for bit, and the
``_raw`` columns with estimator.type none). ``undisturbed`` and ``delay_stable`` are not:
they need a one-period delay, a model error and the undisturbed sample scaling, which the
sweep's runs do not take, so this study keeps its own loop.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from ..core.control import ControllerGains
from ..core.metrics import RobotMetrics, robot_metrics
from ..core.robot import wheel_speeds
from ..core.stepper import RobotUnit, TeamStepper
from ..messages import WireError, WireLink
from ..progress import Progress
from ..settings import Settings, load_settings

FULL_SAMPLES = {"circle": 18851, "eight": 12571}
"""Samples of the full circle (188.5 s) and eight (125.7 s) at 0.01 s."""

GRID = {
    "K": (15.0, 20.0, 25.0, 30.0, 40.0),
    "kp": (400.0, 600.0, 900.0, 1600.0, 2500.0),
    "kd": (30.0, 40.0, 60.0, 80.0, 120.0),
}
"""The gains searched by default: outer gain K (1/s), kp (1/s^2), kd (1/s)."""


class _LateUnit(RobotUnit):
    """A robot whose torques act one control period late (zero over the first period)."""

    def __init__(self, unit: RobotUnit) -> None:
        super().__init__(unit.plant, unit.noise)
        self._held = (0.0, 0.0)

    def apply(self, tau_r: float, tau_l: float, t: float, dt: float) -> None:
        held, self._held = self._held, (tau_r, tau_l)
        super().apply(held[0], held[1], t, dt)


TRACE_COLUMNS = ("x", "y", "yaw", "xd", "yd", "thetad", "yaw_rate", "yaw_rate_d", "tau_r",
                 "tau_l", "speed_r", "speed_l", "eta_d_r", "eta_d_l")
"""Columns of a :class:`TeamTrace`: true pose (m, m, rad), slot pose, true and slot yaw rate
(rad/s), commanded torques (N m), true wheel speeds and the controller's reference (rad/s)."""


@dataclasses.dataclass(frozen=True)
class TeamTrace:
    """Every robot's closed-loop samples: ``data[i, k, j]`` is robot i's column j (see
    TRACE_COLUMNS) at t[k] (s); shape (robots, K, 14)."""

    t: np.ndarray
    data: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """One column for every robot, shape (robots, K)."""
        return self.data[:, :, TRACE_COLUMNS.index(name)]

    @property
    def error(self) -> np.ndarray:
        """|p_d - p| of every robot at every sample (m), shape (robots, K)."""
        return np.hypot(self.column("xd") - self.column("x"), self.column("yd") - self.column("y"))

    def metrics(self) -> list[RobotMetrics]:
        """Every robot's metrics, effort figures included (core.metrics.robot_metrics)."""
        out = []
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged run: inf and NaN
            for d in self.data:
                out.append(robot_metrics(
                    self.t, *(d[:, j] for j in range(6)),
                    torque=d[:, 8:10], yaw_rate=d[:, 6], yaw_rate_d=d[:, 7],
                    wheel_speed=d[:, 10:12], speed_ref=d[:, 12:14],
                ))
        return out


def closed_loop(
    settings: Settings, gains: ControllerGains | None = None, delay: bool = False,
    model_scale: float = 1.0, estimator: bool = True,
) -> TeamTrace:
    """Run the scenario of ``settings`` on the core (the TeamStepper ``simulate`` runs).

    gains: instead of the scenario's; delay: every torque one period late; model_scale: the
    body mass and inertia the controllers believe in, times this (the plants keep the true
    ones); estimator: False to control on the measured pose even when the scenario is noisy.
    A run that diverges stops after its first non-finite torque, or before its first state
    that is not finite (which no message can carry).
    """
    period = settings.scenario.control_period
    model = dataclasses.replace(
        settings.robot, body_mass=settings.robot.body_mass * model_scale,
        body_inertia=settings.robot.body_inertia * model_scale,
    )
    units = [settings.robot_unit(r) for r in settings.robots]
    if delay:
        units = [_LateUnit(u) for u in units]
    team = dataclasses.replace(settings, gains=gains or settings.gains,
                               estimator=settings.estimator if estimator else None)
    controllers = [team.controller(r, model) for r in settings.robots]
    # The message round trip of simulate and the graph, so a run here equals theirs.
    stepper = TeamStepper(units, settings.virtual_structure(), controllers, period,
                          settings.scenario.steps, WireLink())
    rows = []
    while stepper.k <= stepper.steps:
        try:
            step = stepper.step()
        except WireError:  # a diverged state no message can carry: the run ends here
            break
        row = []
        for s, ref, cmd in zip(step.robots, step.references, step.commands, strict=True):
            gt = s.ground_truth
            row.append((gt.x, gt.y, gt.yaw, ref.x, ref.y, ref.theta, gt.omega, ref.omega,
                        cmd.tau_r, cmd.tau_l, *wheel_speeds(settings.robot, gt.v, gt.omega),
                        cmd.eta_d_r, cmd.eta_d_l))
        rows.append(row)
        if not all(math.isfinite(c.tau_r) and math.isfinite(c.tau_l) for c in step.commands):
            break
    data = np.array(rows, dtype=float).reshape(len(rows), len(units), len(TRACE_COLUMNS))
    return TeamTrace(np.arange(len(rows)) * period, data.transpose(1, 0, 2).copy())


def team_metrics(settings: Settings, **options: object) -> list[RobotMetrics]:
    """:func:`closed_loop` (same options) then every robot's metrics."""
    return closed_loop(settings, **options).metrics()  # type: ignore[arg-type]


def _worst(metrics: Iterable[RobotMetrics], *fields: str) -> float:
    """The largest of these fields over the robots; NaN (a diverged run) counts as inf."""
    values = [getattr(m, f) for m in metrics for f in fields]
    return max((v if math.isfinite(v) else math.inf) for v in values)


def evaluate(gains: ControllerGains) -> dict[str, float | bool]:
    """One gain set's row of the study (see the module docstring for each column)."""
    row: dict[str, float | bool] = {"K": gains.outer_gain[0], "kp": gains.kp, "kd": gains.kd}
    worst = 0.0
    for name, samples in FULL_SAMPLES.items():
        settings, _ = load_settings(name, overrides={"scenario.duration": 20.0})
        ms = team_metrics(settings, gains=gains)
        worst = max(worst, _worst(ms, "mse_x", "mse_y") * ms[0].samples / samples)
    row["undisturbed"] = worst
    eight, _ = load_settings("eight", overrides={"scenario.duration": 10.0})
    row["delay_stable"] = all(
        _worst(team_metrics(eight, gains=gains, delay=True, model_scale=scale),
               "mse_x_settled", "mse_y_settled") < 1e-8
        for scale in (0.8, 1.2)
    )
    noisy, _ = load_settings("eight_disturbed", overrides={"scenario.duration": 30.0})
    for label, est in (("ekf", True), ("raw", False)):
        ms = team_metrics(noisy, gains=gains, estimator=est)
        row[f"mse_{label}"] = _worst(ms, "mse_x", "mse_y")
        row[f"torque_change_{label}"] = _worst(ms, "torque_change_rms")
        row[f"yaw_rate_std_{label}"] = _worst(ms, "yaw_rate_error_std")
    return row


def study(grid: dict[str, Sequence[float]] = GRID, show_progress: bool = True
          ) -> list[dict[str, float | bool]]:
    """Every combination of ``grid`` (keys K, kp, kd) through :func:`evaluate`."""
    combos = list(itertools.product(grid["K"], grid["kp"], grid["kd"]))
    progress = Progress("tune", float(len(combos)), enabled=show_progress)
    rows = []
    try:
        for i, (k, kp, kd) in enumerate(combos):
            rows.append(evaluate(ControllerGains(outer_gain=(k, k), kp=kp, kd=kd)))
            progress.update(float(i + 1))
    finally:
        progress.done()
    return rows


def read_csv(path: Path) -> list[dict[str, float | bool]]:
    """Rows written by :func:`write_csv` (floats, and delay_stable as a bool)."""
    with path.open(newline="") as f:
        return [{k: (v == "True") if k == "delay_stable" else float(v) for k, v in row.items()}
                for row in csv.DictReader(f)]


def write_csv(rows: Sequence[dict[str, float | bool]], path: Path) -> None:
    """The study's rows as CSV (floats in full precision)."""
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot_tradeoff(rows: Sequence[dict[str, float | bool]], path: Path,
                  chosen: Sequence[tuple[str, ControllerGains]] = ()) -> None:
    """Disturbed whole-run MSE against torque-change RMS, one point per gain set and estimator
    setting; delay-stable sets filled, the ``chosen`` ones (label, gains) annotated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=150)
    for label, marker, colour in (("raw", "s", "tab:red"), ("ekf", "o", "tab:blue")):
        for stable in (True, False):
            pts = [r for r in rows if bool(r["delay_stable"]) == stable
                   and math.isfinite(float(r[f"mse_{label}"]))]
            if not pts:
                continue
            ax.scatter([float(r[f"torque_change_{label}"]) for r in pts],
                       [float(r[f"mse_{label}"]) for r in pts], s=18, marker=marker,
                       facecolors=colour if stable else "none", edgecolors=colour, linewidths=0.8,
                       label=(f"{'pose EKF' if label == 'ekf' else 'raw pose'}, "
                              f"{'delay-stable' if stable else 'no delay margin'}"))
    for name, g in chosen:
        for r in rows:
            if (r["K"], r["kp"], r["kd"]) == (g.outer_gain[0], g.kp, g.kd):
                x, y = float(r["torque_change_ekf"]), float(r["mse_ekf"])
                ax.annotate(f"{name}\nK={g.outer_gain[0]:g}, kp={g.kp:g}, kd={g.kd:g}", (x, y),
                            xytext=(12, -18), textcoords="offset points", fontsize=7,
                            bbox={"boxstyle": "round", "fc": "white", "ec": "0.6", "lw": 0.5},
                            arrowprops={"arrowstyle": "-", "lw": 0.6})
    ax.axvline(0.05, color="0.4", lw=0.8, ls="--")
    ax.axhline(1e-6, color="0.4", lw=0.8, ls=":")
    ax.text(0.052, 0.02, "torque-change target", transform=ax.get_xaxis_transform(),
            fontsize=7, color="0.3")
    ax.text(0.99, 1.1e-6, "MSE target", transform=ax.get_yaxis_transform(), ha="right",
            fontsize=7, color="0.3")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("worst RMS step-to-step torque change (N m)")
    ax.set_ylabel("worst whole-run MSE, e_x or e_y (m²)")
    ax.set_title("eight_disturbed, 30 s: tracking against smoothness", fontsize=10)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
              frameon=False)
    ax.grid(True, which="major", lw=0.4, alpha=0.5)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(out: Path, grid: dict[str, Sequence[float]] = GRID, show_progress: bool = True) -> int:
    """Run the study over ``grid`` and write out/tuning.csv, out/tuning.png. Exit status 0."""
    out.mkdir(parents=True, exist_ok=True)
    rows = study(grid, show_progress)
    write_csv(rows, out / "tuning.csv")
    lockstep, _ = load_settings("eight")
    realtime, _ = load_settings("eight", overrides={"scenario.time_mode": "realtime"})
    plot_tradeoff(rows, out / "tuning.png",
                  [("lockstep set", lockstep.gains), ("real-time set", realtime.gains)])
    return 0
