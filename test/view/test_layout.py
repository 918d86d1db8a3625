"""The shipped Foxglove layout (config/foxglove/formation.json): valid JSON in the app's
export format, the output of its generator, every topic it names a topic of the graph."""

from __future__ import annotations

import json

from ddmr_formation_ros import protocol
from ddmr_formation_ros.view.layout import LAYOUT_FILE, ROBOTS, layout_text, layout_topics


def _shipped() -> dict:
    return json.loads(LAYOUT_FILE.read_text(encoding="utf-8"))


def test_the_shipped_layout_is_its_generators_output() -> None:
    # Regenerate: python -m ddmr_formation_ros.view.layout > config/foxglove/formation.json
    assert LAYOUT_FILE.read_text(encoding="utf-8") == layout_text()


def test_every_panel_of_the_split_tree_has_a_config_and_the_other_way_round() -> None:
    layout = _shipped()
    leaves: list[str] = []

    def walk(node) -> None:
        if isinstance(node, str):
            leaves.append(node)
            return
        assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
        walk(node["first"])
        walk(node["second"])

    walk(layout["layout"])
    assert sorted(leaves) == sorted(layout["configById"])
    kinds = {panel_id.split("!")[0] for panel_id in leaves}
    assert kinds == {"3D", "Plot", "Parameters"}
    three_d = layout["configById"]["3D!formation"]
    assert three_d["fixedFrame"] == three_d["followTf"] == "world"


def test_every_topic_it_names_is_a_topic_of_a_three_robot_graph() -> None:
    named = layout_topics(_shipped())
    topics = {t for t, _ in protocol.all_topics(ROBOTS)}
    # /tf exists only where tf2_msgs is installed; the 3D panel ignores it where it is absent.
    assert named - topics <= {protocol.TF_TOPIC}
    assert protocol.FORMATION_MARKERS in named and protocol.FORMATION_PROGRESS in named
    for r in ROBOTS:
        assert {protocol.robot_topic(r, protocol.TRACKING_ERROR),
                protocol.robot_topic(r, protocol.TORQUE_CMD)} <= named


def test_the_plots_name_each_robots_errors_and_torques() -> None:
    paths = {s["value"] for c in _shipped()["configById"].values() for s in c.get("paths", [])}
    for r in ROBOTS:
        assert {f"/{r}/tracking_error.vector.x", f"/{r}/tracking_error.vector.y",
                f"/{r}/wheel_torque_cmd.effort[0]", f"/{r}/wheel_torque_cmd.effort[1]"} <= paths
    assert "/formation/progress.time_ref.sec" in paths
