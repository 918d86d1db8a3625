"""Figures of a recorded run (``ddmr-formation plot``): PNG files as in the paper's figures.

From any bag of the contract (lockstep or real time, any number of robots: a robot is any
namespace with ``/<robot>/ground_truth`` and ``/<robot>/reference``) :func:`plot_bag` writes

* ``paths.png``: the robots' paths (solid) and their slots' reference paths (dashed), equal
  axes, the formation polygon (actual positions joined, closed; solid) and the desired polygon
  (slots joined; dashed) at ``POLYGON_COUNT`` instants, start markers (m);
* ``tracking_errors.png``: per robot e_x = x_d - x, e_y = y_d - y (m) of the axle midpoint A
  against its slot, from ground truth, and the heading error wrap(theta_d - theta) (rad),
  against time (s): left column the start transient, right column the rest of the run, each
  on its own linear scale (the settled errors are orders of magnitude below the transient;
  :func:`split_run` finds the split). On the right every sample is drawn thin and a 1 s moving
  mean thick, so measurement noise does not hide a bias; the same layout serves torques.png,
  the wheel-speed differences and the edge-length errors;
* ``wheel_speeds.png``: per robot the measured wheel speeds [right, left] (joint_states, rad/s)
  against the controller's own wheel-speed reference eta_d (wheel_torque_cmd velocity), the
  speed reference the torques track (the paper's speed-reference figure). A bag whose commands
  carry no eta_d (older controllers) shows instead the *slot's ideal wheel speeds* eta_slot =
  [(v + b w)/r, (v - b w)/r], with v the slot's speed along its heading and w its heading rate
  (from the reference): what eta_d becomes when the robot sits on its slot. Right column:
  measured minus the reference after the start transient;
* ``torques.png``: commanded wheel torques [right, left] (wheel_torque_cmd, N m) per robot:
  the start transient and the rest of the run;
* ``formation.png``: every inter-robot distance (m) against its desired length (the distance
  between the two slots at the same instant), and the edge-length error actual - desired (m).

Times are seconds since the first sample of the bag (sim time in lockstep bags). The wheel
radius r and half axle b needed for eta_slot are taken, in this order, from the caller, from
the bag's ``custom_data`` (``robot.wheel_radius``, ``robot.half_axle``), or fitted by least
squares to the bag itself (ground-truth twist v = r (phidot_r + phidot_l) / 2,
omega = r (phidot_r - phidot_l) / (2 b) against the measured wheel speeds); the figure says
which. The scenario name in the titles comes from ``custom_data`` (``scenario.name`` or
``scenario``) if present, else from the bag's directory name.

Only the five file names above are written in the output directory (other files there are left
alone); each is written to a temporary name and then renamed, so a figure is never half-written.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from . import wire
from .bag.errors import BagError
from .bag.metadata import METADATA_FILE
from .bag.reader import RobotRun, open_bag, read_run
from .core.metrics import wrap_angle
from .progress import StageProgress
from .provenance import read_custom_data

__all__ = [
    "FIGURES",
    "PlotData",
    "PlotError",
    "RobotSeries",
    "Split",
    "load_plot_data",
    "plot_bag",
    "split_run",
    "write_figures",
]

FloatArray = NDArray[np.float64]

FIGURES: tuple[str, ...] = (
    "paths.png",
    "tracking_errors.png",
    "wheel_speeds.png",
    "torques.png",
    "formation.png",
)
"""The file names written (and the only ones ever overwritten) in the output directory."""

FIGSIZE = (10.0, 6.0)
"""Base figure size (in); figures with one row per robot grow taller with the robot count."""
DPI = 120
POLYGON_COUNT = 8
"""Instants at which paths.png draws the formation polygon (evenly spaced over the run)."""
TRANSIENT_VISIBLE = 0.05
"""The start transient is over on a linear scale once the largest |e| stays below this
fraction of its peak."""
MEAN_WINDOW = 1.0
"""Window of the moving mean drawn over the samples after the transient (s), at most 5 % of
the run."""
TRANSIENT_FACTOR = 3.0
"""The run has settled once the largest |e| stays below this many times its late level."""

DEFAULT_WHEEL_RADIUS = 0.025
"""r (m) assumed when neither the caller, the bag's custom_data nor a fit gives one."""
DEFAULT_HALF_AXLE = 0.1
"""b (m) assumed likewise."""


class PlotError(ValueError):
    """Bad input to the plots (e.g. the output path is a file): one line."""


# ------------------------------------------------------------------------------------ data


