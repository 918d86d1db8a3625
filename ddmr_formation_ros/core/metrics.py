"""Tracking and formation metrics (docs/model.md section 4), from ground truth only.

For robot i at every control step: e_x = x_d - x, e_y = y_d - y of the axle midpoint A against
its slot, and the heading error wrap(theta_d - theta). MSE over the whole run from t = 0 (every
sample counts once). Arrays are numpy, shape (K,) over the K samples; lengths in m, time in s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

PRECISION_LENGTH = 1e-12
"""Lengths below this (m) are rounding, not error: the tables print them as ``<1e-12``.

A position is a double of at most ~10 m here (the figure-eight's reach), so one rounding of it,
or of the difference x_d - x, is eps * 10 m = 2.2e-15 m (eps = 2.2e-16); the undisturbed
circle, whose controller has the plant's exact model, ends at 2e-15 .. 2e-14 m, that rounding
carried through the integrator. The floor keeps a margin of about 500 over it (rounding
that accumulates over the ~10^4 steps of a run as a random walk grows by sqrt(10^4) = 100),
and stays far below every error the model makes (the undisturbed figure-eight's steady
error is 1e-9 m). ``--json`` keeps the numbers."""

PRECISION_MSE = PRECISION_LENGTH**2
"""Mean squared errors below this (m^2) are rounding: ``<1e-24`` in the tables."""

SETTLING_FRACTION = 0.02
"""The settling band's share of the run's peak |e| (the textbook 2 % band)."""

SETTLING_STEADY_FACTOR = 5.0
"""The settling band is at least this many times the run's steady level: the median of |e|
over the run's second half. Friction and measurement noise hold the error at a level of its
own (on the disturbed scenarios 2 .. 3 % of the start peak, peaks up to 2.8 times the
median); above that level a start transient is over, however often the noise crosses a
band below it."""

SETTLING_GROWTH = 2.0
"""An error whose second-half median exceeds its first-half median by this factor, with no
transient above its steady level, grows: it never settles (settling time None)."""

RECOVERY_BAND = 0.01
"""The formation's edge-length error under which it counts as recovered from a push (m)."""

SMOOTH_AFTER = 1.0
"""Start of the window of the effort and smoothness figures (s after the first sample): they
describe how the robot moves once under way, not the start from rest (whose torque kick is
what the whole-run MSE is about)."""

SETTLED_AFTER = 5.0
"""Start of the "after settling" window (s after the first sample) of mse_x/y_settled.

A fixed time, the same for every run and robot, rather than each robot's settling time (so
every run's figure averages over the same samples). With either gain set every closed-loop
mode has decayed by then: the loop's slowest pole decays at about 27 rad/s (lockstep gains;
22 rad/s with the real-time ones) and the heading's zero dynamics at v / l >= 2.3 1/s (the
circle's slowest slot, 0.117 m/s, with l = 0.05 m), i.e. by e^-11 or more in 5 s."""


@dataclass(frozen=True, slots=True)
class RobotMetrics:
    """One robot's tracking figures.

    Attributes:
        mse_x, mse_y: mean of e_x^2, e_y^2 over the whole run from t = 0 (m^2).
        rmse: sqrt(mean(e_x^2 + e_y^2)) (m).
        max_abs_error: max |e| = max sqrt(e_x^2 + e_y^2) (m).
        settling_time: first time after which |e| stays in the settling band (s, counted
            from the first sample; see :func:`settling_time`); None if it never does.
        rms_heading_error, max_heading_error: of wrap(theta_d - theta) (rad).
        samples: number of samples K.
        mse_x_settled, mse_y_settled: mean of e_x^2, e_y^2 over the samples at least
            SETTLED_AFTER after the first (m^2); NaN (null in JSON) if there is none. They
            leave out the start-from-rest transient; mse_x, mse_y are unchanged by them.
    """

    mse_x: float
    mse_y: float
    rmse: float
    max_abs_error: float
    settling_time: float | None
    rms_heading_error: float
    max_heading_error: float
    samples: int
    mse_x_settled: float = math.nan
    mse_y_settled: float = math.nan
    torque_rms: float = math.nan
    torque_change_rms: float = math.nan
    torque_flip_fraction: float = math.nan
    yaw_rate_error_std: float = math.nan
    yaw_rate_error_max: float = math.nan
    wheel_speed_error_rms: float = math.nan
    min_wheel_speed: float = math.nan


EFFORT_FIELDS = ("torque_rms", "torque_change_rms", "torque_flip_fraction",
                 "yaw_rate_error_std", "yaw_rate_error_max", "wheel_speed_error_rms",
                 "min_wheel_speed")
"""The effort and smoothness fields of RobotMetrics (samples from SMOOTH_AFTER on; NaN, null in
JSON, when the run lacks what they need):

* torque_rms: RMS of the commanded wheel torques, both wheels (N m);
* torque_change_rms: RMS of the step-to-step change tau_k - tau_(k-1), both wheels (N m);
* torque_flip_fraction: share of steps where that change reverses its sign from the step
  before (0..1; about 2/3 for white noise, 1 for a period-2 oscillation, small when smooth);
* yaw_rate_error_std, yaw_rate_error_max: std and max |.| of omega - omega_d, the true yaw
  rate (ground truth twist) against the slot's (reference) (rad/s);
* wheel_speed_error_rms: RMS of eta - eta_d, the measured wheel speeds (joint_states)
  against the controller's own wheel-speed reference (wheel_torque_cmd velocity) (rad/s);
* min_wheel_speed: the smallest measured wheel speed of either wheel (rad/s; < 0: a wheel
  ran backwards)."""


def effort_figures(
    t: np.ndarray,
    torque: np.ndarray | None = None,
    yaw_rate: np.ndarray | None = None,
    yaw_rate_d: np.ndarray | None = None,
    wheel_speed: np.ndarray | None = None,
    speed_ref: np.ndarray | None = None,
    after: float = SMOOTH_AFTER,
) -> dict[str, float]:
    """The EFFORT_FIELDS of one robot, from samples aligned with ``t`` (s, shape (K,)).

    torque, wheel_speed, speed_ref: [right, left] per sample, shape (K, 2) (N m, rad/s,
    rad/s); yaw_rate, yaw_rate_d: shape (K,) (rad/s). Any of them may be None (its figures
    are NaN); rows with a NaN are left out of the figures that use them. Only samples at
    least ``after`` seconds after the first count.
    """
    nan = math.nan
    out = dict.fromkeys(EFFORT_FIELDS, nan)
    if t.size == 0:
        return out
    late = (t - t[0]) >= after
    if torque is not None:
        tau = torque[late]
        tau = tau[np.isfinite(tau).all(axis=1)]
        if tau.size:
            out["torque_rms"] = float(np.sqrt(np.mean(tau * tau)))
        if len(tau) > 1:
            d = np.diff(tau, axis=0)
            out["torque_change_rms"] = float(np.sqrt(np.mean(d * d)))
        if len(tau) > 2:
            d = np.diff(tau, axis=0)
            prod = d[1:] * d[:-1]
            out["torque_flip_fraction"] = float(np.mean(prod < 0.0))
    if yaw_rate is not None and yaw_rate_d is not None:
        dw = (yaw_rate - yaw_rate_d)[late]
        dw = dw[np.isfinite(dw)]
        if dw.size:
            out["yaw_rate_error_std"] = float(np.std(dw))
            out["yaw_rate_error_max"] = float(np.max(np.abs(dw)))
    if wheel_speed is not None:
        ws = wheel_speed[late]
        ws = ws[np.isfinite(ws).all(axis=1)]
        if ws.size:
            out["min_wheel_speed"] = float(np.min(ws))
        if speed_ref is not None:
            de = (wheel_speed - speed_ref)[late]
            de = de[np.isfinite(de).all(axis=1)]
            if de.size:
                out["wheel_speed_error_rms"] = float(np.sqrt(np.mean(de * de)))
    return out


@dataclass(frozen=True, slots=True)
class EdgeMetrics:
    """One inter-robot distance against its desired length: RMS and max |error| (m)."""

    a: str
    b: str
    rms_error: float
    max_error: float


@dataclass(frozen=True, slots=True)
class Metrics:
    """All robots' tracking metrics and the formation's shape error."""

    robots: dict[str, RobotMetrics]
    edges: list[EdgeMetrics]

    @property
    def max_edge_error(self) -> float:
        """Largest edge-length error over all edges and samples (m)."""
        return max((e.max_error for e in self.edges), default=0.0)

    @property
    def rms_edge_error(self) -> float:
        """RMS edge-length error over all edges and samples (m)."""
        if not self.edges:
            return 0.0
        return math.sqrt(sum(e.rms_error**2 for e in self.edges) / len(self.edges))

    def to_json(self) -> dict:
        """The JSON shape of docs/interfaces.md: {'robots': {name: {...}}, 'formation': ...}.

        A value that is not a finite number (a robot without samples) is null.
        """
        return finite_or_null({
            "robots": {name: asdict(m) for name, m in self.robots.items()},
            "formation": {
                "max_edge_error": self.max_edge_error,
                "rms_edge_error": self.rms_edge_error,
                "edges": [asdict(e) for e in self.edges],
            },
        })


def finite_or_null(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON has neither)."""
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite_or_null(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi) (rad)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def tracking_errors(x: np.ndarray, y: np.ndarray, xd: np.ndarray, yd: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's tracking errors e_x = x_d - x, e_y = y_d - y of the axle midpoint A
    against its slot, in the world frame (m); arrays of shape (K,)."""
    return xd - x, yd - y


def stays_below(t: np.ndarray, err: np.ndarray, band: float) -> float | None:
    """First time after which err stays below band (s): t[0] if always inside, None if the
    last sample is not below it (``err >= band`` counts as outside)."""
    outside = np.nonzero(err >= band)[0]
    if outside.size == 0:
        return float(t[0]) if t.size else 0.0
    last = outside[-1]
    if last + 1 >= t.size:
        return None
    return float(t[last + 1])


def settling_band(t: np.ndarray, err: np.ndarray) -> float:
    """The band |e| settles into (m): the largest of SETTLING_FRACTION of the peak, the
    SETTLING_STEADY_FACTOR times the steady level (median over the second half of ``t``) and
    PRECISION_LENGTH. t: sample times (s), increasing; err: |e| at them (m), finite."""
    late = t >= t[0] + 0.5 * (t[-1] - t[0])
    steady = float(np.median(err[late]))
    return max(SETTLING_FRACTION * float(np.max(err)), SETTLING_STEADY_FACTOR * steady,
               PRECISION_LENGTH)


def settling_time(t: np.ndarray, err: np.ndarray) -> float | None:
    """When the transient of a position error |e| is over (s, on the clock of ``t``).

    The first time after which ``err`` stays below :func:`settling_band`: 2 % of the run's
    peak, or its steady level when noise or friction holds the error above that. t[0]
    when the error never reaches the band: no transient above the steady level (noise only,
    or only rounding: a peak under PRECISION_LENGTH). None when it never settles: the last
    sample is outside the band, or, with no transient, the error grows (the second half's
    median over SETTLING_GROWTH times the first half's). Non-finite samples are left out.

    t: sample times (s), increasing; err: |e| at them (m), both shape (K,).
    """
    t, err = np.asarray(t, dtype=float), np.asarray(err, dtype=float)
    keep = np.isfinite(err)
    t, err = t[keep], err[keep]
    if t.size == 0:
        return None
    band = settling_band(t, err)
    settle = stays_below(t, err, band)
    if settle == t[0] and float(np.max(err)) >= PRECISION_LENGTH:
        mid = t[0] + 0.5 * (t[-1] - t[0])
        early, late = err[t < mid], err[t >= mid]
        if early.size and np.median(late) > SETTLING_GROWTH * np.median(early):
            return None
    return settle


def robot_metrics(
    t: np.ndarray,
    x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
    xd: np.ndarray, yd: np.ndarray, thd: np.ndarray,
    settled_after: float = SETTLED_AFTER,
    **effort: np.ndarray | None,
) -> RobotMetrics:
    """Tracking metrics of one robot from aligned samples, shape (K,) each.

    ``settled_after`` (s, counted from the first sample) starts the window of the
    mse_x_settled, mse_y_settled figures. ``effort``: the arrays of :func:`effort_figures`
    (torque, yaw_rate, yaw_rate_d, wheel_speed, speed_ref), aligned with ``t``; the effort
    fields are NaN without them.
    """
    if t.size == 0:  # no sample: nothing measured (NaN, and null in JSON)
        nan = math.nan
        return RobotMetrics(nan, nan, nan, nan, None, nan, nan, 0)
    ex, ey = tracking_errors(x, y, xd, yd)
    e = np.hypot(ex, ey)
    eh = np.abs(wrap_angle(thd - yaw))
    late = (t - t[0]) >= settled_after
    settled = late.any()
    return RobotMetrics(
        mse_x=float(np.mean(ex * ex)),
        mse_y=float(np.mean(ey * ey)),
        rmse=float(np.sqrt(np.mean(ex * ex + ey * ey))),
        max_abs_error=float(np.max(e)),
        settling_time=settling_time(t - t[0], e),
        rms_heading_error=float(np.sqrt(np.mean(eh * eh))),
        max_heading_error=float(np.max(eh)),
        samples=int(t.size),
        mse_x_settled=float(np.mean(ex[late] ** 2)) if settled else math.nan,
        mse_y_settled=float(np.mean(ey[late] ** 2)) if settled else math.nan,
        **effort_figures(t, **effort),
    )


def edge_errors(
    actual: np.ndarray, desired: np.ndarray
) -> tuple[list[tuple[int, int]], np.ndarray]:
    """Every pair's distance error |(|p_i - p_j|) - (|p_i,d - p_j,d|)| at every sample (m).

    ``actual`` and ``desired`` have shape (N, K, 2) (m). Returns the pairs (i, j), i < j, and
    the errors, shape (pairs, K). The desired length of an edge is the distance between the
    two slots at the same sample, so a formation that changes size over time is measured
    against its own schedule.
    """
    n = actual.shape[0]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    errors = np.array([
        np.abs(np.linalg.norm(actual[i] - actual[j], axis=-1)
               - np.linalg.norm(desired[i] - desired[j], axis=-1))
        for i, j in pairs
    ]).reshape(len(pairs), actual.shape[1])
    return pairs, errors


def edge_metrics(
    names: list[str], actual: np.ndarray, desired: np.ndarray
) -> list[EdgeMetrics]:
    """Every pair's RMS and max distance error (see :func:`edge_errors`; shapes (N, K, 2))."""
    pairs, errors = edge_errors(actual, desired)
    return [
        EdgeMetrics(names[i], names[j], float(np.sqrt(np.mean(err**2))), float(np.max(err)))
        for (i, j), err in zip(pairs, errors, strict=True)
    ]


EFFORT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("torque_rms", "torque RMS (N m)"),
    ("torque_change_rms", "d torque RMS (N m)"),
    ("yaw_rate_error_std", "std w-w_d (rad/s)"),
    ("yaw_rate_error_max", "max |w-w_d| (rad/s)"),
    ("wheel_speed_error_rms", "RMS eta-eta_d (rad/s)"),
    ("rms_heading_error", "RMS heading (rad)"),
    ("min_wheel_speed", "min eta (rad/s)"),
)
"""The effort block of :func:`format_table` and of REPORT.md: (RobotMetrics field, header
with unit). All but the heading error count from SMOOTH_AFTER on (see EFFORT_FIELDS); the
heading error is the whole run's."""


