"""``ddmr-formation simulate`` and ``metrics`` as a user runs them (subprocesses, 2 s runs).

Every run of the module is started at once in a module fixture (they are independent
processes), then each test inspects the bags: layout and metadata, topics and types of
docs/interfaces.md, the lockstep stamps t_k = k D, metrics table = ``metrics --json``,
reading back with rosbags and with the mcap library, determinism, --config and -p.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.core.metrics import EFFORT_COLUMNS, format_value

CLI = str(Path(sys.executable).with_name("ddmr-formation"))
SCENARIOS = ("circle", "circle_disturbed", "eight", "eight_disturbed")
DURATION = 2.0
D_NS = 10_000_000  # the scenarios' control period, 0.01 s
STEPS = round(DURATION * 1e9 / D_NS)  # N: stamps t_0 .. t_N
MARKER_EVERY = 10  # formation.marker_period 0.1 s / D
ROBOTS = ("robot1", "robot2", "robot3")
ROBOT_TYPES = {
    "ground_truth": "nav_msgs/msg/Odometry",
    "odom": "nav_msgs/msg/Odometry",
    "joint_states": "sensor_msgs/msg/JointState",
    "wheel_torque_cmd": "sensor_msgs/msg/JointState",
    "reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "tracking_error": "geometry_msgs/msg/Vector3Stamped",  # published by the planner
}
GRAPH_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/formation/state": "nav_msgs/msg/Odometry",
    "/formation/progress": "sensor_msgs/msg/TimeReference",
    "/formation/markers": "visualization_msgs/msg/MarkerArray",
}
TF_TYPES = (
    {"/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"}
    if protocol.TF_AVAILABLE else {}
)
"""/tf every step (formation.tf_period 0), /tf_static once at t_0, where tf2_msgs is there
(`make venv` builds it from interfaces/tf2_msgs)."""
EXPECTED_TOPICS = {
    **{f"/{r}/{n}": t for r in ROBOTS for n, t in ROBOT_TYPES.items()},
    **GRAPH_TYPES,
    **TF_TYPES,
}
WHEELS = ["right_wheel_joint", "left_wheel_joint"]


def _env() -> dict[str, str]:
    return dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env()
    )


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``ddmr-formation ARGS`` and return the completed process."""
    return subprocess.run(
        [CLI, *args], capture_output=True, text=True, env=_env(), timeout=timeout, check=False
    )


class Run:
    """One finished ``simulate``: its bag, exit status and output."""

    def __init__(self, bag: Path, proc: subprocess.Popen) -> None:
        self.bag = bag
        self.stdout, self.stderr = proc.communicate(timeout=180)
        self.returncode = proc.returncode


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Run]:
    """Every simulate of this module, started together.

    Keys: the four scenarios; ``repeat`` (circle_disturbed again); ``config`` (circle from a
    copy of its scenario file); ``kp`` (circle with -p controller.kp:=400.0).
    """
    root = tmp_path_factory.mktemp("simulate")
    from ddmr_formation_ros.settings import scenario_file

    config = root / "my_circle.yaml"
    shutil.copyfile(scenario_file("circle"), config)
    common = ("--duration", str(DURATION), "--quiet")
    jobs = {name: ("--scenario", name) for name in SCENARIOS}
    jobs["repeat"] = ("--scenario", "circle_disturbed")
    jobs["config"] = ("--config", str(config))
    jobs["kp"] = ("--scenario", "circle", "-p", "controller.kp:=400.0")
    procs = {
        key: (root / key, _start("simulate", *args, *common, "--out", str(root / key)))
        for key, args in jobs.items()
    }
    return {key: Run(bag, proc) for key, (bag, proc) in procs.items()}


def read_raw(bag: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time ns, payload) of every message, in the bag's order."""
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def parse_table(stdout: str) -> dict[str, list[str]]:
    """Rows of the printed metrics table: robot or edge name -> its cells (a robot's first
    row: its tracking figures; see :func:`parse_effort` for the second)."""
    rows: dict[str, list[str]] = {}
    for line in stdout.splitlines():
        cells = line.split()
        if cells and (cells[0] in ROBOTS or re.fullmatch(r"robot\d-robot\d|formation", cells[0])):
            rows.setdefault(cells[0], cells[1:])
    return rows


def parse_effort(stdout: str) -> dict[str, list[str]]:
    """Rows of the table's effort block: robot -> its cells."""
    block = stdout.split("\neffort (after ", 1)[1].split("\n\n", 1)[0]
    return {cells[0]: cells[1:] for line in block.splitlines()
            if (cells := line.split()) and cells[0] in ROBOTS}


def close(text: str, value: float, digits: int) -> bool:
    """Whether a printed number (digits after the point, e or f form) rounds ``value``; a
    precision floor ``<1e-24`` holds every value of smaller magnitude."""
    if text.startswith("<"):
        return abs(value) < float(text[1:])
    printed = float(text)
    if "e" in text:
        return math.isclose(printed, value, rel_tol=0.51 * 10.0**-digits, abs_tol=1e-300)
    return abs(printed - value) <= 0.51 * 10.0**-digits


