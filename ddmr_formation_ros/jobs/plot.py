"""Figures of a recorded run (``ddmr-formation plot``), as a paper shows them.

From a run read once from a bag (:func:`ddmr_formation_ros.bag.reader.read_run`; lockstep or
real time, any number of robots) :func:`plot_run` writes, as PNG, PDF or SVG:

* ``paths``: the robots' paths (solid) and their slots' reference paths (dashed), equal and
  tight axes, start markers, and snapshots of the formation: the actual outline (black) and
  the desired one (red, dashed) at ``SNAPSHOTS`` instants a round number of seconds apart
  (labelled with their exact time), drawn in the formation's own slot order (:func:`outline`:
  a polygon closed, a wedge as its V, a line as a column), the leader starred;
* ``tracking_errors``: one panel per robot (shared axes; R_L, R_F1, R_F2 as in the paper for
  three robots, else the robot names): the position error |e| = |(x_d - x, y_d - y)| (m) of
  the axle midpoint A against its slot and the heading error |wrap(theta_d - theta)| (rad),
  the whole run on one log axis, so the start transient and the settled level read off the
  same panel for every scenario. The axis spans at most ``ERROR_DECADES`` decades below the
  largest error and never goes below ``ERROR_FLOOR``: smaller values (an undisturbed run
  settles to floating-point noise) are drawn on the floor, not zoomed into;
* ``wheel_speeds``: per robot the measured wheel speeds [right, left] (joint_states, rad/s)
  against the controller's own wheel-speed reference eta_d (wheel_torque_cmd velocity), the
  speed reference the torques track (the paper's speed-reference figure). A bag whose commands
  carry no eta_d (older controllers) shows instead the *slot's ideal wheel speeds* eta_slot =
  [(v + b w)/r, (v - b w)/r], with v the slot's speed along its heading and w its heading rate
  (from the reference). Right column: measured minus the reference after the start transient
  (:func:`split_run`), every sample thin and a 1 s moving mean thick;
* ``torques``: commanded wheel torques [right, left] (wheel_torque_cmd, N m) per robot: the
  start transient and the rest of the run;
* ``formation``: the length of each edge of the formation's outline (neighbours, the edges the
  paths figure draws) against its desired length (m), and its error |actual - desired| (m) on
  the log axis of tracking_errors; beyond ``MAX_EDGE_LEGEND`` edges the largest error is drawn
  in black and the edges are not named.

With a second run (``plot A B``) paths, tracking_errors and formation overlay it (dashed), to
compare e.g. two gain sets on one scenario; :func:`animate_run` writes the formation moving
(GIF, or MP4 where ffmpeg is installed).

Times are seconds since the run's first sample (sim time in lockstep bags). The wheel radius
r and half axle b needed for eta_slot are taken, in this order, from the caller, from the
bag's ``custom_data`` (the resolved parameter file ``simulate``, ``launch`` and ``reproduce``
store: ``robot.wheel_radius``, ``robot.half_axle``), or, for a bag without them, fitted by
least squares to the bag itself (ground-truth twist v = r (phidot_r + phidot_l) / 2,
omega = r (phidot_r - phidot_l) / (2 b) against the measured wheel speeds), else the
parameters' defaults; the figure says which. The formation's shape and leader come from the
same parameters (a bag without them: robots joined in angular order, the first one leading).

Only the five figure names are written in the output directory (other files there are left
alone); each is written to a temporary name and then renamed, so a figure is never half-written.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

from ..bag.errors import BagError
from ..bag.reader import RobotRun, RunData, read_run
from ..progress import StageProgress
from ..scenarios import paper_name

__all__ = [
    "FIGURES",
    "FORMATS",
    "PlotData",
    "PlotError",
    "Split",
    "animate_run",
    "figure_files",
    "load_plot_data",
    "outline",
    "plot_bag",
    "plot_data",
    "plot_run",
    "robot_labels",
    "split_run",
    "write_figures",
]

FloatArray = NDArray[np.float64]

FIGURE_NAMES: tuple[str, ...] = ("paths", "tracking_errors", "wheel_speeds", "torques",
                                 "formation")
"""The figures, in the order they are written and printed."""
FORMATS: tuple[str, ...] = ("png", "pdf", "svg")
"""The file formats ``--format`` takes."""


def figure_files(fmt: str = "png") -> tuple[str, ...]:
    """The file names written (and the only ones ever overwritten) for format ``fmt``."""
    return tuple(f"{name}.{fmt}" for name in FIGURE_NAMES)


FIGURES: tuple[str, ...] = figure_files("png")
"""The PNG file names (what ``reproduce`` embeds)."""

FIGSIZE = (10.0, 6.0)
"""Base figure size (in); figures with one row per robot grow taller with the robot count."""
ROWS_HEIGHT = 11.0
"""At most this much height (in) for the rows of the per-robot figures (ten robots stay
readable on one page)."""
PATHS_HEIGHT = 8.0
"""The paths figure is at most this tall (in); a taller shape makes it narrower."""
DPI = 120
"""Default resolution (dots per inch) of PNG figures."""
SNAPSHOTS = 8
"""About this many formation snapshots in paths (at a round step, see :func:`snapshot_times`)."""
ERROR_FLOOR = 1e-9
"""The log error axes never go below this (m, rad): errors that small are numerical noise."""
ERROR_DECADES = 6
"""The log error axes span at most this many decades below the largest error."""
TRANSIENT_WINDOW = 1.0
"""The error figures' time axis is linear up to this (s) and logarithmic beyond."""
TRANSIENT_VISIBLE = 0.05
"""The start transient is over on a linear scale once the largest |e| stays below this
fraction of its peak."""
MEAN_WINDOW = 1.0
"""Window of the moving mean drawn over the samples after the transient (s), at most 5 % of
the run."""
TRANSIENT_FACTOR = 3.0
"""The run has settled once the largest |e| stays below this many times its late level."""
ZOOM_FLOOR = 1e-6
"""The right column of wheel_speeds and torques spans at least ± this (rad/s, N m) about its
data: an undisturbed run's differences of 1e-10 are numerical noise, drawn flat."""
COMPACT_ROWS = 4
"""Beyond this many robots the per-robot rows carry only the robot's name (units in the
column titles), so the labels do not overlap."""
MAX_EDGE_LEGEND = 6
"""Up to this many edges formation names each edge in its legend; beyond, it draws the
largest error over the edges in black and names no edge."""
MAX_ROBOT_LEGEND = 12
"""Up to this many robots the paths legend names each robot."""


