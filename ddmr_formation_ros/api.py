"""The Python API: run a scenario or open a bag, and get one :class:`Run` back.

::

    import ddmr_formation_ros as d

    run = d.simulate("circle", duration=5)      # or d.load("runs/circle-...")
    run.robots["robot1"].e_x                    # numpy arrays per robot
    run.metrics()                               # the dict of ``metrics --json``
    run.to_pandas()                             # one row per robot and sample (needs pandas)
    run.plot("figures")                         # the five PNGs of ``plot``

Built on the bag tools: :func:`simulate` writes a bag with the offline simulation (the same
bytes as the lockstep graph) and reads it back with :func:`ddmr_formation_ros.bag.reader.
read_run`; without ``bag`` it writes into a temporary directory that lives as long as the
:class:`Run` (so that :meth:`Run.plot` can read it). ROS-free, like the offline commands.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .analysis import metrics_from_run
from .bag.reader import RobotRun, RunData, read_run
from .provenance import SCENARIO_KEY, read_custom_data

if TYPE_CHECKING:
    import pandas

FloatArray = np.ndarray

__all__ = ["Robot", "Run", "load", "simulate"]

PANDAS_COLUMNS = ("robot", "t", "x", "y", "yaw", "x_d", "y_d", "theta_d", "e_x", "e_y",
                  "wheel_speed_right", "wheel_speed_left", "torque_right", "torque_left")
"""The columns of :meth:`Run.to_pandas`, in order."""


def _pair(values: FloatArray | None, size: int) -> FloatArray:
    """A (right, left) array of shape (size, 2); NaN when the bag has no such topic."""
    if values is None:
        return np.full((size, 2), np.nan)
    return values


@dataclass(frozen=True)
class Robot:
    """One robot's samples, one row per stamp (frame world, SI units).

    Attributes:
        name: e.g. ``robot1``.
        t: stamps (s).
        x, y, yaw: actual pose of the axle midpoint (m, m, rad).
        x_d, y_d, theta_d: the slot's desired pose (m, m, rad).
        e_x, e_y: tracking errors x_d - x, y_d - y (m).
        wheel_speed: measured wheel speeds [right, left] (rad/s), shape (N, 2); NaN where
            missing.
        torque: commanded wheel torques [right, left] (N m), shape (N, 2); NaN where missing.
    """

    name: str
    t: FloatArray
    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    x_d: FloatArray
    y_d: FloatArray
    theta_d: FloatArray
    e_x: FloatArray
    e_y: FloatArray
    wheel_speed: FloatArray
    torque: FloatArray

    @classmethod
    def from_recorded(cls, r: RobotRun) -> Robot:
        """From the bag reader's :class:`~ddmr_formation_ros.bag.reader.RobotRun`."""
        return cls(r.name, r.t, r.x, r.y, r.yaw, r.xd, r.yd, r.thetad, r.xd - r.x, r.yd - r.y,
                   _pair(r.wheel_speed, r.t.size), _pair(r.torque, r.t.size))