@dataclass(frozen=True)
class RobotSeries:
    """One robot's arrays for the figures, one row per sample; SI units, frame world.

    Attributes:
        name: robot name, e.g. ``robot1``.
        t: time since the bag's first sample (s).
        x, y, yaw: actual pose of A from ground truth (m, m, rad).
        xd, yd, thetad: the slot's desired pose (m, m, rad).
        torque: commanded torques [right, left] (N m), shape (N, 2); None if not recorded.
        wheel_speed: measured wheel speeds [right, left] (rad/s), shape (N, 2); None if absent.
        speed_ref: the controller's wheel-speed reference eta_d [right, left] (rad/s), shape
            (N, 2), NaN where a command carries none; None without wheel_torque_cmd.
        slot_speed: the slot's speed along its heading v (m/s) and heading rate w (rad/s),
            shape (N, 2), from the reference (NaN where no reference decodes).
        twist: ground-truth body twist [v (m/s), omega (rad/s)], shape (N, 2) (NaN if missing).
    """

    name: str
    t: FloatArray
    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    xd: FloatArray
    yd: FloatArray
    thetad: FloatArray
    torque: FloatArray | None
    wheel_speed: FloatArray | None
    speed_ref: FloatArray | None
    slot_speed: FloatArray
    twist: FloatArray

    @property
    def has_speed_ref(self) -> bool:
        """Whether the commands carry the controller's eta_d (at some sample)."""
        return self.speed_ref is not None and bool(np.isfinite(self.speed_ref).any())

    @property
    def ex(self) -> FloatArray:
        """e_x = x_d - x (m)."""
        return self.xd - self.x

    @property
    def ey(self) -> FloatArray:
        """e_y = y_d - y (m)."""
        return self.yd - self.y

    @property
    def eheading(self) -> FloatArray:
        """Heading error wrap(theta_d - theta) (rad)."""
        return wrap_angle(self.thetad - self.yaw)


@dataclass(frozen=True)
class PlotData:
    """Everything the figures show.

    Attributes:
        path: the bag.
        scenario: scenario name for the titles.
        t0_ns: stamp (ns) of the first sample; every ``t`` counts from it.
        robots: per robot, in the bag's (sorted) order.
        wheel_radius, half_axle: r and b (m) used for the slot's ideal wheel speeds (shown only
            for robots whose commands carry no eta_d).
        geometry_source: where r and b come from (said in wheel_speeds.png when used).
    """

    path: Path
    scenario: str
    t0_ns: int
    robots: list[RobotSeries]
    wheel_radius: float
    half_axle: float
    geometry_source: str

    @property
    def duration(self) -> float:
        """Time from the first to the last sample of any robot (s)."""
        return max(float(r.t[-1]) for r in self.robots)


def _scenario_name(path: Path, custom: dict[str, str]) -> str:
    """Scenario from custom_data (scenario.name, scenario, scenario_name), else a path name."""
    for key in ("scenario.name", "scenario", "scenario_name"):
        if custom.get(key, "").strip():
            return custom[key].strip()
    if path.is_dir():
        return path.resolve().name
    if (path.parent / METADATA_FILE).is_file():
        return path.parent.resolve().name
    return path.stem


