"""Every parameter of every node and of the launcher, given bad values: one line naming it.

The matrix walks ``settings.PARAMETERS`` (the scenario parameters every formation node and the
launcher share) and, for each parameter, every kind of badness that applies to its type: a
wrong type, NaN, +inf and -inf, an integer too large for a double, out of range (where the
parameter has a range; ``RANGES`` below holds the decision for every parameter, so a new one
must be added here), and a wrong length for the list parameters. Each case must raise
ParameterError naming exactly that parameter, through the loader the nodes and the launcher
use (``settings_from_values``). This part runs in-process and takes well under a second.

Then real rclpy nodes are built in-process (their own context, ``parameter_overrides``) for a
subset per node class, expecting the node's start error; then a few real processes
(``plant_node``, ``formation_planner_node``, ``ctc_controller_node`` and ``ddmr-formation
launch``) must exit 2 with the parameter named on the last stderr line. Malformed parameter
files go to the nodes (``--params-file``, parsed by rcl) and to the launcher (``--config``,
parsed by the package's safe loader). A parameter missing from a file takes its documented
default; a required thing missing (the robot namespace, the recorder's bag.path) is an error.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from support import CLI, REPO

from ddmr_formation_ros.bag.player import PlayOptions, options_from_parameters
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.nodes.base import NodeStartError
from ddmr_formation_ros.nodes.ctc_controller_node import CtcControllerNode
from ddmr_formation_ros.nodes.formation_planner_node import FormationPlannerNode
from ddmr_formation_ros.nodes.plant_node import PlantNode
from ddmr_formation_ros.settings import (
    BOOL,
    DOUBLE,
    DOUBLES,
    INTEGER,
    PARAMETERS,
    SPECS,
    STRING,
    STRINGS,
    read_parameter_file,
    settings_from_values,
)

NAN, INF = math.nan, math.inf
HUGE_INT = 10**400  # an integer parameter value no double can hold

WRONG_TYPES: dict[str, list[Any]] = {
    DOUBLE: ["abc", True, [1.0, 2.0]],
    INTEGER: [1.5, "7", True],
    STRING: [3, 1.5, True, ["a"]],
    BOOL: ["yes", 1, 0.0],
    DOUBLES: ["abc", 1.0, ["a", "b"], [True, 1.0]],
    STRINGS: ["robot1", [1, 2], 3],
}

# name -> (other values that make the parameter matter, values out of its range). None: the
# parameter has no range (any value of its type is meaningful); the reason is in the comment.
_LINE, _TRIANGLE, _MORPH = (
    {"trajectory.type": "line"},
    {"formation.shape": "triangle"},
    {"formation.morph_shape": "line"},
)
RANGES: dict[str, tuple[dict[str, Any], list[Any]] | None] = {
    "scenario.name": ({}, ["", "a/b", "../up"]),
    "scenario.duration": ({}, [0.0, -1.0, 0.001]),  # 0.001 < one control period
    "scenario.control_period": ({}, [0.0, -0.01]),
    "scenario.integration_step": ({}, [0.0, -0.001, 0.02]),  # 0.02 > control period
    "scenario.time_mode": ({}, ["sometimes", ""]),
    "scenario.step_timeout": ({}, [0.0, -1.0]),
    "scenario.pace": ({}, [-1.0, 0.0005]),  # 0.0005: a step of 20 s > step_timeout
    "formation.marker_period": ({}, [-0.1]),
    "formation.tf_period": ({}, [-0.01]),
    "graph.record": None,  # a bool
    "graph.start_timeout": ({}, [0.0, -1.0]),
    "graph.executor": ({}, ["multi_threaded"]),
    "graph.input_timeout": ({}, [0.0, -1.0]),
    "robot.wheel_radius": ({}, [0.0, -0.025]),
    "robot.half_axle": ({}, [0.0, -0.1]),
    "robot.com_offset": ({}, [-0.05]),
    "robot.body_mass": ({}, [0.0, -3.0]),
    "robot.wheel_mass": ({}, [-0.01]),
    "robot.body_inertia": ({}, [0.0, -1.0]),
    "robot.wheel_inertia": ({}, [0.0, -1.0]),
    "robot.wheel_diameter_inertia": ({}, [-1.0]),
    "robot.max_wheel_torque": ({}, [-1.0]),
    "disturbance.coulomb_friction": ({}, [-1.0]),
    "disturbance.viscous_friction": ({}, [-1.0]),
    "noise.position_stddev": ({}, [-1.0]),
    "noise.heading_stddev": ({}, [-1.0]),
    "noise.wheel_speed_stddev": ({}, [-1.0]),
    "noise.seed": ({}, [-1]),
    "push.robot": ({}, ["robot9"]),
    "push.start": ({}, [-1.0]),
    "push.duration": ({}, [-1.0]),
    "push.torque": None,  # a torque of either sign on either wheel
    "trajectory.type": ({}, ["spiral"]),
    "trajectory.amplitude": ({}, [[0.0, 4.0], [4.0, -1.0]]),
    "trajectory.time_scale": ({}, [[0.0, 30.0], [30.0, -1.0]]),
    "trajectory.center": None,  # anywhere
    "trajectory.speed": (_LINE, [0.0, -0.5]),
    "trajectory.heading": None,  # any direction (rad)
    "formation.robots": ({}, [["a", "a", "b"], ["robot1", "bad name!", "c"]]),
    "formation.shape": ({}, ["hexagon_star"]),
    "formation.size": (_TRIANGLE, [0.0, -0.5]),
    "formation.offsets_x": None,  # any offset; the length is checked below
    "formation.offsets_y": None,
    "formation.feedback_gain": ({}, [-1.0]),
    "formation.morph_shape": ({}, ["blob"]),
    "formation.morph_size": (_MORPH, [0.0, -0.7]),
    "formation.morph_start": None,  # a structure time; before 0 = already under way
    "formation.morph_duration": (_MORPH, [0.0, -1.0]),
    "controller.mode": ({}, ["pid"]),
    "controller.control_point": ({}, [0.0, -0.05]),
    "controller.outer_gain": ({}, [[0.0, 10.0], [10.0, -1.0]]),
    "controller.kp": ({}, [-1.0]),
    "controller.kd": ({}, [-1.0]),
    # The real-time gain set is checked in lockstep too (a bad value must not lurk in a file).
    "controller.realtime.outer_gain": ({}, [[0.0, 20.0], [20.0, -1.0]]),
    "controller.realtime.kp": ({}, [-1.0]),
    "controller.realtime.kd": ({}, [-1.0]),
    "controller.spring": ({}, [-1.0]),
    "controller.damper": ({}, [-1.0]),
    "estimator.type": ({}, ["kalman"]),
    "estimator.position_process_stddev": ({}, [0.0, -1e-6]),
    "estimator.heading_process_stddev": ({}, [0.0, -1e-6]),
}
# List parameters of the wrong length (every one holds 2 values, or one per robot).
WRONG_LENGTHS: dict[str, list[list[Any]]] = {
    name: [[], [1.0], [1.0, 2.0, 3.0, 4.0]] for name, spec in SPECS.items() if spec.type == DOUBLES
}
WRONG_LENGTHS["formation.robots"] = [[]]


def _cases() -> list[tuple[str, str, dict[str, Any], Any]]:
    """(parameter, kind, context, value) for every bad value of every parameter."""
    out = []
    for spec in PARAMETERS:
        name = spec.name
        out += [(name, "wrong type", {}, v) for v in WRONG_TYPES[spec.type]]
        out += [(name, "nan", {}, NAN), (name, "+inf", {}, INF), (name, "-inf", {}, -INF)]
        if spec.type == DOUBLE:
            out.append((name, "huge int", {}, HUGE_INT))
        if spec.type == DOUBLES:
            default = list(spec.default)
            for i in range(len(default)):
                for bad in (NAN, INF, -INF):
                    out.append((name, f"{bad} at {i}", {}, [*default[:i], bad, *default[i + 1:]]))
        if RANGES.get(name) is not None:  # a name missing here fails the test below
            context, values = RANGES[name]
            out += [(name, "out of range", context, v) for v in values]
        out += [(name, "wrong length", {}, v) for v in WRONG_LENGTHS.get(name, [])]
    return out


CASES = _cases()


def test_every_parameter_has_a_range_decision():
    """A new parameter must be added to RANGES (with its range, or None and why)."""
    assert set(SPECS) - set(RANGES) == set(), "add these to RANGES"
    assert set(RANGES) - set(SPECS) == set(), "no longer parameters"
    assert len(CASES) > 8 * len(PARAMETERS)


def test_the_contexts_alone_are_good():
    for context, _ in filter(None, RANGES.values()):
        settings_from_values(context)


@pytest.mark.parametrize(
    ("name", "kind", "context", "value"), CASES,
    ids=[f"{n}-{k}-{i}" for i, (n, k, _, _) in enumerate(CASES)],
)
def test_bad_value_raises_a_parameter_error_naming_it(name, kind, context, value):
    with pytest.raises(ParameterError) as caught:
        settings_from_values({**context, name: value})
    assert caught.value.name == name, str(caught.value)
    line = str(caught.value)
    assert line.startswith(f"parameter '{name}': ") and "\n" not in line
    assert len(line) < 300, line


def test_a_file_lacking_parameters_takes_the_documented_defaults(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text("/**:\n  ros__parameters:\n    scenario:\n      duration: 2.0\n")
    settings = settings_from_values(read_parameter_file(path))
    assert settings.values["scenario.duration"] == 2.0
    for spec in PARAMETERS:
        if spec.name != "scenario.duration":
            assert settings.values[spec.name] == spec.default, spec.name


# ------------------------------------------------------------------------ parameter files
BAD_FILES: dict[str, str] = {
    "not-yaml": "/**:\n  ros__parameters:\n    a: [1, 2\n",
    "no-ros-parameters": "scenario:\n  duration: 2.0\n",
    "list-at-top": "- 1\n- 2\n",
    "list-for-ros-parameters": "/**:\n  ros__parameters: [1, 2]\n",
    "python-tag": "/**:\n  ros__parameters:\n    scenario:\n      name: "
                  "!!python/object/apply:os.system [\"touch {canary}\"]\n",
    "empty": "",
}


def _bad_file(tmp_path: Path, case: str) -> tuple[Path, Path]:
    """(the file, a canary path that must never be created: the python tag's payload)."""
    canary = tmp_path / "canary"
    if case == "directory":
        path = tmp_path / "dir.yaml"
        path.mkdir()
        return path, canary
    path = tmp_path / f"{case}.yaml"
    path.write_text(BAD_FILES[case].format(canary=canary))
    return path, canary


@pytest.mark.parametrize("case", [*BAD_FILES, "directory", "missing"])
def test_malformed_parameter_file_names_the_file(tmp_path, case):
    path, canary = (tmp_path / "missing.yaml", tmp_path / "canary") if case == "missing" \
        else _bad_file(tmp_path, case)
    with pytest.raises(ParameterError) as caught:
        read_parameter_file(path)
    assert path.name in str(caught.value) and "\n" not in str(caught.value)
    assert not canary.exists()


def test_unknown_parameter_in_a_file_is_refused(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("/**:\n  ros__parameters:\n    scenario:\n      durration: 2.0\n")
    with pytest.raises(ParameterError, match=r"scenario\.durration"):
        settings_from_values(read_parameter_file(path))


# --------------------------------------------------------------- real rclpy nodes in-process
FORMATION_NODES = {"plant": PlantNode, "controller": CtcControllerNode,
                   "planner": FormationPlannerNode}
NODE_CASES = [
    ("robot.body_mass", "heavy"),  # wrong type
    ("controller.kp", NAN),
    ("scenario.step_timeout", -1.0),  # out of range
    ("trajectory.center", [INF, 0.0]),
    ("formation.robots", "robot1"),  # a string, not a list
]


def _node(cls, ctx: Context, overrides: dict[str, Any], namespace: str = "/robot1"):
    return cls(context=ctx, namespace=namespace, use_global_arguments=False, enable_rosout=False,
               parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


@pytest.mark.parametrize("role", FORMATION_NODES)
@pytest.mark.parametrize(("name", "value"), NODE_CASES)
def test_formation_node_refuses_a_bad_parameter(context, role, name, value):
    with pytest.raises(NodeStartError) as caught:
        _node(FORMATION_NODES[role], context, {name: value})
    assert str(caught.value).startswith(f"parameter '{name}': ")


@pytest.mark.parametrize("role", ["plant", "controller"])
def test_robot_node_without_a_namespace_is_refused(context, role):
    with pytest.raises(NodeStartError, match="needs a robot namespace"):
        _node(FORMATION_NODES[role], context, {}, namespace="/")


@pytest.mark.parametrize("role", FORMATION_NODES)
def test_formation_node_takes_the_defaults_of_parameters_not_given(context, role):
    node = _node(FORMATION_NODES[role], context, {"scenario.duration": 2.0})
    try:
        assert node.settings.scenario.duration == 2.0
        for spec in PARAMETERS:
            if spec.name != "scenario.duration":
                value = node.get_parameter(spec.name).value
                value = list(value) if spec.type in (DOUBLES, STRINGS) else value
                assert value == spec.default, spec.name
    finally:
        node.destroy_node()


@pytest.fixture
def default_context():
    """The recorder and the player take rclpy's default context (and its global arguments)."""
    def start(*ros_args: str) -> None:
        rclpy.init(args=["node", "--ros-args", *ros_args])
    yield start
    if rclpy.ok():
        rclpy.shutdown()


@pytest.mark.parametrize(("name", "text"), [
    ("bag.max_bag_size", "abc"),  # wrong type
    ("bag.max_bag_duration", "nan"),
    ("bag.chunk_size", "-1"),  # out of range
    ("bag.compression", "lz4"),
])
def test_recorder_refuses_a_bad_parameter(default_context, tmp_path, name, text):
    from ddmr_formation_ros.nodes.bag_recorder_node import BagRecorderNode

    default_context("-p", f"bag.path:={tmp_path / 'bag'}", "-p", f"{name}:={text}",
                    "--disable-rosout-logs")
    with pytest.raises(ParameterError, match=rf"^parameter '{re.escape(name)}': "):
        BagRecorderNode()
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize("name", ["bag.path", "bag.exclude", "scenario.time_mode"])
def test_recorder_refuses_a_string_parameter_of_the_wrong_type(default_context, tmp_path, name):
    from ddmr_formation_ros.nodes.bag_recorder_node import BagRecorderNode

    args = ["-p", f"{name}:=3"]
    if name != "bag.path":
        args += ["-p", f"bag.path:={tmp_path / 'bag'}"]
    default_context(*args, "--disable-rosout-logs")
    with pytest.raises(ParameterError, match=rf"^parameter '{re.escape(name)}': "):
        BagRecorderNode()


def test_recorder_without_a_bag_path_is_refused(default_context):
    from ddmr_formation_ros.nodes.bag_recorder_node import BagRecorderNode

    default_context("--disable-rosout-logs")
    with pytest.raises(ParameterError, match=r"^parameter 'bag\.path': is required"):
        BagRecorderNode()


PLAYER_CASES = [
    ("play.rate", "x", True), ("play.loop", 1, True), ("play.topics", 5, True),
    ("play.regex", 5, True), ("bag.path", NAN, True), ("play.start_paused", NAN, True),
    ("play.rate", NAN, False), ("play.rate", INF, False), ("play.rate", 0.0, False),
    ("play.clock", -1.0, False), ("play.start_offset", NAN, False),
    ("play.wait_for_subscribers", -1.0, False), ("play.regex", "(", False),
]


@pytest.mark.parametrize(("name", "value", "named"), PLAYER_CASES)
def test_player_refuses_a_bad_parameter(name, value, named):
    """The player's options (options_from_parameters, what bag_player_node validates with):
    every refusal names the parameter (out-of-range ones also the CLI option)."""
    values = {**PlayOptions().parameters(), "bag.path": "/nonexistent", name: value}
    with pytest.raises(ParameterError, match=rf"^parameter '{re.escape(name)}': "):
        options_from_parameters(values)


def test_player_in_process_refuses_a_bad_rate(default_context):
    from ddmr_formation_ros.nodes.bag_player_node import BagPlayerNode

    default_context("--disable-rosout-logs")
    with pytest.raises(ParameterError, match=r"^parameter 'play\.rate': must be a number"):
        BagPlayerNode({"bag.path": "/nonexistent", "play.rate": "fast"})


# ------------------------------------------------------------------------ real processes
def _run(argv: list[str], timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          stdin=subprocess.DEVNULL)


def _node_argv(module: str, *ros_args: str) -> list[str]:
    return [sys.executable, "-m", f"ddmr_formation_ros.nodes.{module}", "--ros-args",
            "-r", "__ns:=/robot1", *ros_args]


def _last_line(r: subprocess.CompletedProcess) -> str:
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert lines, (r.returncode, r.stdout)
    assert "Traceback" not in r.stderr, r.stderr
    return lines[-1]


@pytest.mark.slow
@pytest.mark.parametrize(("module", "param", "text"), [
    ("plant_node", "robot.body_mass", "nan"),
    ("formation_planner_node", "formation.size", "inf"),
    ("ctc_controller_node", "controller.kd", "fast"),
])
def test_node_process_exits_2_naming_the_parameter(module, param, text):
    extra = ["-p", "formation.shape:=triangle"] if param == "formation.size" else []
    r = _run(_node_argv(module, *extra, "-p", f"{param}:={text}"))
    assert r.returncode == 2, r.stderr
    assert f"parameter '{param}'" in _last_line(r)


@pytest.mark.slow
@pytest.mark.parametrize(("param", "text"), [
    ("robot.body_mass", "nan"), ("controller.kp", "-.inf"), ("scenario.time_mode", "3"),
    ("no.such_parameter", "1.0"),
])
def test_launcher_exits_2_naming_the_parameter(tmp_path, param, text):
    r = _run([*CLI, "launch", "--scenario", "circle", "--bag", str(tmp_path / "bag"),
              "-p", f"{param}:={text}"])
    assert r.returncode == 2, r.stderr
    assert f"parameter '{param}'" in _last_line(r)
    assert not (tmp_path / "bag").exists()


@pytest.mark.slow
@pytest.mark.parametrize("case", ["not-yaml", "list-for-ros-parameters", "python-tag",
                                  "directory"])
def test_node_with_a_malformed_params_file_exits_2(tmp_path, case):
    """rcl parses --params-file: its refusal is one line naming the file, exit 2."""
    path, canary = _bad_file(tmp_path, case)
    r = _run(_node_argv("plant_node", "--params-file", str(path), "-p",
                        "graph.start_timeout:=0.5"))
    last = _last_line(r)
    if case == "python-tag":  # rcl reads the tag's list as a value; it never runs anything
        assert r.returncode == 2 and "scenario.name" in last, r.stderr
    else:
        assert r.returncode == 2, r.stderr
        assert path.name in last and "params file" in last, last
    assert not canary.exists()


@pytest.mark.slow
def test_node_with_an_unknown_parameter_warns_and_goes_on(tmp_path):
    """As ROS nodes do, a parameter the node does not have is ignored, but with a warning."""
    path = tmp_path / "typo.yaml"
    path.write_text("/**:\n  ros__parameters:\n    scenario:\n      durration: 2.0\n")
    r = _run(_node_argv("plant_node", "--params-file", str(path), "-p",
                        "graph.start_timeout:=0.5"))
    assert "ignored parameters scenario.durration" in r.stderr
    assert r.returncode == 3  # it ran, then timed out waiting for its peers (none here)


@pytest.mark.slow
@pytest.mark.parametrize("case", [*BAD_FILES, "directory", "missing"])
def test_launcher_with_a_malformed_config_exits_2(tmp_path, case):
    path, canary = (tmp_path / "missing.yaml", tmp_path / "canary") if case == "missing" \
        else _bad_file(tmp_path, case)
    r = _run([*CLI, "launch", "--config", str(path), "--bag", str(tmp_path / "bag")])
    assert r.returncode == 2, r.stderr
    assert path.name in _last_line(r)
    assert not canary.exists() and not (tmp_path / "bag").exists()
