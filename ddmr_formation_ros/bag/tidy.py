"""The analysis export of a bag: one table per robot, a row per control step, SI units.

``ddmr-formation export BAG --tidy --out DIR`` writes ``DIR/<robot>.csv`` (and
``DIR/<robot>.parquet`` where pyarrow is importable; a '/' in a namespace becomes '__', as in
:func:`.export.csv_name`) with the columns of :data:`COLUMNS`:
the robot's pose and its slot's, the paper's tracking errors as ``metrics`` computes them,
the measured wheel speeds and the controller's reference for them, and the commanded
torques. The rows are those of :func:`~.reader.read_run` (the metrics' and plots' samples),
read through the MCAP indexes a whole topic at a time, so a long bag exports in seconds.

CSV: a header row, then ``t`` as exact decimal seconds from the integer nanosecond stamp, every
other value with the shortest text that reads back as the same double; an empty cell where a
value is missing (a topic the bag lacks, a message that did not decode): NaN for pandas.
Parquet: the same columns as float64 (NaN where missing). The files are written into a
temporary directory renamed to ``DIR`` once all are complete (:func:`.export.staged_directory`).
"""

from __future__ import annotations

import csv
import importlib
import math
import os
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.export import file_names, staged_directory, time_text
from ddmr_formation_ros.bag.reader import RobotRun, read_run
from ddmr_formation_ros.core.metrics import tracking_errors
from ddmr_formation_ros.progress import Progress

__all__ = ["COLUMNS", "TidyResult", "export_tidy", "parquet_available", "robot_columns"]

COLUMNS: tuple[tuple[str, str], ...] = (
    ("t", "header stamp (s)"),
    ("x", "actual position of the axle midpoint A, ground_truth (m)"),
    ("y", "actual position of A (m)"),
    ("yaw", "actual heading (rad)"),
    ("x_d", "the slot's desired position of A, reference (m)"),
    ("y_d", "the slot's desired position of A (m)"),
    ("yaw_d", "the slot's desired heading (rad)"),
    ("e_x", "tracking error x_d - x, world frame, as metrics computes it (m)"),
    ("e_y", "tracking error y_d - y (m)"),
    ("eta_r", "measured right wheel speed, joint_states (rad/s)"),
    ("eta_l", "measured left wheel speed (rad/s)"),
    ("eta_d_r", "the controller's right wheel-speed reference, wheel_torque_cmd velocity (rad/s)"),
    ("eta_d_l", "the controller's left wheel-speed reference (rad/s)"),
    ("tau_r", "commanded right wheel torque, wheel_torque_cmd effort (N m)"),
    ("tau_l", "commanded left wheel torque (N m)"),
)
"""The columns of every robot's table: (name, meaning with unit)."""

CHUNK_S = 5.0
"""Rows are written in slices of this much bag time (s), the progress line after each."""


@dataclass(frozen=True)
class TidyResult:
    """What :func:`export_tidy` wrote.

    Attributes:
        directory: the directory written.
        files: per robot, the file names written (``robot1.csv``, ``robot1.parquet``).
        rows: per robot, the number of rows.
        parquet: whether Parquet files were written (pyarrow importable).
    """

    directory: Path
    files: dict[str, list[str]]
    rows: dict[str, int]
    parquet: bool


def parquet_available() -> bool:
    """Whether pyarrow (and its Parquet module) can be imported."""
    try:
        importlib.import_module("pyarrow.parquet")
    except ImportError:
        return False
    return True


