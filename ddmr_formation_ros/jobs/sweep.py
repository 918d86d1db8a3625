"""Monte Carlo and parameter sweeps: every combination of seed and grid values through the
offline core, on one machine or a Dask cluster.

A sweep is a :class:`SweepPlan`: a scenario, a run duration, the seeds (``noise.seed``) and a
grid of further parameters by their full names. Its runs (:meth:`SweepPlan.runs`) come in a
fixed order, grid point by grid point and seed by seed, each with a run id derived from its
parameters only, so a run gives the same rows wherever, whenever and however often it runs.

:func:`execute` runs them, in this process or on a ``distributed.Client``, and writes each
finished run's rows to ``DIR/parts/<run id>.json`` (atomically: a part is whole or absent);
``resume=True`` skips the run ids whose part is there. At the end ``DIR/runs.csv`` is assembled
from the parts in the plan's order, and ``DIR/summary.json`` (:func:`summarize`), its table
``DIR/summary.md`` (:func:`summary_markdown`) and the figures (:func:`plot`) are made from it.
Nothing here imports rclpy.

A list-valued parameter (``controller.outer_gain`` [kx, ky]) takes lists as grid values, and a
scalar is broadcast to the parameter's length (:func:`broadcast`: 20 gives [20.0, 20.0]).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.metrics import Metrics, edge_metrics, finite_or_null
from ..progress import RunProgress
from ..settings import DOUBLES, SPECS, STRINGS, load_settings

SEED = "noise.seed"
DURATION = "scenario.duration"

METRIC_COLUMNS: tuple[str, ...] = (
    "mse_x", "mse_y", "max_abs_error", "rmse", "settling_time", "rms_heading_error",
    "max_edge_error", "rms_edge_error", "torque_change_rms", "yaw_rate_error_std",
)
"""The figures of a row: the robot's core.metrics.RobotMetrics fields and the formation's
largest and RMS edge-length error (m; the same for every robot of a run)."""

RETRIES = 3
"""How often a run that raised is tried again (a lost worker's runs are rescheduled by the
scheduler anyway)."""


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id, place in the plan and parameter overrides."""

    run_id: str
    index: int
    scenario: str
    overrides: Mapping[str, Any]
    bag: str | None = None


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """What a sweep runs.

    scenario: a shipped scenario name; seeds: values of noise.seed; grid: parameter name to
    the values it takes (in order); duration: scenario.duration of every run (s; None: the
    scenario's own); bags: also write one bag per run; fixed: further overrides every run
    shares (e.g. ``scenario.time_mode``), not columns of runs.csv.
    """

    scenario: str
    seeds: tuple[int, ...]
    grid: Mapping[str, tuple[Any, ...]] = dataclasses.field(default_factory=dict)
    duration: float | None = None
    bags: bool = False
    fixed: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def parameters(self) -> tuple[str, ...]:
        """The swept parameters' full names, in the grid's order."""
        return tuple(self.grid)

    def grid_points(self) -> list[dict[str, Any]]:
        """Every combination of the grid's values (one empty point without a grid)."""
        names = self.parameters
        return [dict(zip(names, values, strict=True))
                for values in itertools.product(*self.grid.values())]

    def base_overrides(self) -> dict[str, Any]:
        """The overrides every run shares (``fixed`` and the duration, if given)."""
        return {**self.fixed, **({} if self.duration is None else {DURATION: self.duration})}

    def runs(self, out: Path | None = None) -> list[RunSpec]:
        """Every run, grid point by grid point and seed by seed; with ``out`` and bags, each
        run's bag is ``out/bags/<run id>``."""
        specs = []
        for point in self.grid_points():
            for seed in self.seeds:
                overrides = {**self.base_overrides(), **point, SEED: seed}
                rid = run_id(self.scenario, overrides)
                bag = str(out / "bags" / rid) if self.bags and out is not None else None
                specs.append(RunSpec(rid, len(specs), self.scenario, overrides, bag))
        return specs

    def validate(self) -> None:
        """Load the settings of every grid point (and every seed): the first bad value raises
        ParameterError (a one-line message naming the parameter)."""
        for point in self.grid_points():
            load_settings(self.scenario, overrides={**self.base_overrides(), **point})
        for seed in self.seeds:
            load_settings(self.scenario, overrides={**self.base_overrides(), SEED: seed})

    def columns(self) -> list[str]:
        """The header of runs.csv."""
        return ["scenario", "seed", *self.parameters, "robot", *METRIC_COLUMNS]