class PlotError(ValueError):
    """Bad input to the plots (e.g. the output path is a file): one line."""


# ------------------------------------------------------------------------------------ data


@dataclass(frozen=True)
class PlotData:
    """A run and what the figures add to it.

    Attributes:
        run: the run as read from its bag (read once).
        robots: the robots with samples, in the run's (natural) order.
        labels: robot name -> name in the figures (R_L, R_F1, R_F2 for three robots).
        chains: the formation's outline as chains of indices into ``robots`` (:func:`outline`).
        leader: index of the leader in ``robots``.
        wheel_radius, half_axle: r and b (m) used for the slot's ideal wheel speeds (shown only
            for robots whose commands carry no eta_d).
        geometry_source: where r and b come from (said in wheel_speeds when used).
    """

    run: RunData
    robots: list[RobotRun]
    labels: dict[str, str]
    chains: list[list[int]]
    leader: int
    wheel_radius: float
    half_axle: float
    geometry_source: str

    @property
    def path(self) -> Path:
        """The bag."""
        return self.run.path

    @property
    def scenario(self) -> str:
        """Scenario name for the titles."""
        return self.run.scenario

    @property
    def duration(self) -> float:
        """Time from the first to the last sample of any robot (s)."""
        return max(float(r.elapsed[-1]) for r in self.robots)


def _stored_length(run: RunData, key: str) -> float | None:
    """A positive finite length (m) the bag stores: custom_data ``key``, else the stored
    parameter file's ``key``; None without."""
    for value in (run.custom_data.get(key), run.parameters.get(key)):
        try:
            length = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            continue
        if math.isfinite(length) and length > 0:
            return length
    return None


def _default(name: str) -> float:
    """The package's default of parameter ``name`` (settings.PARAMETERS)."""
    from ..settings import PARAMETERS

    return float(next(p.default for p in PARAMETERS if p.name == name))


def _fit_geometry(robots: Sequence[RobotRun]) -> tuple[float | None, float | None]:
    """Least-squares r and b (m) from ground-truth twist against measured wheel speeds.

    v = r s with s = (phidot_r + phidot_l) / 2, omega = (r / b) d with d = (phidot_r -
    phidot_l) / 2, pooled over all robots. A value is None when the run does not excite it
    (robots at rest, or never turning, for b) or the fit is poor (residual over 2 %).
    """
    s_all, d_all, v_all, w_all = [], [], [], []
    for r in robots:
        if r.wheel_speed is None:
            continue
        twist = r.twist
        ok = np.isfinite(r.wheel_speed).all(axis=1) & np.isfinite(twist).all(axis=1)
        s_all.append(0.5 * (r.wheel_speed[ok, 0] + r.wheel_speed[ok, 1]))
        d_all.append(0.5 * (r.wheel_speed[ok, 0] - r.wheel_speed[ok, 1]))
        v_all.append(twist[ok, 0])
        w_all.append(twist[ok, 1])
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


def _geometry(run: RunData, robots: Sequence[RobotRun], wheel_radius: float | None,
              half_axle: float | None) -> tuple[float, float, str]:
    """r and b (m) and a sentence saying where they come from: given, the bag's stored
    parameters, a fit to the bag (only when it stores none), the package defaults."""
    given = {"robot.wheel_radius": wheel_radius, "robot.half_axle": half_axle}
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    for key, value in given.items():
        stored = _stored_length(run, key)
        if value is not None:
            values[key], sources[key] = float(value), "given"
        elif stored is not None:
            values[key], sources[key] = stored, "from the bag's metadata"
    missing = [k for k in given if k not in values]
    if missing:
        fitted = dict(zip(given, _fit_geometry(robots), strict=True))
        for key in missing:
            if fitted[key] is not None:
                values[key] = float(fitted[key])  # type: ignore[arg-type]
                sources[key] = "fitted to the bag's ground-truth twist and wheel speeds"
            else:
                values[key], sources[key] = _default(key), "assumed: the package default"
    r, b = values["robot.wheel_radius"], values["robot.half_axle"]
    sr, sb = sources["robot.wheel_radius"], sources["robot.half_axle"]
    if sr == sb:
        return r, b, f"r = {r:.4g} m, b = {b:.4g} m ({sr})"
    return r, b, f"r = {r:.4g} m ({sr}), b = {b:.4g} m ({sb})"


def _formation_names(run: RunData, names: Sequence[str]) -> list[str] | None:
    """``names`` in the stored ``formation.robots`` order (slot order); None when the bag
    stores no formation of exactly these robots."""
    stored = run.parameters.get("formation.robots")
    if not isinstance(stored, list) or sorted(map(str, stored)) != sorted(names):
        return None
    return [str(s) for s in stored]