def _pair(values: np.ndarray | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The [right, left] columns of an (n, 2) array; NaN columns when it is absent."""
    if values is None:
        nan = np.full(n, np.nan)
        return nan, nan.copy()
    return values[:, 0], values[:, 1]


def robot_columns(run: RobotRun) -> dict[str, np.ndarray]:
    """One robot's table as float64 columns, keyed by the names of :data:`COLUMNS`; ``t`` is
    the double nearest to the stamp (stamp_ns / 1e9), which the CSV's exact text reads back as."""
    n = run.t.size
    e_x, e_y = tracking_errors(run.x, run.y, run.xd, run.yd)
    eta_r, eta_l = _pair(run.wheel_speed, n)
    eta_d_r, eta_d_l = _pair(run.speed_ref, n)
    tau_r, tau_l = _pair(run.torque, n)
    values = (run.stamp_ns / 1e9, run.x, run.y, run.yaw, run.xd, run.yd, run.thetad, e_x, e_y,
              eta_r, eta_l, eta_d_r, eta_d_l, tau_r, tau_l)
    return {name: np.asarray(v, dtype=np.float64)
            for (name, _), v in zip(COLUMNS, values, strict=True)}


def _csv_cells(values: np.ndarray) -> list[str]:
    """A column as CSV text: the shortest repr that reads back the same double, '' for NaN."""
    cells = [repr(v) for v in values.tolist()]
    for i in np.flatnonzero(np.isnan(values)).tolist():
        cells[i] = ""
    return cells


def _csv_rows(run: RobotRun, columns: dict[str, np.ndarray], rows: slice
              ) -> list[tuple[str, ...]]:
    """The CSV rows of ``rows`` of one robot's table, ``t`` exact from the stamps."""
    cells = [[time_text(s) for s in run.stamp_ns[rows].tolist()]]
    cells += [_csv_cells(columns[name][rows]) for name, _ in COLUMNS[1:]]
    return list(zip(*cells, strict=True))


def _write_parquet(path: Path, columns: dict[str, np.ndarray]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({name: pa.array(v) for name, v in columns.items()})
    metadata = {f"column.{name}": meaning for name, meaning in COLUMNS}
    pq.write_table(table.replace_schema_metadata(metadata), path)


def export_tidy(bag: str | os.PathLike[str], directory: str | os.PathLike[str],
                show_progress: bool = True, parquet: bool | None = None) -> TidyResult:
    """Write one table per robot of ``bag`` into new ``directory`` (see the module).

    Args:
        show_progress: a progress line on stderr (the bag time written so far).
        parquet: also write Parquet files; None: when pyarrow is importable.

    Raises:
        BagError: the bag cannot be read or holds no robot, ``directory`` exists and is not
            empty (or its parent does not exist), or pyarrow is asked for and missing.
            Nothing is left behind on error.
    """
    bag_path, target = Path(bag), Path(directory)
    have_pyarrow = parquet_available()
    if parquet and not have_pyarrow:
        raise BagError(f"{target}: Parquet needs pyarrow, which is not importable "
                       "(pip install 'ddmr_formation_ros[parquet]')")
    parquet = have_pyarrow if parquet is None else parquet
    run = read_run(bag_path)
    if not run.robots:
        raise BagError(f"{bag_path}: no robot in the bag (no /<robot>/ground_truth with "
                       "/<robot>/reference)")
    start = min((r.t[0] for r in run.robots.values() if r.t.size), default=0.0)
    end = max((r.t[-1] for r in run.robots.values() if r.t.size), default=start)
    edges = [*np.arange(start + CHUNK_S, end, CHUNK_S).tolist(), math.inf]
    tables = {name: robot_columns(r) for name, r in run.robots.items()}
    bounds = {name: [0, *np.searchsorted(r.t, edges[:-1]).tolist(), r.t.size]
              for name, r in run.robots.items()}
    progress = Progress(f"export {bag_path.name}", end - start, enabled=show_progress)
    stems = {name: file[: -len(".csv")] for name, file in
             zip(run.robots, file_names(f"/{n}" for n in run.robots).values(), strict=True)}
    files = {name: [f"{stem}.csv"] + ([f"{stem}.parquet"] if parquet else [])
             for name, stem in stems.items()}
    with staged_directory(target, bag_path) as tmp, ExitStack() as stack:
        writers = {name: csv.writer(stack.enter_context(
                       open(tmp / f"{stem}.csv", "w", newline="", encoding="utf-8")),
                       lineterminator="\n")
                   for name, stem in stems.items()}
        for w in writers.values():
            w.writerow([name for name, _ in COLUMNS])
        # a slice of bag time of every robot at a time: the progress is the bag time written
        for i, edge in enumerate(edges):
            for name, r in run.robots.items():
                rows = slice(bounds[name][i], bounds[name][i + 1])
                writers[name].writerows(_csv_rows(r, tables[name], rows))
            progress.update(min(edge, end) - start)
        stack.close()
        if parquet:
            for name, stem in stems.items():
                _write_parquet(tmp / f"{stem}.parquet", tables[name])
    progress.done()
    return TidyResult(target, files, {n: int(r.t.size) for n, r in run.robots.items()}, parquet)