# ------------------------------------------------------------------------------ per scenario


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_simulate_exits_zero_and_prints_a_table(runs: dict[str, Run], scenario: str) -> None:
    run = runs[scenario]
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    assert f"bag: {run.bag}" in run.stdout
    rows = parse_table(run.stdout)
    assert set(ROBOTS) <= set(rows), run.stdout
    assert {"robot1-robot2", "robot1-robot3", "robot2-robot3", "formation"} <= set(rows)
    for robot in ROBOTS:
        assert len(rows[robot]) == 7, rows[robot]  # ... settling, MSE e_x/e_y after 5 s


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_bag_layout_and_metadata(runs: dict[str, Run], scenario: str) -> None:
    bag = runs[scenario].bag
    assert sorted(p.name for p in bag.iterdir()) == sorted(["metadata.yaml", f"{bag.name}_0.mcap"])
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    listed = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
        for t in info["topics_with_message_count"]
    }
    assert listed == EXPECTED_TOPICS
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    per_step = STEPS + 1
    expected = {t: per_step for t in EXPECTED_TOPICS}
    expected["/formation/markers"] = STEPS // MARKER_EVERY + 1
    if TF_TYPES:
        expected["/tf_static"] = 1
    assert counts == expected
    assert info["message_count"] == sum(expected.values())
    assert info["duration"]["nanoseconds"] == STEPS * D_NS
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_topics_types_and_lockstep_stamps(runs: dict[str, Run], scenario: str) -> None:
    bag = runs[scenario].bag
    stamps: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == EXPECTED_TOPICS
        for conn, log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.setdefault(conn.topic, []).append(log_ns)
            if conn.topic == "/clock":
                header_stamps = [msg.clock]
            elif conn.topic == "/formation/markers":
                assert msg.markers
                header_stamps = [m.header.stamp for m in msg.markers]
            elif conn.topic in TF_TYPES:
                assert msg.transforms
                header_stamps = [t.header.stamp for t in msg.transforms]
            else:
                header_stamps = [msg.header.stamp]
            for st in header_stamps:
                assert st.sec * 1_000_000_000 + st.nanosec == log_ns, (conn.topic, log_ns)
            if conn.msgtype == "sensor_msgs/msg/JointState":
                assert list(msg.name) == WHEELS
                assert len(msg.effort) == 2
                if conn.topic.endswith("/joint_states"):
                    assert len(msg.position) == len(msg.velocity) == 2
            if conn.msgtype == "nav_msgs/msg/Odometry":
                assert msg.header.frame_id == "world"
                if conn.topic.startswith("/robot"):
                    assert msg.child_frame_id == f"{conn.topic.split('/')[1]}/base_link"
            if conn.topic.endswith("/reference"):
                assert len(msg.points) == 1
                assert msg.header.frame_id == "world"
    steps = [k * D_NS for k in range(STEPS + 1)]
    for topic in EXPECTED_TOPICS:
        if topic == "/formation/markers":
            assert stamps[topic] == steps[::MARKER_EVERY]
        elif topic == "/tf_static":
            assert stamps[topic] == [0]
        else:
            assert stamps[topic] == steps, topic


@pytest.fixture(scope="module")
def metrics_json(runs: dict[str, Run]) -> dict[str, dict]:
    """``metrics BAG --json`` of each scenario's bag (run together)."""
    procs = {s: _start("metrics", str(runs[s].bag), "--json") for s in SCENARIOS}
    out = {}
    for scenario, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 0, stderr
        out[scenario] = json.loads(stdout)
    return out


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_metrics_json_equals_the_table(
    runs: dict[str, Run], metrics_json: dict[str, dict], scenario: str
) -> None:
    doc = metrics_json[scenario]
    assert set(doc["robots"]) == set(ROBOTS)
    rows = parse_table(runs[scenario].stdout)
    for robot in ROBOTS:
        m = doc["robots"][robot]
        for key in ("mse_x", "mse_y", "max_abs_error", "rmse", "settling_time"):
            assert key in m
        assert m["samples"] == STEPS + 1
        for key in ("mse_x", "mse_y", "rmse", "max_abs_error"):
            assert isinstance(m[key], float) and math.isfinite(m[key]) and m[key] >= 0
        assert m["rmse"] == pytest.approx(math.sqrt(m["mse_x"] + m["mse_y"]), rel=1e-12)
        assert m["max_abs_error"] >= m["rmse"]
        mse_x, mse_y, rmse, max_e, settle, late_x, late_y = rows[robot]
        for cell, key in ((late_x, "mse_x_settled"), (late_y, "mse_y_settled")):
            if m[key] is None:  # a run shorter than SETTLED_AFTER
                assert cell == "-"
            else:
                assert close(cell, m[key], 4), (robot, cell, m[key])
        assert close(mse_x, m["mse_x"], 4), (robot, mse_x, m["mse_x"])
        assert close(mse_y, m["mse_y"], 4), (robot, mse_y, m["mse_y"])
        assert close(rmse, m["rmse"], 3)
        assert close(max_e, m["max_abs_error"], 3)
        if m["settling_time"] is None:
            assert settle == "never"
        else:
            assert close(settle, m["settling_time"], 2)
    effort = parse_effort(runs[scenario].stdout)
    for robot in ROBOTS:
        m = doc["robots"][robot]
        for cell, (key, _) in zip(effort[robot], EFFORT_COLUMNS, strict=True):
            assert cell == format_value(m[key]), (robot, key, cell, m[key])
            assert m[key] is not None, (robot, key)  # simulate records all they need
    edges = {f"{e['a']}-{e['b']}": e for e in doc["formation"]["edges"]}
    for name, edge in edges.items():
        rms, worst = rows[name]
        assert close(rms, edge["rms_error"], 3) and close(worst, edge["max_error"], 3)