def robot_labels(run: RunData, names: Sequence[str]) -> dict[str, str]:
    """Names for the figures: the paper's R_L, R_F1, R_F2 for three robots (leader, then the
    followers in slot order), else the robot names."""
    if len(names) != 3:
        return {n: n for n in names}
    leader = run.leader if run.leader in names else names[0]
    order = _formation_names(run, names) or list(names)
    followers = [n for n in order if n != leader]
    return {n: paper_name(i) for i, n in enumerate([leader, *followers])}


def _angular(points: FloatArray) -> list[int]:
    """Indices of ``points`` (shape (n, 2)) in angular order about their centroid."""
    centre = points.mean(axis=0)
    angles = np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0])
    return [int(i) for i in np.argsort(angles)]


def _slot_chains(shape: str, n: int) -> list[list[int]] | None:
    """The outline of a named shape of n slots (slot indices, slot 0 the leader): a closed
    chain repeats its first index; None for a custom shape."""
    if n < 2:
        return []
    if n == 2:
        return [[0, 1]]
    if shape == "polygon":
        return [[*range(n), 0]]
    if shape == "line":
        return [list(range(n))]
    if shape == "triangle" and n == 3:
        return [[1, 0, 2, 1]]
    if shape in ("triangle", "wedge"):  # a V: the left arm (odd slots) back to front, the right
        return [[*range(n - 1 if n % 2 == 0 else n - 2, 0, -2), 0, *range(2, n, 2)]]
    if shape == "diamond":
        chains = []
        for start in range(0, n, 4):
            block = [i for i in (start, start + 1, start + 3, start + 2) if i < n]
            chains.append([*block, block[0]] if len(block) > 2 else block)
            if start + 4 < n and start + 3 < n:
                chains.append([start + 3, start + 4])
        return chains
    return None


def outline(run: RunData, robots: Sequence[RobotRun]) -> list[list[int]]:
    """The formation's outline as chains of indices into ``robots``: the stored shape's slot
    order (``formation.shape`` and ``formation.robots`` of the bag's parameters; a morph:
    the shape it starts from), else, for a custom shape or a bag without parameters, the
    robots in angular order about the slots' centroid at the first sample (closed)."""
    names = [r.name for r in robots]
    order = _formation_names(run, names)
    shape = str(run.parameters.get("formation.shape", "custom"))
    chains = _slot_chains(shape, len(names)) if order is not None else None
    if chains is not None and order is not None:
        index = {name: i for i, name in enumerate(names)}
        return [[index[order[slot]] for slot in chain] for chain in chains]
    if len(names) < 3:
        return [list(range(len(names)))] if len(names) == 2 else []
    pts = np.array([[r.xd[0], r.yd[0]] for r in robots], dtype=float)
    ring = _angular(pts) if np.isfinite(pts).all() else list(range(len(names)))
    return [[*ring, ring[0]]]


def plot_data(run: RunData, wheel_radius: float | None = None,
              half_axle: float | None = None) -> PlotData:
    """What the figures of ``run`` need.

    Args:
        run: the run as :func:`~ddmr_formation_ros.bag.reader.read_run` returns it.
        wheel_radius, half_axle: r and b (m) for the slot's ideal wheel speeds; None: from
            the bag's parameters, else fitted to the bag, else the package defaults.

    Raises:
        BagError: no robot in the run, or no sample of any robot.
        PlotError: wheel_radius or half_axle not positive and finite.
    """
    for label, value in (("--wheel-radius", wheel_radius), ("--half-axle", half_axle)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise PlotError(f"{label} {value}: must be a positive length (m)")
    if not run.robots:
        raise BagError(
            f"{run.path}: no robot in this bag (no /<robot>/ground_truth with /<robot>/reference)"
        )
    robots = [r for r in run.robots.values() if r.t.size > 0]
    if not robots:
        raise BagError(f"{run.path}: the robots' ground_truth and reference share no stamp")
    names = [r.name for r in robots]
    r_value, b_value, geometry = _geometry(run, robots, wheel_radius, half_axle)
    return PlotData(
        run=run,
        robots=robots,
        labels=robot_labels(run, names),
        chains=outline(run, robots),
        leader=names.index(run.leader) if run.leader in names else 0,
        wheel_radius=r_value,
        half_axle=b_value,
        geometry_source=geometry,
    )


def load_plot_data(path: str | os.PathLike[str], wheel_radius: float | None = None,
                   half_axle: float | None = None) -> PlotData:
    """:func:`plot_data` of the bag at ``path`` (read once).

    Raises:
        BagError: not a readable bag (one line), no robot in it, or no sample of any robot.
        PlotError: wheel_radius or half_axle not positive and finite.
    """
    return plot_data(read_run(Path(path)), wheel_radius, half_axle)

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
    grid, values = _common_grid(data, lambda r: np.hypot(r.e_x, r.e_y))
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
    data: PlotData, value: Callable[[RobotRun], FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Per-robot ``value`` on the first robot's time grid within the common time span.

    Lockstep bags share their stamps, so nothing is interpolated there; real-time bags are
    interpolated linearly. Returns (t (s), values of shape (robots, samples)).
    """
    start = max(float(r.elapsed[0]) for r in data.robots)
    end = min(float(r.elapsed[-1]) for r in data.robots)
    first = data.robots[0]
    grid = first.elapsed[(first.elapsed >= start) & (first.elapsed <= end)]
    rows = []
    for r in data.robots:
        v = value(r)
        if r.elapsed.shape == first.elapsed.shape and np.array_equal(r.elapsed, first.elapsed):
            rows.append(v[(first.elapsed >= start) & (first.elapsed <= end)])
            continue
        ok = np.isfinite(v)
        rows.append(np.interp(grid, r.elapsed[ok], v[ok]) if ok.sum() >= 2 else np.full_like(grid,
                                                                                      np.nan))
    return grid, np.array(rows, dtype=float).reshape(len(rows), grid.size)






def _new_figure(height: float | None = None, width: float | None = None) -> Figure:
    """A figure (in; default FIGSIZE) on the Agg canvas (no pyplot, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width or FIGSIZE[0], height or FIGSIZE[1]), dpi=DPI,
                 layout="constrained")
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
            if span < 2 * ZOOM_FLOOR:  # numerical noise: not zoomed into
                mid = 0.5 * (lo + hi)
                lo, hi, span = mid - ZOOM_FLOOR, mid + ZOOM_FLOOR, 2 * ZOOM_FLOOR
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




def _edges(chains: Sequence[Sequence[int]]) -> list[tuple[int, int]]:
    """The distinct edges (i, j), i < j, of the outline's chains, in drawing order."""
    out: list[tuple[int, int]] = []
    for chain in chains:
        for a, b in itertools.pairwise(chain):
            edge = (min(a, b), max(a, b))
            if a != b and edge not in out:
                out.append(edge)
    return out


def _time_text(t: float) -> str:
    """A time (s) as exactly as the samples give it: 0 s, 2.5 s, 15 s, 0.35 s."""
    return f"{round(t, 3):.3f}".rstrip("0").rstrip(".") + " s"


def snapshot_times(duration: float, count: int = SNAPSHOTS) -> FloatArray:
    """About ``count`` instants from 0 a round step apart (1, 2, 2.5 or 5 times a power of
    ten seconds), the end left out (a closed trajectory ends where it started)."""
    if duration <= 0:
        return np.zeros(1)
    raw = duration / count
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * power >= raw * 0.999)
    return np.arange(0.0, duration - 0.5 * step, step) if duration > step else np.zeros(1)


