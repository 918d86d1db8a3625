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


Robot = RobotRun
"""One robot's samples: the bag reader's :class:`~ddmr_formation_ros.bag.reader.RobotRun`
(``x_d``, ``y_d``, ``theta_d``, ``e_x``, ``e_y`` among its names; docs/api.md)."""


@dataclass
class Run:
    """A recorded run: every robot's arrays, its metrics, its figures.

    Attributes:
        data: the run as the bag reader returns it (:func:`~ddmr_formation_ros.bag.reader.
            read_run`), read once; ``path``, ``scenario``, ``custom_data`` and ``robots``
            are its.
    """

    data: RunData
    _keep: Any = field(default=None, repr=False)
    """What keeps a temporary bag directory alive (removed when the run is collected)."""

    @property
    def path(self) -> Path:
        """The bag it was read from."""
        return self.data.path

    @property
    def scenario(self) -> str:
        """The scenario's name (the bag's custom_data, else the bag directory's name)."""
        return self.data.scenario

    @property
    def custom_data(self) -> dict[str, str]:
        """The bag's metadata custom_data (:mod:`ddmr_formation_ros.provenance`)."""
        return self.data.custom_data

    @property
    def robots(self) -> dict[str, Robot]:
        """name -> :class:`Robot`, leader first (natural order)."""
        return self.data.robots

    @classmethod
    def from_bag(cls, bag: str | os.PathLike[str], keep: Any = None) -> Run:
        """Read the bag at ``bag`` (directory or .mcap file). Raises BagError."""
        return cls(read_run(Path(bag)), keep)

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
        frames = []
        for r in self.robots.values():
            speed, torque = _pair(r.wheel_speed, r.t.size), _pair(r.torque, r.t.size)
            frames.append(pd.DataFrame({
                "robot": r.name, "t": r.t, "x": r.x, "y": r.y, "yaw": r.yaw,
                "x_d": r.x_d, "y_d": r.y_d, "theta_d": r.theta_d, "e_x": r.e_x, "e_y": r.e_y,
                "wheel_speed_right": speed[:, 0], "wheel_speed_left": speed[:, 1],
                "torque_right": torque[:, 0], "torque_left": torque[:, 1],
            }))
        if not frames:
            return pd.DataFrame(columns=list(PANDAS_COLUMNS))
        return pd.concat(frames, ignore_index=True)

    def plot(self, out: str | os.PathLike[str]) -> list[Path]:
        """Write the five figures of ``ddmr-formation plot`` into ``out``; return their paths."""
        from .jobs.plot import plot_run

        return plot_run(self.data, out)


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
    from .jobs.simulate import simulate as write_bag
    from .settings import load_settings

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
