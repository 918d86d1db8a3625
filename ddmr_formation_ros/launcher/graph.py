"""Which processes make up the graph, and the command line of each (as ``ros2 run`` would)."""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..settings import Settings

NODE_MODULES = {
    "plant_node": "ddmr_formation_ros.nodes.plant_node",
    "ctc_controller_node": "ddmr_formation_ros.nodes.ctc_controller_node",
    "formation_planner_node": "ddmr_formation_ros.nodes.formation_planner_node",
    "bag_recorder_node": "ddmr_formation_ros.nodes.bag_recorder_node",
    "bag_player_node": "ddmr_formation_ros.nodes.bag_player_node",
    "formation_container": "ddmr_formation_ros.nodes.container",
    "view_node": "ddmr_formation_ros.view.node",
}
HELPERS = ("bag_recorder_node", "view_node")
"""Nodes that serve the graph and end only when stopped: the recorder and the live view."""

RECORDER_PARAMS = ("bag.max_bag_size", "bag.max_bag_duration", "bag.chunk_size", "bag.compression",
                   "bag.custom_data")
"""Recorder options that ``launch`` passes to bag_recorder_node (``bag.path`` is its own;
``bag.custom_data``, a map of strings, goes as one string parameter: :func:`param_text`)."""


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """One node process: executable, namespace ('' for the root) and parameter overrides."""

    executable: str
    namespace: str = ""
    params: Mapping[str, Any] = field(default_factory=dict)
    arguments: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        """Fully qualified node name, e.g. /robot2/plant_node."""
        return f"{self.namespace}/{self.executable}"

    def command(self, params_file: Path | None) -> list[str]:
        """argv to start it: ``python -m <module> --ros-args [-r __ns:=..] [--params-file] -p``."""
        argv = [sys.executable, "-m", NODE_MODULES[self.executable], *self.arguments, "--ros-args"]
        if self.namespace:
            argv += ["-r", f"__ns:={self.namespace}"]
        if params_file is not None:
            argv += ["--params-file", str(params_file)]
        for name, value in self.params.items():
            argv += ["-p", f"{name}:={param_text(value)}"]
        return argv


def param_text(value: Any) -> str:
    """A parameter value as ``-p name:=value`` expects it (YAML scalars and flow lists)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(param_text(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Mapping):  # a string parameter holding the map as JSON
        return json.dumps(json.dumps(dict(value), sort_keys=True))
    return str(value)


def view_spec(address: str) -> NodeSpec:
    """The live view's process: ``view_node ADDRESS`` (``[[HOST:]PORT]``) in the root namespace."""
    return NodeSpec("view_node", "", {}, (address,))


def graph_parts(settings: Settings) -> tuple[str, ...]:
    """The parts ``--only`` selects from: ``planner``, ``recorder`` and every robot name."""
    return ("planner", "recorder", *settings.robots)


def records_here(only: Sequence[str]) -> bool:
    """Whether a selection runs the recorder on this host (an empty one runs everything)."""
    return not only or "recorder" in only


def check_only(settings: Settings, only: Sequence[str], record: bool) -> None:
    """Raise ValueError (one line naming ``--only``) for a part that is not in the graph, or
    for a selection that would start no process (only the recorder, without a bag)."""
    parts = graph_parts(settings)
    unknown = [p for p in only if p not in parts]
    if unknown:
        raise ValueError(f"--only {unknown[0]}: not a part of the graph ({', '.join(parts)})")
    if only and set(only) == {"recorder"} and not record:
        raise ValueError("--only recorder: nothing to start without a bag (--no-bag)")


def graph_nodes(
    settings: Settings,
    overrides: Mapping[str, Any],
    bag: Path | None,
    only: Sequence[str] = (),
    composed: bool = False,
    view: str | None = None,
) -> list[NodeSpec]:
    """The node processes of the graph, recorder (and view) first, plants last.

    ``only`` selects a subset for running the graph across hosts: robot names (their plant and
    controller), ``planner`` and ``recorder`` (:func:`graph_parts`, checked by
    :func:`check_only`); empty means everything. With a ``bag``, every selected node counts
    the recorder among its peers (``graph.record``) even where the recorder runs on another
    host, so the hosts of one graph agree on it. ``composed`` puts the
    planner, controllers and plants into one ``formation_container`` process (the recorder
    keeps its own, so it runs on the other core). Overrides named ``bag.*`` (the recorder's
    own parameters, :data:`RECORDER_PARAMS`: ``bag.max_bag_size`` bytes,
    ``bag.max_bag_duration`` s, ``bag.chunk_size`` bytes, ``bag.compression``) go to the
    recorder only; the other nodes get the scenario's parameters. ``view`` (an address,
    ``[[HOST:]PORT]``) adds the live view, ``view_node``, which serves every topic to Foxglove
    clients and, like the recorder, runs until the launcher stops it.
    """
    check_only(settings, only, bag is not None)
    want = set(only)
    params = {k: v for k, v in overrides.items() if not k.startswith("bag.")}
    params["graph.record"] = bag is not None
    out: list[NodeSpec] = []
    if bag is not None and (not want or "recorder" in want):
        rec = {"bag.path": str(bag), "scenario.time_mode": settings.scenario.time_mode}
        for name, value in overrides.items():
            if name.startswith("bag."):
                if name not in RECORDER_PARAMS:
                    known = ", ".join(RECORDER_PARAMS)
                    raise ValueError(f"{name}: not a recorder parameter ({known})")
                rec[name] = value
        out.append(NodeSpec("bag_recorder_node", "", rec))
    if view is not None:
        out.append(view_spec(view))
    if composed:
        parts = [p for p in ("planner", *settings.robots) if not want or p in want]
        if parts:
            out.append(NodeSpec("formation_container", "", params, tuple(parts)))
        return out
    if not want or "planner" in want:
        out.append(NodeSpec("formation_planner_node", "", params))
    for robot in settings.robots:
        if not want or robot in want:
            out.append(NodeSpec("ctc_controller_node", f"/{robot}", params))
    for robot in settings.robots:
        if not want or robot in want:
            out.append(NodeSpec("plant_node", f"/{robot}", params))
    return out