def _extent(runs: Sequence[PlotData]) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) of every path and reference of ``runs``, with a 6 % margin (m)."""
    xs = np.concatenate([np.concatenate([r.x, r.xd]) for d in runs for r in d.robots])
    ys = np.concatenate([np.concatenate([r.y, r.yd]) for d in runs for r in d.robots])
    x0, x1, y0, y1 = (float(np.nanmin(xs)), float(np.nanmax(xs)), float(np.nanmin(ys)),
                      float(np.nanmax(ys)))
    pad = 0.06 * max(x1 - x0, y1 - y0, 1e-3)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


def _paths_figure(runs: Sequence[PlotData], legend_width: float = 2.6) -> tuple[Figure, Axes]:
    """A figure whose equal-aspect axes fit the paths tightly (limits set), legend room on the
    right."""
    x0, x1, y0, y1 = _extent(runs)
    aspect = (y1 - y0) / (x1 - x0)
    width = FIGSIZE[0]
    height = (width - legend_width) * aspect + 0.9
    if height > PATHS_HEIGHT:  # a tall shape: a narrower figure rather than blank sides
        height = PATHS_HEIGHT
        width = max((height - 0.9) / aspect + legend_width, 7.5)
    fig = _new_figure(max(height, 3.6), width)
    ax = fig.add_subplot()
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    return fig, ax


def _draw_outline(ax: Axes, data: PlotData, xs: FloatArray, ys: FloatArray, style: str,
                  color: str, lw: float, label: str | None, zorder: int) -> list:
    """The formation's outline through points (xs[i], ys[i]) of robot i; returns the lines."""
    lines = []
    for chain in data.chains:
        (line,) = ax.plot(xs[chain], ys[chain], style, color=color, lw=lw, label=label,
                          zorder=zorder)
        label = None
        lines.append(line)
    return lines


def _snapshot_label(ax: Axes, xs: FloatArray, ys: FloatArray, leader: int, text: str,
                    reach: float) -> None:
    """``text`` a little ahead of the leader, away from the formation's centroid."""
    dx, dy = xs[leader] - float(np.nanmean(xs)), ys[leader] - float(np.nanmean(ys))
    norm = math.hypot(dx, dy)
    ux, uy = (dx / norm, dy / norm) if norm > 1e-9 else (0.0, 1.0)
    ax.text(xs[leader] + reach * ux, ys[leader] + reach * uy, text, ha="center", va="center",
            fontsize=8, color="0.1", zorder=8,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "0.6", "alpha": 0.85})


