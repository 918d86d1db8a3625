"""Each node validates its parameters at start: one line naming the parameter, exit 2."""

from __future__ import annotations

import subprocess
import sys

import pytest
from support import REPO

pytestmark = pytest.mark.slow

NODES = ("plant_node", "ctc_controller_node", "formation_planner_node")


def _start(module: str, *ros_args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", f"ddmr_formation_ros.nodes.{module}", "--ros-args", *ros_args],
        capture_output=True, text=True, timeout=60, cwd=REPO, stdin=subprocess.DEVNULL,
    )


@pytest.mark.parametrize("module", NODES)
@pytest.mark.parametrize(
    ("param", "value", "named"),
    [
        ("robot.body_mass", "-3.0", "robot.body_mass"),
        ("robot.wheel_radius", "0.0", "robot.wheel_radius"),
        ("scenario.duration", "abc", "scenario.duration"),
        ("controller.control_point", "-0.05", "controller.control_point"),
        ("formation.offsets_x", "[0.0, 1.0]", "formation.offsets_x"),
        ("trajectory.type", "spiral", "trajectory.type"),
    ],
)
def test_bad_parameter_stops_the_node_with_one_line(module, param, value, named):
    r = _start(module, "-r", "__ns:=/robot1", "-p", f"{param}:={value}")
    assert r.returncode == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    assert named in lines[0]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("module", ["plant_node", "ctc_controller_node"])
def test_robot_nodes_need_a_robot_namespace(module):
    r = _start(module)
    assert r.returncode == 2
    assert "namespace" in r.stderr
    r = _start(module, "-r", "__ns:=/robot9")
    assert r.returncode == 2
    assert "robot9" in r.stderr


def test_recorder_needs_a_bag_path():
    r = _start("bag_recorder_node")
    assert r.returncode == 2
    assert "bag.path" in r.stderr