def format_value(value: float | None) -> str:
    """A figure as the tables print it: 4 significant digits, '-' when missing or NaN."""
    return "-" if value is None or not math.isfinite(value) else f"{value:.4g}"


def format_figure(value: float | None, floor: float, spec: str = ".4e") -> str:
    """A length or MSE as the tables print it: ``format(value, spec)``, '-' when missing or
    NaN, ``<floor`` (e.g. ``<1e-24``) when its magnitude is below ``floor``, the precision
    floor of its unit (PRECISION_LENGTH, PRECISION_MSE): rounding, not a figure."""
    if value is None or not math.isfinite(value):
        return "-"
    return f"<{floor:.0e}" if abs(value) < floor else format(value, spec)


def format_mse(value: float | None, spec: str = ".4e") -> str:
    """An MSE (m^2) for a table: :func:`format_figure` with PRECISION_MSE."""
    return format_figure(value, PRECISION_MSE, spec)


def format_length(value: float | None, spec: str = ".4e") -> str:
    """A length (m) for a table: :func:`format_figure` with PRECISION_LENGTH."""
    return format_figure(value, PRECISION_LENGTH, spec)


def format_settling(value: float | None) -> str:
    """A settling or recovery time (s) for a table: 2 decimals, 'never' for None or NaN."""
    return "never" if value is None or not math.isfinite(value) else f"{value:.2f}"