def figure_paths(data: PlotData, compare: PlotData | None = None) -> Figure:
    """paths: actual (solid) and reference (dashed) paths, formation snapshots in the
    formation's order with the leader starred, start markers; ``compare``'s paths dotted."""
    from matplotlib.lines import Line2D

    runs = [data] if compare is None else [data, compare]
    fig, ax = _paths_figure(runs)
    colors = _colors(len(data.robots))
    for r, c in zip(data.robots, colors, strict=True):
        ax.plot(r.x, r.y, "-", color=c, lw=2.6, alpha=0.5, zorder=2)
        ax.plot(r.xd, r.yd, "--", color=c, lw=0.9, zorder=3)
        ax.plot(r.x[0], r.y[0], "o", color=c, ms=7, mec="black", zorder=7)
    if compare is not None:
        for r, c in zip(compare.robots, _colors(len(compare.robots)), strict=True):
            ax.plot(r.x, r.y, ":", color=c, lw=1.4, zorder=4)
    handles = [Line2D([], [], color=c, lw=2.6, alpha=0.6, label=data.labels[r.name]
                      + (" (leader)" if i == data.leader else ""))
               for i, (r, c) in enumerate(zip(data.robots, colors, strict=True))]
    if len(handles) > MAX_ROBOT_LEGEND:
        handles = [handles[0], Line2D([], [], color="none", label=f"… {len(colors)} robots, "
                                      "colour by index")]
    style = [Line2D([], [], color="0.4", lw=2.6, alpha=0.6, label="path (ground truth)"),
             Line2D([], [], color="0.4", ls="--", lw=0.9, label="reference (slot)"),
             Line2D([], [], ls="none", marker="o", color="white", mec="black", ms=7,
                    label="start")]
    if compare is not None:
        style.append(Line2D([], [], color="0.4", ls=":", lw=1.4,
                            label=f"path of {compare.scenario} (B)"))
    what = "path (solid) and reference (dashed)"
    if len(data.robots) > 1:
        times = snapshot_times(data.duration)
        grid, xs = _common_grid(data, lambda r: r.x)
        _, ys = _common_grid(data, lambda r: r.y)
        _, xds = _common_grid(data, lambda r: r.xd)
        _, yds = _common_grid(data, lambda r: r.yd)
        x0, x1, y0, y1 = _extent(runs)
        reach = 0.045 * max(x1 - x0, y1 - y0)
        for n, when in enumerate(times):
            k = int(np.argmin(np.abs(grid - when)))
            _draw_outline(ax, data, xs[:, k], ys[:, k], "-", "black", 1.5,
                          "actual formation" if n == 0 else None, 5)
            _draw_outline(ax, data, xds[:, k], yds[:, k], "--", "red", 0.9,
                          "desired formation" if n == 0 else None, 6)
            ax.plot(xs[data.leader, k], ys[data.leader, k], "*", color="gold", mec="black",
                    ms=11, zorder=9, label="leader" if n == 0 else None)
            _snapshot_label(ax, xs[:, k], ys[:, k], data.leader, _time_text(grid[k]), reach)
        step = times[1] - times[0] if times.size > 1 else 0.0
        what = f"paths (solid), references (dashed); formation every {_time_text(step)}"
        snap_handles, _ = ax.get_legend_handles_labels()
        style += snap_handles
    ax.set_title(_title(data, what), fontsize=11)
    robots_legend = ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                              fontsize=8, frameon=False, title="robots", title_fontsize=8)
    ax.add_artist(robots_legend)
    ax.legend(handles=style, loc="lower left", bbox_to_anchor=(1.01, 0.0), fontsize=8,
              frameon=False)
    return fig


def _grid_columns(n: int) -> int:
    """Columns of the small-multiples grid of n robots: one up to three, then two, then three."""
    return 1 if n <= 3 else 2 if n <= 6 else 3


def _panel_figure(n: int, ylabel: str) -> tuple[Figure, NDArray[np.object_]]:
    """A figure of n panels in a grid, x and y shared, ``ylabel`` on the first column; returns
    the figure and the axes flat in robot order (unused cells removed)."""
    ncols = _grid_columns(n)
    nrows = math.ceil(n / ncols)
    fig = _new_figure(min(2.2 * nrows, ROWS_HEIGHT) + 1.4)
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)
    flat = axes.flatten()
    for ax in flat[n:]:
        ax.remove()
    for i, ax in enumerate(flat[:n]):
        ax.grid(True, which="major", alpha=0.3)
        if i % ncols == 0:
            ax.set_ylabel(ylabel)
        if i >= n - ncols:
            ax.set_xlabel("time (s)")
            ax.xaxis.set_tick_params(labelbottom=True)
    return fig, flat[:n]


def _log_floor(values: Sequence[FloatArray]) -> tuple[float, float]:
    """(floor, top) of a log error axis for these values: at most ERROR_DECADES decades below
    the largest, never below ERROR_FLOOR."""
    finite = [v[np.isfinite(v)] for v in values]
    peak = max((float(v.max()) for v in finite if v.size), default=1.0)
    peak = max(peak, ERROR_FLOOR * 10.0)
    return max(ERROR_FLOOR, peak * 10.0 ** -ERROR_DECADES), peak * 2.0


def _floored(v: FloatArray, floor: float) -> FloatArray:
    """|v| with values under ``floor`` drawn on it (NaN stays NaN)."""
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(v), np.nan, np.maximum(np.abs(v), floor))


def figure_tracking_errors(data: PlotData, compare: PlotData | None = None) -> Figure:
    """tracking_errors: per robot |e| (m) and |heading error| (rad), whole run, log axis;
    ``compare``'s dashed."""
    fig, axes = _panel_figure(len(data.robots), "|error| (m, rad)")
    runs = [(data, "-", 1.0)] + ([(compare, "--", 0.8)] if compare is not None else [])
    series: list[tuple[Axes, FloatArray, FloatArray, str, float, str, str]] = []
    for d, style, alpha in runs:
        by_name = {r.name: r for r in d.robots}
        for ax, r in zip(axes, data.robots, strict=True):
            other = by_name.get(r.name)
            if other is None:
                continue
            # The heading error (crossing zero often) thin and light behind the position's.
            series.append((ax, other.elapsed, other.e_heading, style, alpha * 0.35,
                           "tab:orange", "|θ_d − θ| (rad)"))
            series.append((ax, other.elapsed, np.hypot(other.e_x, other.e_y), style, alpha,
                           "tab:blue", "|e| (m)"))
    floor, top = _log_floor([np.abs(s[2]) for s in series])
    for ax, t, v, style, alpha, color, label in series:
        ax.plot(t, _floored(v, floor), style, color=color, alpha=alpha, label=label,
                lw=1.3 if color == "tab:blue" else 0.6)
    for ax, r in zip(axes, data.robots, strict=True):
        _time_axis(ax)
        ax.set_yscale("log")
        ax.set_ylim(floor, top)
        ax.set_title(data.labels[r.name], fontsize=10, loc="left")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="tab:blue", label="position |e| = |(x_d − x, y_d − y)| (m)"),
               Line2D([], [], color="tab:orange", label="heading |wrap(θ_d − θ)| (rad)")]
    if compare is not None:
        handles += [Line2D([], [], color="0.3", ls="-", label=f"A: {_run_name(data)}"),
                    Line2D([], [], color="0.3", ls="--", label=f"B: {_run_name(compare)}")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8,
               frameon=False)
    fig.suptitle(_title(data, f"tracking errors of A against its slot (ground truth); log "
                              f"scale, values under {floor:.0e} drawn on the floor"),
                 fontsize=10)
    return fig