@dataclass
class Run:
    """A recorded run: every robot's arrays, its metrics, its figures.

    Attributes:
        path: the bag it was read from.
        scenario: the scenario's name (the bag's custom_data, else the bag directory's name).
        custom_data: the bag's metadata custom_data (:mod:`ddmr_formation_ros.provenance`).
        robots: name -> :class:`Robot`, leader first (natural order).
    """

    path: Path
    scenario: str
    custom_data: dict[str, str]
    robots: dict[str, Robot]
    data: RunData = field(repr=False)
    _keep: Any = field(default=None, repr=False)
    """What keeps a temporary bag directory alive (removed when the run is collected)."""

    @classmethod
    def from_bag(cls, bag: str | os.PathLike[str], keep: Any = None) -> Run:
        """Read the bag at ``bag`` (directory or .mcap file). Raises BagError."""
        data = read_run(Path(bag))
        custom = read_custom_data(data.path)
        name = custom.get(SCENARIO_KEY) or (Path(bag).name if Path(bag).is_dir()
                                            else Path(bag).parent.name)
        robots = {n: Robot.from_recorded(r) for n, r in data.robots.items()}
        return cls(data.path, name, custom, robots, data, keep)

    def metrics(self) -> dict:
        """Tracking and formation metrics: the dict ``ddmr-formation metrics --json`` prints."""
        return metrics_from_run(self.data).to_json()

    def to_pandas(self) -> pandas.DataFrame:
        """One row per robot and sample, columns :data:`PANDAS_COLUMNS`.

        Raises:
            ImportError: pandas is not installed (it is optional).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Run.to_pandas() needs pandas, an optional dependency: "
                              "pip install pandas") from None
        frames = [
            pd.DataFrame({
                "robot": r.name, "t": r.t, "x": r.x, "y": r.y, "yaw": r.yaw,
                "x_d": r.x_d, "y_d": r.y_d, "theta_d": r.theta_d, "e_x": r.e_x, "e_y": r.e_y,
                "wheel_speed_right": r.wheel_speed[:, 0], "wheel_speed_left": r.wheel_speed[:, 1],
                "torque_right": r.torque[:, 0], "torque_left": r.torque[:, 1],
            })
            for r in self.robots.values()
        ]
        if not frames:
            return pd.DataFrame(columns=list(PANDAS_COLUMNS))
        return pd.concat(frames, ignore_index=True)

    def plot(self, out: str | os.PathLike[str]) -> list[Path]:
        """Write the five figures of ``ddmr-formation plot`` into ``out``; return their paths."""
        from .plot import plot_bag

        return plot_bag(self.path, out, show_progress=False)


def load(bag: str | os.PathLike[str]) -> Run:
    """Open a recorded bag (a directory, or one of its .mcap files) as a :class:`Run`.

    Raises:
        BagError: not a readable bag.
    """
    return Run.from_bag(bag)


def _call_text(scenario: str | os.PathLike[str], duration: float | None,
               overrides: Mapping[str, Any] | None, bag: str | os.PathLike[str] | None) -> str:
    """The call as the bag's custom_data records it, e.g. ``ddmr_formation_ros.simulate('circle',
    duration=5)`` (without a temporary directory's path)."""
    args = [repr(str(scenario))]
    for name, value in (("duration", duration), ("overrides", overrides), ("bag", bag)):
        if value is not None:
            args.append(f"{name}={str(value)!r}" if name == "bag" else f"{name}={value!r}")
    return f"ddmr_formation_ros.simulate({', '.join(args)})"


def simulate(
    scenario: str | os.PathLike[str],
    duration: float | None = None,
    overrides: Mapping[str, Any] | None = None,
    bag: str | os.PathLike[str] | None = None,
) -> Run:
    """Run a scenario offline (as ``ddmr-formation simulate``) and return it as a :class:`Run`.

    Args:
        scenario: a shipped scenario's name (``circle``, ``eight``, ...; ``ddmr-formation
            scenarios`` lists them) or the path of a ROS 2 parameter file (``--config``).
        duration: simulated time (s), overriding ``scenario.duration``.
        overrides: parameter values by name, e.g. ``{"controller.kp": 400.0}`` (``-p``).
        bag: the bag directory to write (must not hold a bag); None: a temporary directory,
            removed when the returned run is garbage collected.

    Raises:
        ParameterError: an unknown scenario or parameter, or a bad value (one line).
        BagError: ``bag`` cannot be written.
    """
    from .settings import load_settings
    from .simulate import simulate as write_bag

    values = dict(overrides or {})
    if duration is not None:
        values["scenario.duration"] = duration
    is_file = os.fspath(scenario).endswith((".yaml", ".yml")) or Path(scenario).is_file()
    settings, _ = (load_settings(None, scenario, values) if is_file
                   else load_settings(os.fspath(scenario), None, values))
    keep = None
    if bag is None:
        keep = tempfile.TemporaryDirectory(prefix="ddmr-run-")  # removed with the run
        target = Path(keep.name) / settings.scenario.name
    else:
        target = Path(bag)
    written = write_bag(settings, target, show_progress=False,
                        command=_call_text(scenario, duration, overrides, bag))
    return Run.from_bag(written, keep)