def _custom_float(custom: dict[str, str], key: str) -> float | None:
    """A positive finite float from custom_data, else None."""
    try:
        value = float(custom[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) and value > 0 else None


def _read_extra(path: Path, names: Sequence[str]) -> tuple[
    dict[str, dict[int, tuple[float, float, float, float, float]]],
    dict[str, dict[int, tuple[float, float]]],
]:
    """What read_run does not give: per robot the reference's velocity and the true twist.

    Returns:
        (references, twists): robot -> stamp (ns) -> (x, y, vx, vy, omega) of the slot
        (m, m, m/s, m/s, rad/s), and robot -> stamp -> (v, omega) of ground truth
        (m/s, rad/s). Messages that do not decode are left out.
    """
    refs: dict[str, dict[int, tuple[float, float, float, float, float]]] = {n: {} for n in names}
    twists: dict[str, dict[int, tuple[float, float]]] = {n: {} for n in names}
    handlers: dict[str, tuple[str, bool]] = {}
    for name in names:
        handlers[f"/{name}/reference"] = (name, True)
        handlers[f"/{name}/ground_truth"] = (name, False)
    with open_bag(path) as bag:
        for topic, _, _, raw in bag.raw_messages(handlers):
            name, is_ref = handlers[topic]
            try:
                if is_ref:
                    stamp, ref = wire.decode_reference(raw)
                    refs[name][stamp] = (ref.x, ref.y, ref.vx, ref.vy, ref.omega)
                else:
                    stamp, pose = wire.decode_odometry(raw)
                    twists[name][stamp] = (pose.v, pose.omega)
            except (wire.WireError, ValueError, IndexError):
                continue
    return refs, twists


def _slot_speed(
    stamps: NDArray[np.int64],
    thetad: FloatArray,
    refs: dict[int, tuple[float, float, float, float, float]],
) -> FloatArray:
    """(v, w) of the slot at ``stamps``: v = (vx, vy) . (cos theta_d, sin theta_d) (m/s),
    w = omega (rad/s); the reference with the same stamp, else the latest one before it."""
    out = np.full((stamps.size, 2), np.nan)
    if not refs:
        return out
    ref_stamps = np.array(sorted(refs), dtype=np.int64)
    table = np.array([refs[int(s)] for s in ref_stamps], dtype=float)
    idx = np.searchsorted(ref_stamps, stamps, side="right") - 1
    ok = idx >= 0
    rows = table[idx[ok]]
    th = thetad[ok]
    out[ok, 0] = rows[:, 2] * np.cos(th) + rows[:, 3] * np.sin(th)
    out[ok, 1] = rows[:, 4]
    return out


def _at(values: dict[int, tuple[float, float]], stamps: NDArray[np.int64]) -> FloatArray:
    """``values`` at exactly ``stamps`` as an (N, 2) array, NaN where missing."""
    nan = (math.nan, math.nan)
    return np.array([values.get(int(s), nan) for s in stamps], dtype=float).reshape(-1, 2)


def _fit_geometry(robots: Sequence[RobotSeries]) -> tuple[float | None, float | None]:
    """Least-squares r and b (m) from ground-truth twist against measured wheel speeds.

    v = r s with s = (phidot_r + phidot_l) / 2, omega = (r / b) d with d = (phidot_r -
    phidot_l) / 2, pooled over all robots. A value is None when the run does not excite it
    (robots at rest, or never turning, for b) or the fit is poor (residual over 2 %).
    """
    s_all, d_all, v_all, w_all = [], [], [], []
    for r in robots:
        if r.wheel_speed is None:
            continue
        ok = np.isfinite(r.wheel_speed).all(axis=1) & np.isfinite(r.twist).all(axis=1)
        s_all.append(0.5 * (r.wheel_speed[ok, 0] + r.wheel_speed[ok, 1]))
        d_all.append(0.5 * (r.wheel_speed[ok, 0] - r.wheel_speed[ok, 1]))
        v_all.append(r.twist[ok, 0])
        w_all.append(r.twist[ok, 1])
    if not s_all:
        return None, None
    s, d = np.concatenate(s_all), np.concatenate(d_all)
    v, w = np.concatenate(v_all), np.concatenate(w_all)

    def fit(x: FloatArray, y: FloatArray) -> float | None:
        sxx = float(np.dot(x, x))
        syy = float(np.dot(y, y))
        if sxx <= 0.0 or syy <= 1e-12 * max(x.size, 1):
            return None
        k = float(np.dot(x, y)) / sxx
        residual = float(np.sum((y - k * x) ** 2))
        return k if k > 0 and residual <= (0.02**2) * syy else None

    radius = fit(s, v)
    rate = fit(d, w)  # r / b
    half_axle = radius / rate if radius is not None and rate is not None else None
    return radius, half_axle


def _series(run: RobotRun, t0_ns: int, refs: dict, twists: dict) -> RobotSeries:
    t = (run.stamp_ns - t0_ns).astype(np.float64) * 1e-9
    return RobotSeries(
        name=run.name,
        t=t,
        x=run.x,
        y=run.y,
        yaw=run.yaw,
        xd=run.xd,
        yd=run.yd,
        thetad=run.thetad,
        torque=run.torque,
        wheel_speed=run.wheel_speed,
        speed_ref=run.speed_ref,
        slot_speed=_slot_speed(run.stamp_ns, run.thetad, refs),
        twist=_at(twists, run.stamp_ns),
    )


def _choose(given: float | None, from_bag: float | None, fitted: float | None,
            default: float) -> tuple[float, str]:
    """The first available of a length (m) and where it comes from."""
    if given is not None:
        return float(given), "given"
    if from_bag is not None:
        return from_bag, "from the bag's metadata"
    if fitted is not None:
        return fitted, "fitted to the bag's ground-truth twist and wheel speeds"
    return default, "assumed: the package default"


def load_plot_data(
    path: str | os.PathLike[str],
    wheel_radius: float | None = None,
    half_axle: float | None = None,
) -> PlotData:
    """Read what the figures need from the bag at ``path``.

    Args:
        path: bag directory or ``.mcap`` file.
        wheel_radius, half_axle: r and b (m) for the slot's ideal wheel speeds; None: from
            custom_data, else fitted to the bag, else the package defaults (0.025, 0.1).

    Raises:
        BagError: not a readable bag (one line), no robot in it, or no sample of any robot.
        PlotError: wheel_radius or half_axle not positive and finite.
    """
    for label, value in (("--wheel-radius", wheel_radius), ("--half-axle", half_axle)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise PlotError(f"{label} {value}: must be a positive length (m)")
    bag_path = Path(path)
    run = read_run(bag_path)
    if not run.robots:
        raise BagError(
            f"{bag_path}: no robot in this bag (no /<robot>/ground_truth with /<robot>/reference)"
        )
    runs = [r for r in run.robots.values() if r.t.size > 0]
    if not runs:
        raise BagError(f"{bag_path}: the robots' ground_truth and reference share no stamp")
    t0_ns = min(int(r.stamp_ns[0]) for r in runs)
    refs, twists = _read_extra(bag_path, [r.name for r in runs])
    robots = [_series(r, t0_ns, refs[r.name], twists[r.name]) for r in runs]

    custom = read_custom_data(bag_path)
    fitted_r, fitted_b = _fit_geometry(robots)
    r_value, r_source = _choose(wheel_radius, _custom_float(custom, "robot.wheel_radius"),
                                fitted_r, DEFAULT_WHEEL_RADIUS)
    b_value, b_source = _choose(half_axle, _custom_float(custom, "robot.half_axle"), fitted_b,
                                DEFAULT_HALF_AXLE)
    if r_source == b_source:
        geometry = f"r = {r_value:.4g} m, b = {b_value:.4g} m ({r_source})"
    else:
        geometry = f"r = {r_value:.4g} m ({r_source}), b = {b_value:.4g} m ({b_source})"
    return PlotData(
        path=bag_path,
        scenario=_scenario_name(bag_path, custom),
        t0_ns=t0_ns,
        robots=robots,
        wheel_radius=r_value,
        half_axle=b_value,
        geometry_source=geometry,
    )


# ------------------------------------------------------------------------------- analysis


@dataclass(frozen=True)
class Split:
    """How the time axis is split for the two-column figures (s).

    Attributes:
        transient: end of the start transient; the left column shows [0, transient], the
            right column [transient, end].
        settled: from this time on the errors sit at their late level; the right column's y
            scale is fitted to the data from here on (earlier values may be off scale).
    """

    transient: float
    settled: float


def split_run(data: PlotData) -> Split:
    """Where the start transient ends, from the largest position error |e| of any robot.

    settled: the first time after which |e| stays under TRANSIENT_FACTOR times its late level
    (95th percentile over the second half of the run); transient: 1.5 times the first time
    after which |e| stays under TRANSIENT_VISIBLE of its peak or under the settled band,
    whichever is higher (the transient is then over on a linear scale). Both are kept within
    [10 samples, 25 % of the run]; settled is not before transient.
    """
    duration = data.duration
    grid, values = _common_grid(data, lambda r: np.hypot(r.ex, r.ey))
    if duration <= 0 or grid.size < 3:
        return Split(duration, duration)
    envelope = np.nanmax(values, axis=0)
    envelope = np.where(np.isfinite(envelope), envelope, np.inf)

    def stays_below(level: float) -> float:
        above = np.nonzero(~(envelope < level))[0]
        return 0.0 if above.size == 0 else float(grid[min(above[-1] + 1, grid.size - 1)])

    finite = envelope[np.isfinite(envelope)]
    peak = float(finite.max()) if finite.size else 0.0
    late = envelope[(grid >= 0.5 * duration) & np.isfinite(envelope)]
    level = float(np.percentile(late, 95)) if late.size else peak
    low = float(grid[min(10, grid.size - 1)])
    high = 0.25 * duration
    visible = max(TRANSIENT_VISIBLE * peak, TRANSIENT_FACTOR * level)
    transient = min(max(1.5 * stays_below(visible), low), high)
    settled = min(max(stays_below(TRANSIENT_FACTOR * level), transient), high)
    return Split(transient, settled)


def _common_grid(
    data: PlotData, value: Callable[[RobotSeries], FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Per-robot ``value`` on the first robot's time grid within the common time span.

    Lockstep bags share their stamps, so nothing is interpolated there; real-time bags are
    interpolated linearly. Returns (t (s), values of shape (robots, samples)).
    """
    start = max(float(r.t[0]) for r in data.robots)
    end = min(float(r.t[-1]) for r in data.robots)
    first = data.robots[0]
    grid = first.t[(first.t >= start) & (first.t <= end)]
    rows = []
    for r in data.robots:
        v = value(r)
        if r.t.shape == first.t.shape and np.array_equal(r.t, first.t):
            rows.append(v[(first.t >= start) & (first.t <= end)])
            continue
        ok = np.isfinite(v)
        rows.append(np.interp(grid, r.t[ok], v[ok]) if ok.sum() >= 2 else np.full_like(grid,
                                                                                      np.nan))
    return grid, np.array(rows, dtype=float).reshape(len(rows), grid.size)


def polygon_order(data: PlotData) -> list[int]:
    """Robot indices in angular order about the slots' centroid at the first sample, so the
    polygon joining them is simple (not self-crossing) for convex shapes."""
    pts = np.array([[r.xd[0], r.yd[0]] for r in data.robots], dtype=float)
    if len(pts) < 3 or not np.isfinite(pts).all():
        return list(range(len(pts)))
    centre = pts.mean(axis=0)
    angles = np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])
    return [int(i) for i in np.argsort(angles)]


# -------------------------------------------------------------------------------- figures


def _new_figure(height: float | None = None) -> Figure:
    """A figure FIGSIZE wide (in) on the Agg canvas (no pyplot, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(FIGSIZE[0], height or FIGSIZE[1]), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _colors(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10"] if n <= 10 else colormaps["turbo"].resampled(n)
    return [cmap(i % cmap.N) for i in range(n)]


def _title(data: PlotData, what: str) -> str:
    return f"{data.scenario}: {what}"


def _sci(ax) -> None:
    """Scientific tick labels with a ×10^n offset, so tiny errors stay readable."""
    from matplotlib.ticker import ScalarFormatter

    fmt = ScalarFormatter(useMathText=True)
    fmt.set_powerlimits((-2, 3))
    ax.yaxis.set_major_formatter(fmt)


def _moving_mean(t: FloatArray, v: FloatArray, window: float) -> tuple[FloatArray, FloatArray]:
    """Centred moving mean of v over ``window`` seconds (samples assumed about evenly spaced);
    NaN samples are left out of the mean. Returns (t, mean), shorter by the window."""
    if t.size < 3 or window <= 0:
        return t, v
    dt = float(np.median(np.diff(t)))
    n = round(window / dt) if dt > 0 else 1
    if n < 3 or n >= t.size:
        return t, v
    ok = np.isfinite(v)
    sums = np.convolve(np.where(ok, v, 0.0), np.ones(n), mode="valid")
    counts = np.convolve(ok.astype(float), np.ones(n), mode="valid")
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / counts, np.nan)
    start = (n - 1) // 2
    return t[start:start + mean.size], mean


class _Zoom:
    """Two-column plotting: the start transient on the left, the rest of the run on the right,
    whose y scale is fitted to the settled part (t >= split.settled). On the right every sample
    is drawn thin and a centred moving mean over ``window`` s thick, so that noise does not hide
    a bias."""

    def __init__(self, split: Split, duration: float) -> None:
        self.split = split
        self.window = min(MEAN_WINDOW, 0.05 * duration)
        self.settled: dict[int, list[FloatArray]] = {}
        self.earlier: dict[int, list[FloatArray]] = {}
        self.axes: dict[int, Axes] = {}

    def plot(self, pair: tuple[Axes | None, Axes], t: FloatArray, v: FloatArray,
             color: object, label: str, lw: float = 1.2) -> None:
        """Plot v(t): the start transient on pair[0] (unless None), the rest on pair[1]."""
        left, right = pair
        first = t <= self.split.transient
        rest = t >= self.split.transient
        if left is not None:
            left.plot(t[first], v[first], color=color, lw=lw, label=label)
        right.plot(t[rest], v[rest], color=color, lw=0.6, alpha=0.45)
        tm, vm = _moving_mean(t[rest], v[rest], self.window)
        right.plot(tm, vm, color=color, lw=1.5, label=label)
        key = id(right)
        self.axes[key] = right
        self.settled.setdefault(key, []).append(v[t >= self.split.settled])
        self.earlier.setdefault(key, []).append(v[rest & (t < self.split.settled)])

    def finish(self, set_title: Callable[[str], object], title: str) -> None:
        """Fit each right axes' y limits to its settled data, then set the right column's
        title, saying what is drawn and whether earlier values run off the scale."""
        clipped = False
        for key, ax in self.axes.items():
            values = np.concatenate(self.settled[key])
            values = values[np.isfinite(values)]
            if values.size == 0:
                continue
            lo, hi = float(values.min()), float(values.max())
            span = hi - lo
            if span <= 0:
                span = max(abs(hi), 1e-15)
            lo, hi = lo - 0.08 * span, hi + 0.08 * span
            ax.set_ylim(lo, hi)
            earlier = np.concatenate(self.earlier[key])
            earlier = earlier[np.isfinite(earlier)]
            if earlier.size and (earlier.min() < lo or earlier.max() > hi):
                clipped = True
        note = f"thin: samples, thick: {self.window:.2g} s moving mean"
        if clipped:
            note += f"; y fitted to t ≥ {self.split.settled:.2f} s"
        set_title(f"{title}\n({note})")


def _columns(fig: Figure, nrows: int, left_title: str) -> NDArray[np.object_]:
    """(nrows, 2) axes in two subfigures (so the column titles line up), x shared per column.

    The right column's title is set by :meth:`_Zoom.finish` (``axes[0, 1].figure.suptitle``).
    """
    left, right = fig.subfigures(1, 2, wspace=0.02)
    axes = np.empty((nrows, 2), dtype=object)
    axes[:, 0] = left.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    axes[:, 1] = right.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    left.suptitle(left_title + "\n ", fontsize=11)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    return axes


def _right_title(axes: NDArray[np.object_]) -> Callable[[str], object]:
    """Setter of the right column's title (the right subfigure's suptitle)."""
    subfig = axes[0, 1].figure
    return lambda text: subfig.suptitle(text, fontsize=11)


def _transient_columns(fig: Figure, nrows: int, split: Split) -> NDArray[np.object_]:
    """(nrows, 2) axes: left the start transient, right the rest of the run (own scale)."""
    axes = _columns(fig, nrows, f"start transient: 0 – {split.transient:.2f} s")
    for ax in axes.flat:
        ax.axhline(0.0, color="0.5", lw=0.6)
        _sci(ax)
    return axes


def _rest_title(data: PlotData, split: Split) -> str:
    return f"rest of the run: {split.transient:.2f} – {data.duration:.1f} s, own scale"


def _robot_legend(fig: Figure, ax: Axes) -> None:
    """One legend for the figure, below the plots, from the labelled lines of ``ax``."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6),
                   fontsize=8, frameon=False)


def _no_data(fig: Figure, text: str) -> None:
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=12, transform=ax.transAxes)


def figure_paths(data: PlotData) -> Figure:
    """paths.png: actual (solid) and reference (dashed) paths, formation polygons, starts."""
    fig = _new_figure()
    ax = fig.add_subplot()
    colors = _colors(len(data.robots))
    for r, c in zip(data.robots, colors, strict=True):
        ax.plot(r.x, r.y, "-", color=c, lw=3.0, alpha=0.45, label=f"{r.name} path", zorder=2)
        ax.plot(r.xd, r.yd, "--", color=c, lw=1.0, label=f"{r.name} reference", zorder=3)
        ax.plot(r.x[0], r.y[0], "o", color=c, ms=8, mec="black", zorder=7)
    if len(data.robots) > 1:
        order = polygon_order(data)
        closed = [*order, order[0]] if len(order) > 2 else order
        grid, xs = _common_grid(data, lambda r: r.x)
        _, ys = _common_grid(data, lambda r: r.y)
        _, xds = _common_grid(data, lambda r: r.xd)
        _, yds = _common_grid(data, lambda r: r.yd)
        _, sin_d = _common_grid(data, lambda r: np.sin(r.thetad))
        _, cos_d = _common_grid(data, lambda r: np.cos(r.thetad))
        every_x = np.concatenate([np.concatenate([r.x, r.xd]) for r in data.robots])
        every_y = np.concatenate([np.concatenate([r.y, r.yd]) for r in data.robots])
        span = max(float(np.nanmax(every_x) - np.nanmin(every_x)),
                   float(np.nanmax(every_y) - np.nanmin(every_y)), 1e-3)
        # Evenly spaced, the end left out: a closed trajectory ends where it started.
        instants = np.unique(np.linspace(0, grid.size, POLYGON_COUNT, endpoint=False).astype(int))
        for n, k in enumerate(instants):
            ax.plot(xs[closed, k], ys[closed, k], "-", color="black", lw=1.6,
                    label="actual formation" if n == 0 else None, zorder=4)
            ax.plot(xds[closed, k], yds[closed, k], "--", color="red", lw=0.9,
                    label="desired formation" if n == 0 else None, zorder=5)
            # The time ahead of the first robot (the leader), a little to its left.
            heading = float(np.arctan2(np.nanmean(sin_d[:, k]), np.nanmean(cos_d[:, k])))
            reach = 0.045 * span
            ax.text(xs[0, k] + reach * (math.cos(heading) - math.sin(heading)),
                    ys[0, k] + reach * (math.sin(heading) + math.cos(heading)),
                    f"{grid[k]:.0f} s", ha="center", va="center", fontsize=8, color="0.1",
                    zorder=8, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "0.6",
                                    "alpha": 0.85})
        step = grid[instants[1]] - grid[instants[0]] if instants.size > 1 else 0.0
        what = f"paths (solid) and references (dashed); formation every {step:.1f} s"
    else:
        what = "path (solid) and reference (dashed)"
    ax.plot([], [], "o", color="white", mec="black", ms=8, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title(_title(data, what))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return fig


def figure_tracking_errors(data: PlotData, split: Split) -> Figure:
    """tracking_errors.png: e_x, e_y (m), heading error (rad); transient | rest of the run."""
    fig = _new_figure(7.5)
    axes = _transient_columns(fig, 3, split)
    zoom = _Zoom(split, data.duration)
    colors = _colors(len(data.robots))
    rows: tuple[tuple[str, Callable[[RobotSeries], FloatArray]], ...] = (
        ("e_x = x_d − x (m)", lambda r: r.ex),
        ("e_y = y_d − y (m)", lambda r: r.ey),
        ("heading error\nθ_d − θ (rad)", lambda r: r.eheading),
    )
    for row, (label, value) in enumerate(rows):
        for r, c in zip(data.robots, colors, strict=True):
            zoom.plot((axes[row, 0], axes[row, 1]), r.t, value(r), color=c, label=r.name)
        axes[row, 0].set_ylabel(label)
    zoom.finish(_right_title(axes), _rest_title(data, split))
    _robot_legend(fig, axes[0, 0])
    fig.suptitle(_title(data, "tracking errors of A against its slot (ground truth)"))
    return fig


def _speed_reference(data: PlotData, r: RobotSeries) -> tuple[FloatArray, str]:
    """The wheel speeds [right, left] (rad/s, shape (N, 2)) a robot's measured ones are drawn
    against, and their name: the controller's eta_d when its commands carry it, else the
    slot's ideal eta_slot = [(v + b w)/r, (v - b w)/r]."""
    if r.has_speed_ref:
        assert r.speed_ref is not None
        return r.speed_ref, "η_d"
    rb, b = data.wheel_radius, data.half_axle
    v, w = r.slot_speed[:, 0], r.slot_speed[:, 1]
    return np.column_stack([(v + b * w) / rb, (v - b * w) / rb]), "slot ideal"


def figure_wheel_speeds(data: PlotData, split: Split) -> Figure:
    """wheel_speeds.png: measured wheel speeds against the controller's reference eta_d
    (rad/s), or against the slot's ideal wheel speeds for a robot without eta_d."""
    n = len(data.robots)
    fig = _new_figure(max(FIGSIZE[1], 2.1 * n + 1.0))
    if all(r.wheel_speed is None for r in data.robots):
        _no_data(fig, "no /<robot>/joint_states in this bag: no measured wheel speeds")
        fig.suptitle(_title(data, "wheel speeds"))
        return fig
    with_eta = [r.has_speed_ref for r in data.robots]
    reference = "η_d" if all(with_eta) else "slot ideal" if not any(with_eta) else "reference"
    axes = _columns(fig, n, f"measured (solid) and {reference} (dashed)")
    zoom = _Zoom(split, data.duration)
    wheel_colors = ("tab:blue", "tab:orange")
    ref_colors = ("navy", "saddlebrown")
    for i, r in enumerate(data.robots):
        ax, dax = axes[i]
        ref, name = _speed_reference(data, r)
        for j, wheel in enumerate(("right", "left")):
            if r.wheel_speed is not None:
                ax.plot(r.t, r.wheel_speed[:, j], "-", color=wheel_colors[j], lw=2.2, alpha=0.6,
                        label=f"{wheel} measured")
                zoom.plot((None, dax), r.t, r.wheel_speed[:, j] - ref[:, j],
                          color=wheel_colors[j], label=f"{wheel} measured − {name}")
            ax.plot(r.t, ref[:, j], "--", color=ref_colors[j], lw=1.0, label=f"{wheel} {name}")
        ax.set_ylabel(f"{r.name}\nwheel speed (rad/s)")
        dax.set_ylabel(f"measured − {name} (rad/s)")
        if r.wheel_speed is None:
            dax.text(0.5, 0.5, "not recorded", ha="center", transform=dax.transAxes)
        _sci(dax)
        dax.axhline(0.0, color="0.5", lw=0.6)
    zoom.finish(_right_title(axes),
                f"measured − {reference}, {split.transient:.2f} – {data.duration:.1f} s")
    _robot_legend(fig, axes[0, 0])
    eta_d = "the controller's wheel-speed reference η_d (wheel_torque_cmd velocity)"
    slot = "the slot's ideal wheel speeds η_slot = [(v + b ω)/r, (v − b ω)/r]"
    if all(with_eta):
        title, note = f"measured wheel speeds (joint_states) vs {eta_d}", ""
    else:
        which = "" if not any(with_eta) else (
            " (robots without η_d: "
            + ", ".join(r.name for r, e in zip(data.robots, with_eta, strict=True) if not e)
            + ")")
        title = f"measured wheel speeds (joint_states) vs {eta_d if any(with_eta) else slot}"
        note = (f"\n{slot if any(with_eta) else 'no η_d in the commands'}{which}; v, ω: the "
                f"slot's speed and heading rate (reference); {data.geometry_source}")
    fig.suptitle(_title(data, title) + note, fontsize=10)
    return fig


def figure_torques(data: PlotData, split: Split) -> Figure:
    """torques.png: commanded wheel torques (N m) per robot; transient | rest of the run."""
    n = len(data.robots)
    fig = _new_figure(max(FIGSIZE[1], 2.1 * n + 0.8))
    if all(r.torque is None for r in data.robots):
        _no_data(fig, "no /<robot>/wheel_torque_cmd in this bag: no commanded torques")
        fig.suptitle(_title(data, "commanded wheel torques"))
        return fig
    axes = _transient_columns(fig, n, split)
    zoom = _Zoom(split, data.duration)
    wheel_colors = ("tab:blue", "tab:orange")
    for i, r in enumerate(data.robots):
        axes[i, 0].set_ylabel(f"{r.name}\ntorque (N m)")
        if r.torque is None:
            axes[i, 0].text(0.5, 0.5, "not recorded", ha="center", transform=axes[i, 0].transAxes)
            continue
        for j, wheel in enumerate(("right", "left")):
            zoom.plot((axes[i, 0], axes[i, 1]), r.t, r.torque[:, j], color=wheel_colors[j],
                      label=f"τ_{wheel[0]} ({wheel} wheel)")
    zoom.finish(_right_title(axes), _rest_title(data, split))
    _robot_legend(fig, axes[0, 0])
    fig.suptitle(_title(data, "commanded wheel torques (wheel_torque_cmd)"))
    return fig


MAX_EDGE_LEGEND = 10
"""Up to this many edges (5 robots) formation.png names each edge in its legend; beyond, it
draws the largest error over the edges in black and names no edge."""


def figure_formation(data: PlotData, split: Split) -> Figure:
    """formation.png: each inter-robot distance vs its desired length (m), and the error."""
    fig = _new_figure(7.0)
    n = len(data.robots)
    if n < 2:
        _no_data(fig, "one robot: no inter-robot distance")
        fig.suptitle(_title(data, "formation"))
        return fig
    top_fig, bottom_fig = fig.subfigures(2, 1, hspace=0.02, height_ratios=(0.8, 1.2))
    top = top_fig.subplots()
    left, right = bottom_fig.subplots(1, 2)
    t, xs = _common_grid(data, lambda r: r.x)
    _, ys = _common_grid(data, lambda r: r.y)
    _, xds = _common_grid(data, lambda r: r.xd)
    _, yds = _common_grid(data, lambda r: r.yd)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    colors = _colors(len(pairs))
    zoom = _Zoom(split, data.duration)
    desired_all = []
    few = len(pairs) <= MAX_EDGE_LEGEND
    worst = np.zeros_like(t)
    for k, ((i, j), c) in enumerate(zip(pairs, colors, strict=True)):
        name = f"{data.robots[i].name}–{data.robots[j].name}"
        actual = np.hypot(xs[i] - xs[j], ys[i] - ys[j])
        desired = np.hypot(xds[i] - xds[j], yds[i] - yds[j])
        desired_all.append(desired)
        worst = np.fmax(worst, np.abs(actual - desired))
        # Edges of equal length lie on top of each other: the earlier ones are drawn wider.
        width = 1.4 + 4.0 * (len(pairs) - 1 - k) / max(len(pairs) - 1, 1) if few else 1.0
        top.plot(t, actual, "-", color=c, lw=width, label=name if few else None, zorder=2 + k)
        top.plot(t, desired, "--", color="black", lw=0.9, zorder=10 + len(pairs))
        zoom.plot((left, right), t, actual - desired, color=c,
                  label=name if few else "_nolegend_", lw=1.2 if few else 0.8)
    if not few:
        # Too many edges to name: the envelope is what to read, the colours only separate.
        zoom.plot((left, right), t, worst, color="black", label="largest |error| over the edges",
                  lw=1.6)
        top.plot([], [], "-", color=colors[len(colors) // 2], lw=1.0,
                 label=f"{len(pairs)} edges (colour: edge index)")
        left.legend(loc="upper right", fontsize=8, frameon=False)
    top.plot([], [], "--", color="black", lw=0.9, label="desired (slots)")
    top.set_ylabel("edge length (m)")
    top.set_xlabel("time (s)")
    top_fig.suptitle("inter-robot distances (solid) and desired lengths (dashed)", fontsize=11)
    if few:
        top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    else:
        top.legend(loc="lower right", fontsize=8, framealpha=0.9)
    desired_values = np.concatenate(desired_all)
    desired_values = desired_values[np.isfinite(desired_values)]
    if desired_values.size:
        lo, hi = float(desired_values.min()), float(desired_values.max())
        pad = max(0.1 * (hi - lo), 0.1 * hi, 0.05)
        top.set_ylim(max(0.0, lo - pad), hi + pad)
    left.set_title(f"length error, start transient: 0 – {split.transient:.2f} s")
    left.set_ylabel("actual − desired (m)")
    for ax in (top, left, right):
        ax.grid(True, alpha=0.3)
    for ax in (left, right):
        ax.set_xlabel("time (s)")
        ax.axhline(0.0, color="0.5", lw=0.6)
        _sci(ax)
    zoom.finish(lambda text: right.set_title(text, fontsize=10),
                f"length error, {split.transient:.2f} – {data.duration:.1f} s, own scale")
    left.set_title(left.get_title() + "\n ", fontsize=10)
    fig.suptitle(_title(data, "formation shape: edge lengths (ground truth)"))
    return fig


# ---------------------------------------------------------------------------------- output


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise PlotError(f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PlotError(f"{out}: cannot create the output directory ({err.strerror})") from None


def write_figures(
    data: PlotData, out: str | os.PathLike[str], progress: StageProgress | None = None
) -> list[Path]:
    """Write the five figures of ``data`` into directory ``out``; return their paths.

    Raises:
        PlotError: ``out`` is a file or cannot be created or written.
    """
    out_dir = Path(out)
    _prepare_out(out_dir)
    split = split_run(data)
    makers = {
        "paths.png": lambda: figure_paths(data),
        "tracking_errors.png": lambda: figure_tracking_errors(data, split),
        "wheel_speeds.png": lambda: figure_wheel_speeds(data, split),
        "torques.png": lambda: figure_torques(data, split),
        "formation.png": lambda: figure_formation(data, split),
    }
    written = []
    for name in FIGURES:
        if progress is not None:
            progress.stage(f"drawing {name}")
        fig = makers[name]()
        target = out_dir / name
        tmp = out_dir / f".{name}.tmp"
        try:
            fig.savefig(tmp, format="png", dpi=DPI)
            os.replace(tmp, target)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise PlotError(f"{target}: cannot write ({err.strerror})") from None
        written.append(target)
    return written


def plot_bag(
    bag: str | os.PathLike[str],
    out: str | os.PathLike[str],
    show_progress: bool = True,
    wheel_radius: float | None = None,
    half_axle: float | None = None,
) -> list[Path]:
    """Read the bag and write its five figures into ``out``; return the written paths.

    A status line appears on stderr only when the job takes more than a second.

    Raises:
        BagError: not a readable bag, or no robot in it.
        PlotError: bad output directory or geometry values.
    """
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():  # refuse before the (slow) read
        raise PlotError(f"{out_dir}: exists and is not a directory")
    progress = StageProgress("plot", show_progress)
    try:
        progress.stage(f"reading {bag}")
        data = load_plot_data(bag, wheel_radius, half_axle)
        return write_figures(data, out_dir, progress)
    finally:
        progress.done()
