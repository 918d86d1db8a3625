"""The Foxglove layout shipped in ``config/foxglove/formation.json``, and how it is built.

The file is what the Foxglove app's "Layouts" menu imports ("Import from file..."): the app's
export format, ``configById`` (each panel's config by ``Type!id``) and ``layout`` (the split
tree). Each panel's config is built with the Foxglove SDK's layout classes (``foxglove.layouts``),
so the keys are those of the app's current panel schemas:

* ``3D``: fixed frame and display frame ``world``, seen from above; ``/formation/markers`` and
  ``/tf`` (the latter only where tf2_msgs is installed; the panel ignores a topic that is not
  there);
* ``Plot`` panels over the header stamps (sim time in lockstep, in a bag as live): every
  robot's tracking error e_x, e_y (m) and heading error (rad), its wheel torques (N m), and the
  formation's progress (the virtual structure's own time, whole seconds);
* ``Parameters`` (filled where the connection serves parameters).

``python -m ddmr_formation_ros.view.layout`` prints the file for robot1..robot3 (a test checks
that the shipped file is that output).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import foxglove.layouts as fl

from .. import messages
from .. import protocol as proto

ROBOTS = ("robot1", "robot2", "robot3")
"""The robots of the shipped layout: the formation of the shipped three-robot scenarios."""
LAYOUT_FILE = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "formation.json"
"""The shipped layout in the source tree (installed to share/ddmr_formation_ros/config/foxglove)."""


def _config(model: Any, title: str) -> dict[str, Any]:
    """A panel's config as the app stores it: the SDK model's JSON and the panel title."""
    return {**json.loads(model.to_json()), "foxglovePanelTitle": title}


def _series(path: str, label: str) -> fl.PlotSeries:
    """One plotted message path, against its header stamp."""
    return fl.PlotSeries(value=path, label=label, enabled=True, timestamp_method="headerStamp")


def _plot(title: str, unit: str, series: list[fl.PlotSeries]) -> dict[str, Any]:
    """A Plot panel's config: the series over time, legend floating, synced with the others."""
    return _config(fl.PlotConfig(paths=series, show_legend=True, legend_display="floating",
                                 is_synced=True, y_axis_label=unit), title)


def _three_d() -> dict[str, Any]:
    """The 3D panel: the world frame from above, the formation's markers (and /tf)."""
    topics = {proto.FORMATION_MARKERS: fl.BaseRendererRosMarkerTopicSettings(visible=True),
              proto.TF_TOPIC: fl.BaseRendererBaseSettings(visible=True)}
    camera = fl.ThreeDeeCameraState(perspective=False, distance=12.0, phi=0.0, theta_offset=0.0,
                                    target=(0.0, 0.0, 0.0), target_offset=(0.0, 0.0, 0.0))
    return _config(fl.ThreeDeeConfig(fixed_frame=messages.WORLD_FRAME,
                                     follow_tf=messages.WORLD_FRAME, follow_mode="follow-none",
                                     camera_state=camera, topics=topics), "formation")


def _split(ids: Sequence[Any], direction: str) -> Any:
    """The app's split tree of these panels (or subtrees), in equal parts along ``direction``
    ("row": side by side, "column": one above the other)."""
    if len(ids) == 1:
        return ids[0]
    return {"first": ids[0], "second": _split(ids[1:], direction), "direction": direction,
            "splitPercentage": round(100.0 / len(ids), 3)}


def formation_layout(robots: Sequence[str] = ROBOTS) -> dict[str, Any]:
    """The layout for these robots: 3D view and Parameters on the left, the plots on the right."""
    def per_robot(topic: str, field: str, what: str) -> list[fl.PlotSeries]:
        return [_series(f"{proto.robot_topic(r, topic)}.{field}", f"{r} {what}") for r in robots]

    error = proto.TRACKING_ERROR
    plots = {
        "Plot!error_x": _plot("tracking error e_x", "m", per_robot(error, "vector.x", "e_x")),
        "Plot!error_y": _plot("tracking error e_y", "m", per_robot(error, "vector.y", "e_y")),
        "Plot!error_heading": _plot("heading error", "rad",
                                    per_robot(error, "vector.z", "heading")),
        "Plot!torques": _plot("wheel torques", "N m", [
            s for i, side in enumerate(("right", "left"))
            for s in per_robot(proto.TORQUE_CMD, f"effort[{i}]", f"tau {side}")]),
        "Plot!progress": _plot("formation progress", "s", [
            _series(f"{proto.FORMATION_PROGRESS}.time_ref.sec", "virtual structure time")]),
    }
    panels = {"3D!formation": _three_d(), **plots,
              "Parameters!graph": {"foxglovePanelTitle": "parameters"}}
    left = {"first": "3D!formation", "second": "Parameters!graph", "direction": "column",
            "splitPercentage": 75}
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {"first": left, "second": _split(list(plots), "column"), "direction": "row",
                   "splitPercentage": 50},
    }


def layout_text(robots: Sequence[str] = ROBOTS) -> str:
    """The layout file's text: indented JSON, keys in build order, a final newline."""
    return json.dumps(formation_layout(robots), indent=2) + "\n"


def layout_topics(layout: dict[str, Any]) -> set[str]:
    """Every topic a layout names: the 3D panels' topics and the Plot series' message paths
    (the topic is the path up to the first '.' after its last '/')."""
    out = set()
    for config in layout["configById"].values():
        out.update(config.get("topics", {}))
        for series in config.get("paths", []):
            path = series["value"]
            head, _, tail = path.rpartition("/")
            out.add(f"{head}/{tail.split('.', 1)[0]}")
    return out


def main() -> None:
    """Print the shipped layout (``python -m ddmr_formation_ros.view.layout > FILE``)."""
    sys.stdout.write(layout_text())


if __name__ == "__main__":
    main()