def format_table(m: Metrics) -> str:
    """A plain-text table: one row per robot, a second block per robot with the effort and
    smoothness figures (EFFORT_COLUMNS), then the formation's edge errors.

    The last two columns of the first block are mse_x_settled, mse_y_settled (after
    SETTLED_AFTER s; '-' when the run is shorter); '-' in the effort block: not in the bag.
    MSEs and lengths below their precision floor print as ``<1e-24``, ``<1e-12``.
    """
    after = f">{SETTLED_AFTER:g}s"
    head = (f"{'robot':<10} {'MSE e_x (m^2)':>14} {'MSE e_y (m^2)':>14} {'RMSE (m)':>11} "
            f"{'max |e| (m)':>11} {'settling (s)':>12} {'MSE e_x ' + after:>14} "
            f"{'MSE e_y ' + after:>14}")
    lines = [head, "-" * len(head)]
    for name, r in m.robots.items():
        mses = [f"{format_mse(v):>14}" for v in (r.mse_x, r.mse_y)]
        late = [f"{format_mse(v):>14}" for v in (r.mse_x_settled, r.mse_y_settled)]
        lines.append(
            f"{name:<10} {mses[0]} {mses[1]} {format_length(r.rmse, '.3e'):>11} "
            f"{format_length(r.max_abs_error, '.3e'):>11} "
            f"{format_settling(r.settling_time):>12} {late[0]} {late[1]}"
        )
    lines += ["", f"effort (after {SMOOTH_AFTER:g} s)"]
    head = " ".join([f"{'robot':<10}"] + [label for _, label in EFFORT_COLUMNS])
    lines += [head, "-" * len(head)]
    for name, r in m.robots.items():
        cells = [f"{format_value(getattr(r, key)):>{len(label)}}" for key, label in EFFORT_COLUMNS]
        lines.append(" ".join([f"{name:<10}", *cells]))
    if m.edges:
        lines.append("")
        lines.append(f"{'edge':<20} {'RMS error (m)':>14} {'max error (m)':>14}")
        rows = [(f"{e.a}-{e.b}", e.rms_error, e.max_error) for e in m.edges]
        rows.append(("formation", m.rms_edge_error, m.max_edge_error))
        for label, rms, worst in rows:
            lines.append(f"{label:<20} {format_length(rms, '.3e'):>14} "
                         f"{format_length(worst, '.3e'):>14}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- comparison

COMPARED: tuple[tuple[str, str], ...] = (
    ("mse_x", "MSE e_x (m^2)"),
    ("mse_y", "MSE e_y (m^2)"),
    ("rmse", "RMSE (m)"),
    ("max_abs_error", "max |e| (m)"),
    ("settling_time", "settling (s)"),
    ("rms_heading_error", "RMS heading (rad)"),
    ("max_heading_error", "max heading (rad)"),
    ("torque_rms", "torque RMS (N m)"),
    ("torque_change_rms", "d torque RMS (N m)"),
    ("torque_flip_fraction", "torque flips"),
    ("yaw_rate_error_std", "std w-w_d (rad/s)"),
    ("yaw_rate_error_max", "max w-w_d (rad/s)"),
    ("wheel_speed_error_rms", "eta-eta_d (rad/s)"),
    ("min_wheel_speed", "min eta (rad/s)"),
)
"""Per-robot figures a comparison shows: (RobotMetrics field, label with unit)."""


def ratio(a: float | None, b: float | None) -> float | None:
    """b / a, the second run against the first: None (shown as '-', null in JSON) when either
    is missing or not finite, or a is 0 (0/0 says nothing either)."""
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or a == 0.0:
        return None
    return b / a


def _edge_key(e: EdgeMetrics) -> str:
    return f"{e.a}-{e.b}"


def compare_json(a: Metrics, b: Metrics, label_a: str, label_b: str) -> dict:
    """Both runs in the JSON shape of :meth:`Metrics.to_json` (under 'a' and 'b', each with
    its 'bag') and the ratios b / a of every figure under 'ratio' (null where undefined;
    robots and edges only in one run are left out of 'ratio')."""
    robots = {}
    for name in (n for n in a.robots if n in b.robots):
        ra, rb = asdict(a.robots[name]), asdict(b.robots[name])
        robots[name] = {key: ratio(ra[key], rb[key]) for key, _ in COMPARED}
    edges_b = {_edge_key(e): e for e in b.edges}
    edges = {}
    for e in a.edges:
        if (other := edges_b.get(_edge_key(e))) is not None:
            edges[_edge_key(e)] = {"rms_error": ratio(e.rms_error, other.rms_error),
                                   "max_error": ratio(e.max_error, other.max_error)}
    return finite_or_null({
        "a": {"bag": label_a, **a.to_json()},
        "b": {"bag": label_b, **b.to_json()},
        "ratio": {
            "robots": robots,
            "formation": {
                "max_edge_error": ratio(a.max_edge_error, b.max_edge_error),
                "rms_edge_error": ratio(a.rms_edge_error, b.rms_edge_error),
                "edges": edges,
            },
        },
    })


_FLOORS = {"mse_x": PRECISION_MSE, "mse_y": PRECISION_MSE, "rmse": PRECISION_LENGTH,
           "max_abs_error": PRECISION_LENGTH, "rms_error": PRECISION_LENGTH,
           "max_error": PRECISION_LENGTH}
"""The comparison's figures that have a precision floor, and the floor."""


def _cell(value: float | None, key: str) -> str:
    if key == "settling_time":
        return "-" if value is not None and math.isnan(value) else format_settling(value)
    return format_figure(value, _FLOORS.get(key, 0.0))


def _ratio_cell(a: float | None, b: float | None, key: str) -> str:
    """B/A as the comparison prints it: '-' when undefined or both are below the floor."""
    floor = _FLOORS.get(key, 0.0)
    if floor and all(v is not None and math.isfinite(v) and abs(v) < floor for v in (a, b)):
        return "-"
    value = ratio(a, b)
    return "-" if value is None else f"{value:.3g}"


def format_comparison(a: Metrics, b: Metrics, label_a: str, label_b: str) -> str:
    """Two runs side by side: per robot and figure the value of A, of B, and B/A; then the
    formation's edge errors the same way. Robots in one run only show '-' for the other."""
    lines = [f"A: {label_a}", f"B: {label_b}", ""]
    head = f"{'robot':<10} {'metric':<18} {'A':>12} {'B':>12} {'B/A':>9}"
    lines += [head, "-" * len(head)]
    names = list(a.robots) + [n for n in b.robots if n not in a.robots]
    for name in names:
        ra, rb = a.robots.get(name), b.robots.get(name)
        for key, label in COMPARED:
            va = getattr(ra, key) if ra is not None else math.nan
            vb = getattr(rb, key) if rb is not None else math.nan
            lines.append(
                f"{name:<10} {label:<18} {_cell(va, key):>12} {_cell(vb, key):>12} "
                f"{_ratio_cell(va, vb, key):>9}"
            )
    edges_b = {_edge_key(e): e for e in b.edges}
    keys = [_edge_key(e) for e in a.edges] + [k for k in edges_b if k not in
                                              {_edge_key(e) for e in a.edges}]
    if keys:
        edges_a = {_edge_key(e): e for e in a.edges}
        lines += ["", f"{'edge':<20} {'metric':<8} {'A':>12} {'B':>12} {'B/A':>9}"]
        rows = [(k, edges_a.get(k), edges_b.get(k)) for k in keys]
        for k, ea, eb in rows:
            for field, label in (("rms_error", "RMS (m)"), ("max_error", "max (m)")):
                va = getattr(ea, field) if ea is not None else math.nan
                vb = getattr(eb, field) if eb is not None else math.nan
                lines.append(f"{k:<20} {label:<8} {_cell(va, field):>12} {_cell(vb, field):>12} "
                             f"{_ratio_cell(va, vb, field):>9}")
        for label, va, vb in (("RMS (m)", a.rms_edge_error, b.rms_edge_error),
                              ("max (m)", a.max_edge_error, b.max_edge_error)):
            lines.append(f"{'formation':<20} {label:<8} {_cell(va, 'rms_error'):>12} "
                         f"{_cell(vb, 'rms_error'):>12} {_ratio_cell(va, vb, 'rms_error'):>9}")
    return "\n".join(lines)


def recovery_time(
    t: np.ndarray, err: np.ndarray, start: float, band: float = RECOVERY_BAND
) -> float | None:
    """Time from a disturbance at ``start`` until err stays below band for good (s).

    t: sample times (s), increasing; err: the error at those samples (m), e.g. the largest
    edge-length error of the formation at each sample. Counts only samples at or after start:
    0.0 if err is below band at every one of them, None if the last sample is outside the band
    (or there is no sample after start).
    """
    t, err = np.asarray(t, dtype=float), np.asarray(err, dtype=float)
    after = t >= start
    if not np.any(after):
        return None
    if not np.any(err[after] >= band):
        return 0.0
    settle = stays_below(t[after], err[after], band)
    return None if settle is None else settle - start