def _time_axis(ax: Axes) -> None:
    """The error figures' time axis: linear over the first TRANSIENT_WINDOW s (where every
    scenario's start transient lies), logarithmic beyond, so one panel shows the transient and
    the whole run on the same scale for every scenario."""
    ax.set_xscale("symlog", linthresh=TRANSIENT_WINDOW, linscale=1.0)
    ax.set_xlim(left=0.0)


def _run_name(data: PlotData) -> str:
    """The bag's directory name (or the file's), to tell two runs apart."""
    path = data.path
    return path.name if path.is_dir() else f"{path.parent.name}/{path.name}"


def figure_formation(data: PlotData, compare: PlotData | None = None) -> Figure:
    """formation: the outline's edge lengths vs their desired lengths (m), and |error| (m)
    on a log axis over the whole run; ``compare``'s largest error dashed."""
    fig = _new_figure(7.0)
    n = len(data.robots)
    if n < 2:
        _no_data(fig, "one robot: no inter-robot distance")
        fig.suptitle(_title(data, "formation"))
        return fig
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 1.3))
    edges = _edges(data.chains)
    few = len(edges) <= MAX_EDGE_LEGEND
    colors = _colors(len(edges))

    def edge_series(d: PlotData) -> tuple[FloatArray, list[FloatArray], list[FloatArray]]:
        t, xs = _common_grid(d, lambda r: r.x)
        _, ys = _common_grid(d, lambda r: r.y)
        _, xds = _common_grid(d, lambda r: r.xd)
        _, yds = _common_grid(d, lambda r: r.yd)
        actual = [np.hypot(xs[i] - xs[j], ys[i] - ys[j]) for i, j in edges]
        desired = [np.hypot(xds[i] - xds[j], yds[i] - yds[j]) for i, j in edges]
        return t, actual, desired

    t, actual, desired = edge_series(data)
    errors = [a - b for a, b in zip(actual, desired, strict=True)]
    worst = np.nanmax(np.abs(np.array(errors)), axis=0)
    extra: list[tuple[FloatArray, FloatArray, str]] = []
    if compare is not None and [r.name for r in compare.robots] == [r.name for r in data.robots]:
        tc, ac, dc = edge_series(compare)
        extra.append((tc, np.nanmax(np.abs(np.array(ac) - np.array(dc)), axis=0),
                      f"B: {_run_name(compare)}, largest"))
    floor, peak = _log_floor([np.abs(e) for e in errors] + [e[1] for e in extra])
    for (i, j), c, a, d, e in zip(edges, colors, actual, desired, errors, strict=True):
        name = f"{data.labels[data.robots[i].name]}–{data.labels[data.robots[j].name]}"
        top.plot(t, a, "-", color=c, lw=1.6 if few else 0.9, label=name if few else None)
        top.plot(t, d, "--", color="black", lw=0.8, zorder=5)
        bottom.plot(t, _floored(e, floor), color=c, lw=0.9 if few else 0.6,
                    alpha=1.0 if few else 0.6, label=name if few else None)
    if not few:
        bottom.plot(t, _floored(worst, floor), color="black", lw=1.3,
                    label=f"largest over the {len(edges)} edges")
        top.plot([], [], "-", color=colors[len(colors) // 2], lw=0.9,
                 label=f"{len(edges)} neighbour edges (colour: edge)")
    for tc, wc, label in extra:
        bottom.plot(tc, _floored(wc, floor), "--", color="0.2", lw=1.1, label=label)
    top.plot([], [], "--", color="black", lw=0.8, label="desired (slots)")
    desired_values = np.concatenate(desired)
    desired_values = desired_values[np.isfinite(desired_values)]
    if desired_values.size:
        lo, hi = float(desired_values.min()), float(desired_values.max())
        pad = max(0.15 * (hi - lo), 0.05 * hi, 0.02)
        top.set_ylim(max(0.0, lo - pad), hi + pad)
    top.set_ylabel("edge length (m)")
    _time_axis(bottom)
    bottom.set_yscale("log")
    bottom.set_ylim(floor, peak)
    bottom.set_ylabel("|actual − desired| (m)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.suptitle(_title(data, "formation outline: edge lengths (ground truth); error on a log "
                              f"scale, under {floor:.0e} m on the floor"), fontsize=10)
    return fig


# ------------------------------------------------------------------------------ animation


ANIMATION_FORMATS: tuple[str, ...] = (".gif", ".mp4")
"""The animation files :func:`animate_run` writes (by suffix)."""