def test_disturbance_shows_in_the_metrics(metrics_json: dict[str, dict]) -> None:
    """Friction and noise make the team's tracking clearly worse than undisturbed."""

    def team_mse(doc: dict) -> float:
        return sum(m["mse_x"] + m["mse_y"] for m in doc["robots"].values())

    for plain, disturbed in (("circle", "circle_disturbed"), ("eight", "eight_disturbed")):
        a, b = team_mse(metrics_json[plain]), team_mse(metrics_json[disturbed])
        assert b > 4 * a, (plain, a, b)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_bag_reads_with_mcap_ros2(runs: dict[str, Run], scenario: str) -> None:
    bag = runs[scenario].bag
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    count = 0
    topics: dict[str, str] = {}
    with (bag / f"{bag.name}_0.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            topics[channel.topic] = schema.name
            assert decoded is not None
            if channel.topic != "/clock":
                stamp = (decoded.markers[0].header.stamp if channel.topic == "/formation/markers"
                         else decoded.transforms[0].header.stamp if channel.topic in TF_TYPES
                         else decoded.header.stamp)
                assert stamp.sec * 1_000_000_000 + stamp.nanosec == message.log_time
            count += 1
    assert count == info["message_count"]
    assert topics == EXPECTED_TOPICS


# ------------------------------------------------------------------ determinism and options


def test_simulate_is_deterministic(runs: dict[str, Run]) -> None:
    """Two runs of the disturbed (noisy) circle write byte-identical messages."""
    first, second = runs["circle_disturbed"], runs["repeat"]
    assert first.returncode == second.returncode == 0
    a, b = read_raw(first.bag), read_raw(second.bag)
    assert len(a) == len(b) > 0
    for ma, mb in zip(a, b, strict=True):
        assert ma == mb, (ma[0], ma[1])
    assert parse_table(first.stdout) == parse_table(second.stdout)


def test_noise_changes_odom_but_not_ground_truth_stamps(runs: dict[str, Run]) -> None:
    """In the disturbed run the measured odom differs from ground truth; undisturbed it is equal
    (pose and twist: the odom's covariances are its own, the ground truth's zero)."""
    for scenario, noisy in (("circle", False), ("circle_disturbed", True)):
        msgs = read_raw(runs[scenario].bag)
        gt = [messages.decode_odometry(m[2]) for m in msgs if m[0] == "/robot2/ground_truth"]
        odom = [messages.decode_odometry(m[2]) for m in msgs if m[0] == "/robot2/odom"]
        assert len(gt) == len(odom) == STEPS + 1
        differ = sum(g != o for g, o in zip(gt, odom, strict=True))
        assert (differ > STEPS // 2) if noisy else (differ == 0), (scenario, differ)


def test_config_file_copy_gives_the_same_run(runs: dict[str, Run]) -> None:
    run = runs["config"]
    assert run.returncode == 0, run.stderr
    assert read_raw(run.bag) == read_raw(runs["circle"].bag)
    assert parse_table(run.stdout) == parse_table(runs["circle"].stdout)


def test_param_override_changes_the_result(runs: dict[str, Run]) -> None:
    run = runs["kp"]
    assert run.returncode == 0, run.stderr
    base = read_raw(runs["circle"].bag)
    changed = read_raw(run.bag)
    assert [m[:2] for m in base] == [m[:2] for m in changed]  # same topics and stamps
    torques = [(a[2], b[2]) for a, b in zip(base, changed, strict=True)
               if a[0] == "/robot2/wheel_torque_cmd"]
    assert sum(x != y for x, y in torques) > STEPS // 2
    assert parse_table(run.stdout)["robot2"] != parse_table(runs["circle"].stdout)["robot2"]