def broadcast(name: str, value: Any) -> Any:
    """A grid value of parameter ``name`` as the settings take it: a scalar given to a
    list-valued parameter (double_array, string_array) becomes a list of the default's length
    (``controller.outer_gain`` 20 gives [20.0, 20.0]); anything else is returned as is (the
    settings check it)."""
    spec = SPECS.get(name)
    if spec is None or spec.type not in (DOUBLES, STRINGS) or isinstance(value, list | tuple):
        return value
    return [value] * len(spec.default)


def run_id(scenario: str, overrides: Mapping[str, Any]) -> str:
    """A run's id: a hash of its scenario and parameters (16 hex digits)."""
    text = json.dumps({"scenario": scenario, "overrides": dict(sorted(overrides.items()))},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_one(spec: RunSpec) -> list[dict[str, Any]]:
    """Run one sweep run on the offline core; its rows (a dict per robot: the robot's name and
    the METRIC_COLUMNS). With ``spec.bag`` the run is also written as a bag there (replacing
    what a failed earlier try left)."""
    from .tuning import closed_loop

    settings, _ = load_settings(spec.scenario, overrides=dict(spec.overrides))
    trace = closed_loop(settings)
    robots = trace.metrics()
    xy, desired = trace.data[:, :, 0:2], trace.data[:, :, 3:5]
    names = list(settings.robots)
    edges = edge_metrics(names, xy, desired) if len(names) > 1 else []
    formation = Metrics(dict(zip(names, robots, strict=True)), edges)
    if spec.bag is not None:
        from .simulate import simulate

        shutil.rmtree(spec.bag, ignore_errors=True)
        simulate(settings, spec.bag, show_progress=False)
    rows = []
    for name, m in zip(names, robots, strict=True):
        row: dict[str, Any] = {"robot": name}
        for col in METRIC_COLUMNS:
            row[col] = getattr(formation, col) if col.endswith("edge_error") else getattr(m, col)
        rows.append(row)
    return rows


def parts_dir(out: Path) -> Path:
    """Where the finished runs' rows are kept."""
    return out / "parts"


def _write_part(out: Path, spec: RunSpec, rows: list[dict[str, Any]]) -> None:
    """The rows of a finished run, written whole or not at all."""
    path = parts_dir(out) / f"{spec.run_id}.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"run_id": spec.run_id, "overrides": dict(spec.overrides),
                               "rows": rows}))
    os.replace(tmp, path)


def finished(out: Path) -> set[str]:
    """Run ids whose part is in ``out``."""
    return {p.stem for p in parts_dir(out).glob("*.json")}


