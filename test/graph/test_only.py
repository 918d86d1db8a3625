"""``launch --only``: which processes each part of the graph starts, and a bad part refused."""

from __future__ import annotations

from pathlib import Path

import pytest
from support import run_cli

from ddmr_formation_ros.launcher.graph import graph_nodes, records_here
from ddmr_formation_ros.settings import load_settings


@pytest.fixture(scope="module")
def settings():
    return load_settings("circle", None, {})[0]


@pytest.mark.parametrize(
    ("only", "labels"),
    [
        (["robot2"], ["/robot2/ctc_controller_node", "/robot2/plant_node"]),
        (["planner"], ["/formation_planner_node"]),
        (["recorder"], ["/bag_recorder_node"]),
        (["planner", "recorder"], ["/bag_recorder_node", "/formation_planner_node"]),
        (["robot1", "robot3"], ["/robot1/ctc_controller_node", "/robot3/ctc_controller_node",
                                "/robot1/plant_node", "/robot3/plant_node"]),
    ],
)
def test_only_starts_its_part_and_every_node_counts_the_recorder(settings, only, labels):
    specs = graph_nodes(settings, {}, Path("bag"), only)
    assert [s.label for s in specs] == labels
    # Wherever the recorder runs, the others wait for it before step 0.
    assert all(s.params["graph.record"] is True for s in specs if "bag.path" not in s.params)
    assert records_here(only) == ("recorder" in only)


def test_only_composed_puts_the_selected_parts_in_the_container(settings):
    specs = graph_nodes(settings, {}, None, ["planner", "robot2"], composed=True)
    assert [(s.executable, s.arguments) for s in specs] == [
        ("formation_container", ("planner", "robot2"))
    ]
    assert specs[0].params["graph.record"] is False


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--only", "robot9"], "--only robot9: not a part of the graph (planner, recorder, "
                               "robot1, robot2, robot3)"),
        (["--only", "recorder", "--no-bag"], "--only recorder: nothing to start without a bag"),
    ],
)
def test_bad_only_is_one_line_and_starts_nothing(tmp_path, args, message):
    bag = tmp_path / "bag"
    r = run_cli("launch", "--scenario", "circle", "--duration", "1", "--quiet",
                *([] if "--no-bag" in args else ["--bag", str(bag)]), *args, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ddmr-formation launch: error: {message}")
    assert not bag.exists()