def animate_run(data: PlotData, path: str | os.PathLike[str], frames: int = 100,
                fps: float = 20.0, dpi: int = 80, progress: StageProgress | None = None) -> Path:
    """Write the formation moving: ``frames`` evenly spaced instants of the run, each with
    the paths so far, the actual and desired outline and the leader, as a GIF (pillow) or an
    MP4 (ffmpeg) by ``path``'s suffix; return the path.

    Raises:
        PlotError: another suffix, frames < 2, fps not positive, MP4 without ffmpeg, or the
            file cannot be written.
    """
    from matplotlib import animation

    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise PlotError(f"{target}: --animate writes .gif or .mp4, not {suffix or 'no suffix'}")
    if frames < 2:
        raise PlotError(f"--frames {frames}: at least 2")
    if not (math.isfinite(fps) and fps > 0):
        raise PlotError(f"--fps {fps}: must be positive")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise PlotError(f"{target}: MP4 needs ffmpeg on PATH; write a .gif instead")
    writer = (animation.PillowWriter(fps=fps) if suffix == ".gif"
              else animation.FFMpegWriter(fps=fps))
    fig, ax = _paths_figure([data], legend_width=0.4)
    grid, xs = _common_grid(data, lambda r: r.x)
    _, ys = _common_grid(data, lambda r: r.y)
    _, xds = _common_grid(data, lambda r: r.xd)
    _, yds = _common_grid(data, lambda r: r.yd)
    colors = _colors(len(data.robots))
    for r, c in zip(data.robots, colors, strict=True):
        ax.plot(r.xd, r.yd, "--", color=c, lw=0.6, alpha=0.5)
    trails = [ax.plot([], [], "-", color=c, lw=2.0, alpha=0.7)[0] for c in colors]
    dots = ax.scatter(xs[:, 0], ys[:, 0], c=colors, s=30, edgecolors="black", zorder=7)
    actual = _draw_outline(ax, data, xs[:, 0], ys[:, 0], "-", "black", 1.5, None, 5)
    desired = _draw_outline(ax, data, xds[:, 0], yds[:, 0], "--", "red", 0.9, None, 6)
    (star,) = ax.plot([], [], "*", color="gold", mec="black", ms=12, zorder=9)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, ha="left", va="top", fontsize=10,
                    bbox={"fc": "white", "ec": "0.6", "alpha": 0.85})
    ax.set_title(_title(data, "formation (black: actual, red dashed: desired; ★ leader)"),
                 fontsize=10)
    instants = np.linspace(0.0, float(grid[-1]), frames)
    tmp = target.with_name(f".{target.name}.tmp{suffix}")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with writer.saving(fig, str(tmp), dpi):
            for n, when in enumerate(instants):
                if progress is not None:
                    progress.stage(f"animation frame {n + 1}/{frames}")
                k = int(np.searchsorted(grid, when, side="left"))
                k = min(k, grid.size - 1)
                for i, line in enumerate(trails):
                    line.set_data(xs[i, :k + 1], ys[i, :k + 1])
                dots.set_offsets(np.column_stack([xs[:, k], ys[:, k]]))
                for lines, px, py in ((actual, xs[:, k], ys[:, k]),
                                      (desired, xds[:, k], yds[:, k])):
                    for line, chain in zip(lines, data.chains, strict=True):
                        line.set_data(px[chain], py[chain])
                star.set_data([xs[data.leader, k]], [ys[data.leader, k]])
                clock.set_text(f"t = {grid[k]:.2f} s")
                writer.grab_frame()
        os.replace(tmp, target)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise PlotError(f"{target}: cannot write ({err.strerror or err})") from None
    return target


def _speed_reference(data: PlotData, r: RobotRun) -> tuple[FloatArray, str]:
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
    fig = _new_figure(max(FIGSIZE[1], min(2.1 * n, ROWS_HEIGHT) + 1.0))
    if all(r.wheel_speed is None for r in data.robots):
        _no_data(fig, "no /<robot>/joint_states in this bag: no measured wheel speeds")
        fig.suptitle(_title(data, "wheel speeds"))
        return fig
    with_eta = [r.has_speed_ref for r in data.robots]
    reference = "η_d" if all(with_eta) else "slot ideal" if not any(with_eta) else "reference"
    compact = n > COMPACT_ROWS
    unit = " (rad/s)" if compact else ""
    axes = _columns(fig, n, f"measured (solid) and {reference} (dashed){unit}")
    zoom = _Zoom(split, data.duration)
    wheel_colors = ("tab:blue", "tab:orange")
    ref_colors = ("navy", "saddlebrown")
    for i, r in enumerate(data.robots):
        ax, dax = axes[i]
        ref, name = _speed_reference(data, r)
        for j, wheel in enumerate(("right", "left")):
            if r.wheel_speed is not None:
                ax.plot(r.elapsed, r.wheel_speed[:, j], "-", color=wheel_colors[j], lw=2.2,
                        alpha=0.6, label=f"{wheel} measured")
                zoom.plot((None, dax), r.elapsed, r.wheel_speed[:, j] - ref[:, j],
                          color=wheel_colors[j], label=f"{wheel} measured − {name}")
            ax.plot(r.elapsed, ref[:, j], "--", color=ref_colors[j], lw=1.0,
                    label=f"{wheel} {name}")
        ax.set_ylabel(data.labels[r.name] if compact else
                      f"{data.labels[r.name]}\nwheel speed (rad/s)")
        dax.set_ylabel("" if compact else f"measured − {name} (rad/s)")
        if r.wheel_speed is None:
            dax.text(0.5, 0.5, "not recorded", ha="center", transform=dax.transAxes)
        _sci(dax)
        dax.axhline(0.0, color="0.5", lw=0.6)
    zoom.finish(_right_title(axes), f"measured − {reference}{unit}, {split.transient:.2f} – "
                                    f"{data.duration:.1f} s")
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
    fig = _new_figure(max(FIGSIZE[1], min(2.1 * n, ROWS_HEIGHT) + 0.8))
    if all(r.torque is None for r in data.robots):
        _no_data(fig, "no /<robot>/wheel_torque_cmd in this bag: no commanded torques")
        fig.suptitle(_title(data, "commanded wheel torques"))
        return fig
    axes = _transient_columns(fig, n, split)
    zoom = _Zoom(split, data.duration)
    wheel_colors = ("tab:blue", "tab:orange")
    for i, r in enumerate(data.robots):
        axes[i, 0].set_ylabel(data.labels[r.name] if n > COMPACT_ROWS else
                              f"{data.labels[r.name]}\ntorque (N m)")
        if r.torque is None:
            axes[i, 0].text(0.5, 0.5, "not recorded", ha="center", transform=axes[i, 0].transAxes)
            continue
        for j, wheel in enumerate(("right", "left")):
            zoom.plot((axes[i, 0], axes[i, 1]), r.elapsed, r.torque[:, j], color=wheel_colors[j],
                      label=f"τ_{wheel[0]} ({wheel} wheel)")
    zoom.finish(_right_title(axes), _rest_title(data, split))
    _robot_legend(fig, axes[0, 0])
    fig.suptitle(_title(data, "commanded wheel torques (wheel_torque_cmd, N m)"))
    return fig