def execute(
    plan: SweepPlan,
    out: Path,
    client: Any | None = None,
    resume: bool = False,
    show_progress: bool = True,
) -> list[dict[str, Any]]:
    """Run the plan's runs not yet finished (all of them unless ``resume``) and assemble
    out/runs.csv, out/summary.json and the figures. ``client``: a ``distributed.Client`` to run
    them on; None runs them one after the other in this process. Returns runs.csv's rows.

    A KeyboardInterrupt keeps every finished run's part (``resume`` completes the sweep).
    """
    parts_dir(out).mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(_plan_json(plan), indent=2) + "\n")
    done = finished(out) if resume else set()
    todo = [s for s in plan.runs(out) if s.run_id not in done]
    if plan.bags:
        (out / "bags").mkdir(exist_ok=True)
    progress = RunProgress(f"sweep {plan.scenario}", float(len(todo)), enabled=show_progress)
    try:
        for count, (spec, rows) in enumerate(_results(todo, client), start=1):
            _write_part(out, spec, rows)
            progress.update(float(count))
    finally:
        progress.done()
    rows = assemble(plan, out)
    write_csv(plan, rows, out / "runs.csv")
    summary = summarize(plan, rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(summary_markdown(summary))
    plot(plan, rows, out)
    return rows


def _results(
    specs: Sequence[RunSpec], client: Any | None
) -> Iterable[tuple[RunSpec, list[dict[str, Any]]]]:
    """(spec, rows) of every run as it finishes: in this process, or on the client's cluster
    (each run a task keyed by its run id, retried if it raises)."""
    if client is None:
        for spec in specs:
            yield spec, run_one(spec)
        return
    from distributed import as_completed

    futures = {client.submit(run_one, spec, key=f"sweep-run-{spec.run_id}", pure=False,
                             retries=RETRIES): spec for spec in specs}
    try:
        for future in as_completed(futures):
            yield futures[future], future.result()
            future.release()
    finally:
        client.cancel([f for f in futures if not f.done()])


def assemble(plan: SweepPlan, out: Path) -> list[dict[str, Any]]:
    """runs.csv's rows from the parts, in the plan's order (a run without a part is left
    out): scenario, seed, the swept parameters, then the run's rows."""
    rows = []
    for spec in plan.runs(out):
        path = parts_dir(out) / f"{spec.run_id}.json"
        if not path.is_file():
            continue
        head = {"scenario": plan.scenario, "seed": spec.overrides[SEED],
                **{name: spec.overrides[name] for name in plan.parameters}}
        rows.extend({**head, **r} for r in json.loads(path.read_text())["rows"])
    return rows


def _cell(value: Any) -> str:
    """A CSV cell: floats in full precision, None empty, lists as JSON."""
    if value is None:
        return ""
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return repr(value) if isinstance(value, float) else str(value)


def write_csv(plan: SweepPlan, rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """The rows as runs.csv."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        cols = plan.columns()
        w.writerow(cols)
        w.writerows([_cell(r[c]) for c in cols] for r in rows)


def stats(values: Sequence[float | None]) -> dict[str, Any]:
    """mean, std (ddof 1), min, max, a 95 % confidence interval of the mean (Student's t) and
    n, of the finite values (None and NaN, e.g. a run that never settles, are left out)."""
    from scipy import stats as sps

    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(x.size)
    nan = math.nan
    if n == 0:
        return {"mean": nan, "std": nan, "min": nan, "max": nan, "ci95": [nan, nan], "n": 0}
    mean = float(x.mean())
    std = float(x.std(ddof=1)) if n > 1 else nan
    half = float(sps.t.ppf(0.975, n - 1) * std / math.sqrt(n)) if n > 1 else nan
    return {"mean": mean, "std": std, "min": float(x.min()), "max": float(x.max()),
            "ci95": [mean - half, mean + half], "n": n}


def _by_point(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]
              ) -> list[tuple[dict[str, Any], dict[str, list[Mapping[str, Any]]]]]:
    """Each grid point with its rows by robot (robots in the order they first appear)."""
    out = []
    for point in plan.grid_points():
        robots: dict[str, list[Mapping[str, Any]]] = {}
        for r in rows:
            if all(r[k] == v for k, v in point.items()):
                robots.setdefault(r["robot"], []).append(r)
        out.append((point, robots))
    return out


def summarize(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """summary.json: for each grid point, per robot and figure (mse_x, mse_y, ...), the
    :func:`stats` over the seeds. Non-finite numbers are null."""
    points = [
        {"parameters": point,
         "robots": {robot: {col: stats([r[col] for r in rs]) for col in METRIC_COLUMNS}
                    for robot, rs in robots.items()}}
        for point, robots in _by_point(plan, rows)
    ]
    return finite_or_null({
        "scenario": plan.scenario, "duration": plan.duration, "seeds": list(plan.seeds),
        "grid": {k: list(v) for k, v in plan.grid.items()}, "confidence": 0.95,
        "points": points,
    })


SUMMARY_FIGURES = ("mse_x", "mse_y")
"""The figures summary.md tabulates."""


def number(value: float | None) -> str:
    """A figure in a table: 4 significant digits, '-' when undefined (None or NaN)."""
    return "-" if value is None or not math.isfinite(value) else f"{value:.4e}"


def interval(ci95: Sequence[float | None]) -> str:
    """A 95 % interval in a table: ``[low, high]``, '-' when undefined (fewer than 2 values)."""
    low, high = ci95
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return "-"
    return f"[{number(low)}, {number(high)}]"


def summary_markdown(summary: Mapping[str, Any],
                     figures: Sequence[str] = SUMMARY_FIGURES) -> str:
    """summary.json (:func:`summarize`) as a Markdown table: a row per grid point, robot and
    figure with mean, std, the 95 % interval of the mean, min, max and n over the seeds."""
    params = list(summary["grid"])
    head = [*(p.rsplit(".", 1)[-1] for p in params), "robot", "figure", "mean", "std",
            "95 % interval", "min", "max", "n"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for point in summary["points"]:
        cells = [_cell(point["parameters"][p]) for p in params]
        for robot, by_figure in point["robots"].items():
            for fig in figures:
                s = by_figure[fig]
                lines.append("| " + " | ".join([
                    *cells, robot, fig, number(s["mean"]), number(s["std"]),
                    interval(s["ci95"]), number(s["min"]), number(s["max"]), str(s["n"]),
                ]) + " |")
    return "\n".join(lines) + "\n"


def _label(point: Mapping[str, Any]) -> str:
    """A grid point as a short label (``kp=400, kd=40``; the last name part only)."""
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={_cell(v)}" for k, v in point.items()) or "all"


def plot(plan: SweepPlan, rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """out/boxplot.png (per robot, mse_x and mse_y over the seeds at every grid point) and,
    for a two-parameter grid, out/heatmap.png (the mean over seeds of the worst robot's
    max(mse_x, mse_y)). Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _by_point(plan, rows)
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    if not robots:
        return []
    written = []
    fig, axes = plt.subplots(len(robots), 1, figsize=(max(6.4, 1.1 * len(groups) + 2),
                                                      2.6 * len(robots)),
                             dpi=120, squeeze=False, sharex=True)
    for ax, robot in zip(axes[:, 0], robots, strict=True):
        data, ticks = [], []
        for point, by_robot in groups:
            for axis in ("mse_x", "mse_y"):
                data.append([v for r in by_robot.get(robot, []) if _finite(v := r[axis])])
                ticks.append(f"{axis[-1]}: {_label(point)}")
        ax.boxplot(data, tick_labels=ticks)
        ax.set_yscale("log")
        ax.set_ylabel(f"{robot}\nMSE (m²)")
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[-1, 0].tick_params(axis="x", labelrotation=60, labelsize=7)
    for tick in axes[-1, 0].get_xticklabels():
        tick.set_horizontalalignment("right")
    axes[0, 0].set_title(f"{plan.scenario}: whole-run MSE over {len(plan.seeds)} seed(s)",
                         fontsize=10)
    fig.tight_layout()
    written.append(_save(fig, out / "boxplot.png"))
    if len(plan.grid) == 2:
        (pa, va), (pb, vb) = plan.grid.items()
        cells = np.full((len(va), len(vb)), np.nan)
        for point, by_robot in groups:
            per_seed: dict[Any, float] = {}
            for rs in by_robot.values():
                for r in rs:
                    worst = max(r["mse_x"], r["mse_y"])
                    per_seed[r["seed"]] = max(per_seed.get(r["seed"], -math.inf), worst)
            if per_seed:
                cells[va.index(point[pa]), vb.index(point[pb])] = np.mean(list(per_seed.values()))
        fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
        image = ax.imshow(np.log10(cells), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(vb)), [_cell(v) for v in vb])
        ax.set_yticks(range(len(va)), [_cell(v) for v in va])
        ax.set_xlabel(pb)
        ax.set_ylabel(pa)
        for (i, j), value in np.ndenumerate(cells):
            ax.text(j, i, f"{value:.2g}", ha="center", va="center", fontsize=7, color="w")
        fig.colorbar(image, ax=ax, label="log10 mean worst MSE (m²)")
        ax.set_title(f"{plan.scenario}: mean over seeds of the worst max(MSE x, MSE y)",
                     fontsize=10)
        fig.tight_layout()
        written.append(_save(fig, out / "heatmap.png"))
    return written


def _finite(v: Any) -> bool:
    return v is not None and math.isfinite(v)


def _save(fig: Any, path: Path) -> Path:
    """Save and close a figure."""
    import matplotlib.pyplot as plt

    fig.savefig(path)
    plt.close(fig)
    return path


def _plan_json(plan: SweepPlan) -> dict[str, Any]:
    """The plan as sweep.json records it."""
    return {"scenario": plan.scenario, "duration": plan.duration, "seeds": list(plan.seeds),
            "grid": {k: list(v) for k, v in plan.grid.items()}, "bags": plan.bags,
            **({"fixed": dict(plan.fixed)} if plan.fixed else {})}


def local_client(workers: int | None = None) -> tuple[Any, Callable[[], None]]:
    """A ``distributed.Client`` on a new LocalCluster of ``workers`` single-threaded worker
    processes (default one per core), and the function that closes both."""
    import logging

    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                           processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    client = Client(cluster)

    def close() -> None:
        client.close()
        cluster.close()

    return client, close


def remote_client(address: str, timeout: float = 5.0) -> tuple[Any, Callable[[], None]]:
    """A ``distributed.Client`` of the scheduler at ``address`` and the function closing it;
    OSError (or TimeoutError) if it cannot be reached within ``timeout`` seconds."""
    from distributed import Client

    client = Client(address, timeout=timeout)
    return client, client.close
