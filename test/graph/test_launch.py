"""The full ROS graph through the launcher: same numbers as simulate, clean-up.

Repeated runs and graphs on parallel domain ids: test_determinism.py.

Real rclpy, real DDS (this session's ROS_DOMAIN_ID, localhost only), real bags.
"""

from __future__ import annotations

import math
import signal
import subprocess
import time

import numpy as np
import pytest
from support import (
    CLI,
    REPO,
    assert_consecutive_steps,
    kill_all,
    payloads,
    run_cli,
    unique_config,
    wait_gone,
)

from ddmr_formation_ros.bag.reader import open_bag, read_run

pytestmark = pytest.mark.slow
DURATION = "1.0"


@pytest.mark.parametrize(
    ("scenario", "composed"),
    [("circle", False), ("circle_disturbed", True), ("eight", True), ("eight_disturbed", False)],
)
def test_launch_records_what_simulate_writes(tmp_path, scenario, composed):
    cfg = unique_config(tmp_path, scenario)
    try:
        graph = run_cli("launch", "--config", str(cfg), "--duration", DURATION, "--quiet",
                        "--bag", str(tmp_path / "graph"), *(["--composed"] if composed else []))
        assert graph.returncode == 0, graph.stderr
        assert "MSE e_x" in graph.stdout
        offline = run_cli("simulate", "--config", str(cfg), "--duration", DURATION, "--quiet",
                          "--out", str(tmp_path / "offline"))
        assert offline.returncode == 0, offline.stderr
        # The same metrics table is printed for both.
        assert graph.stdout.split("\n", 1)[1] == offline.stdout.split("\n", 1)[1]
        a, b = payloads(tmp_path / "graph"), payloads(tmp_path / "offline")
        assert a.keys() == b.keys()
        different = [k for k in a if a[k] != b[k]]
        assert not different, f"{len(different)} payloads differ, first {different[:3]}"
        # And so the ground truth agrees to 1e-9 m at every step (here: exactly).
        ra, rb = read_run(tmp_path / "graph"), read_run(tmp_path / "offline")
        for name in ra.robots:
            assert ra.robots[name].t.size == round(float(DURATION) / 0.01) + 1
            for f in ("x", "y", "yaw"):
                diff = np.abs(getattr(ra.robots[name], f) - getattr(rb.robots[name], f))
                assert diff.max() <= 1e-9
    finally:
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))


def _start_launch(cfg, bag, *extra):
    return subprocess.Popen(
        [*CLI, "launch", "--config", str(cfg), "--duration", "60", "--bag", str(bag), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        stdin=subprocess.DEVNULL,
    )


def _wait_for_steps(bag_logs, timeout=60.0):
    """Wait until the planner reports sim time past 1 s (the graph is running)."""
    log = bag_logs / "formation_planner_node.log"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and "progress t=1.000" in log.read_text():
            return
        time.sleep(0.1)
    raise AssertionError(f"the graph did not start: {log}")


@pytest.mark.parametrize("composed", [False, True])
def test_ctrl_c_stops_the_graph_and_keeps_the_bag(tmp_path, composed):
    cfg = unique_config(tmp_path, "eight")
    bag = tmp_path / "run"
    proc = _start_launch(cfg, bag, "--quiet", *(["--composed"] if composed else []))
    try:
        log = tmp_path / "run" / "logs" / (
            "formation_container.log" if composed else "formation_planner_node.log"
        )
        deadline = time.monotonic() + 60
        while not (log.exists() and "progress t=1.000" in log.read_text()):
            assert time.monotonic() < deadline, "the graph did not start"
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "interrupted" in err
        assert assert_consecutive_steps(bag) > 10
        run = read_run(bag)
        assert all(math.isfinite(r.x[-1]) for r in run.robots.values())
    finally:
        if proc.poll() is None:
            proc.kill()
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))


def test_realtime_keeps_sim_time_with_wall_time(tmp_path):
    cfg = unique_config(tmp_path, "circle")
    bag = tmp_path / "rt"
    try:
        t0 = time.monotonic()
        r = run_cli("launch", "--config", str(cfg), "--duration", "8", "--realtime",
                    "--composed", "--quiet", "--bag", str(bag))
        assert r.returncode == 0, r.stderr
        assert time.monotonic() - t0 >= 8.0
        with open_bag(bag) as b:
            marks = [(m.header.stamp, m.time_ref) for _, _, _, m in
                     b.messages(["/formation/progress"])]
        ns = [(a.sec * 10**9 + a.nanosec, s.sec * 10**9 + s.nanosec) for a, s in marks]
        (w0, s0), (w1, s1) = ns[0], ns[-1]
        assert (w1 - w0) > 7.5e9
        assert abs((s1 - s0) / (w1 - w0) - 1.0) < 0.02
        run = read_run(bag)
        for robot in run.robots.values():
            assert np.all(np.isfinite(robot.x))
            assert np.nanmax(np.hypot(robot.xd - robot.x, robot.yd - robot.y)) < 0.2
    finally:
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))


def test_realtime_ends_cleanly_and_without_clock(tmp_path):
    """A normal real-time end (the planner ends, the launcher stops the others with SIGINT)
    logs no exception: a timer that fires while the context shuts down publishes nothing. And
    real time runs on the system clock: there is no /clock to record."""
    cfg = unique_config(tmp_path, "circle")
    try:
        for i in range(3):
            bag = tmp_path / f"rt{i}"
            r = run_cli("launch", "--config", str(cfg), "-p", "scenario.time_mode:=realtime",
                        "-p", "scenario.duration:=3", "--quiet", "--bag", str(bag))
            assert r.returncode == 0, r.stderr
            logs = sorted((bag / "logs").glob("*.log"))
            assert logs
            for log in logs:
                text = log.read_text()
                assert "Exception" not in text and "FATAL" not in text, (i, log.name, text)
            topics = {topic for topic, _ in payloads(bag)}
            assert "/robot1/odom" in topics and "/clock" not in topics
    finally:
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))