# ---------------------------------------------------------------------------------- output


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise PlotError(f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PlotError(f"{out}: cannot create the output directory ({err.strerror})") from None




def _save(fig: Figure, target: Path, fmt: str, dpi: int) -> None:
    """Write ``fig`` to ``target`` through a temporary name (no date in PDF/SVG metadata,
    so the same run writes the same file)."""
    metadata: dict[str, Any] = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt,
                                                                                          {})
    tmp = target.with_name(f".{target.name}.tmp")
    try:
        fig.savefig(tmp, format=fmt, dpi=dpi, metadata=metadata)
        os.replace(tmp, target)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise PlotError(f"{target}: cannot write ({err.strerror})") from None


def _check_output(fmt: str, dpi: int) -> None:
    if fmt not in FORMATS:
        raise PlotError(f"--format {fmt}: choose one of {', '.join(FORMATS)}")
    if not (isinstance(dpi, int) and 10 <= dpi <= 1200):
        raise PlotError(f"--dpi {dpi}: must be an integer from 10 to 1200")


def write_figures(
    data: PlotData, out: str | os.PathLike[str], progress: StageProgress | None = None,
    fmt: str = "png", dpi: int = DPI, compare: PlotData | None = None,
) -> list[Path]:
    """Write the five figures of ``data`` into directory ``out`` as ``fmt`` (png, pdf, svg)
    at ``dpi``, ``compare`` overlaid where the figure can; return their paths.

    Raises:
        PlotError: a bad format or dpi; ``out`` is a file or cannot be created or written.
    """
    _check_output(fmt, dpi)
    out_dir = Path(out)
    _prepare_out(out_dir)
    split = split_run(data)
    makers: dict[str, Callable[[], Figure]] = {
        "paths": lambda: figure_paths(data, compare),
        "tracking_errors": lambda: figure_tracking_errors(data, compare),
        "wheel_speeds": lambda: figure_wheel_speeds(data, split),
        "torques": lambda: figure_torques(data, split),
        "formation": lambda: figure_formation(data, compare),
    }
    written = []
    for name, file in zip(FIGURE_NAMES, figure_files(fmt), strict=True):
        if progress is not None:
            progress.stage(f"drawing {file}")
        _save(makers[name](), out_dir / file, fmt, dpi)
        written.append(out_dir / file)
    return written


def plot_run(
    run: RunData,
    out: str | os.PathLike[str],
    *,
    fmt: str = "png",
    dpi: int = DPI,
    compare: RunData | None = None,
    wheel_radius: float | None = None,
    half_axle: float | None = None,
    progress: StageProgress | None = None,
) -> list[Path]:
    """Write the five figures of a run (read once with :func:`~ddmr_formation_ros.bag.reader.
    read_run`) into ``out``; return the written paths.

    Raises:
        BagError: no robot in the run.
        PlotError: bad output directory, format, dpi or geometry values.
    """
    data = plot_data(run, wheel_radius, half_axle)
    other = None if compare is None else plot_data(compare, wheel_radius, half_axle)
    return write_figures(data, out, progress, fmt, dpi, other)


def plot_bag(
    bag: str | os.PathLike[str],
    out: str | os.PathLike[str],
    show_progress: bool = True,
    wheel_radius: float | None = None,
    half_axle: float | None = None,
    *,
    fmt: str = "png",
    dpi: int = DPI,
    compare: str | os.PathLike[str] | None = None,
    animate: str | os.PathLike[str] | None = None,
    frames: int = 100,
    fps: float = 20.0,
) -> list[Path]:
    """Read the bag (and ``compare``, a second bag to overlay) once and write its five
    figures into ``out``, and with ``animate`` the animation file; return the written paths.

    A status line appears on stderr only when the job takes more than a second.

    Raises:
        BagError: not a readable bag, or no robot in it.
        PlotError: bad output directory, format, dpi, animation options or geometry values.
    """
    out_dir = Path(out)
    _check_output(fmt, dpi)
    if out_dir.exists() and not out_dir.is_dir():  # refuse before the (slow) read
        raise PlotError(f"{out_dir}: exists and is not a directory")
    progress = StageProgress("plot", show_progress)
    try:
        progress.stage(f"reading {bag}")
        run = read_run(Path(bag))
        other = None
        if compare is not None:
            progress.stage(f"reading {compare}")
            other = read_run(Path(compare))
        data = plot_data(run, wheel_radius, half_axle)
        other = None if other is None else plot_data(other, wheel_radius, half_axle)
        written = write_figures(data, out_dir, progress, fmt, dpi, other)
        if animate is not None:
            written.append(animate_run(data, animate, frames, fps, progress=progress))
        return written
    finally:
        progress.done()
