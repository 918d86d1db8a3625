"""Leader-follower mode through the full graph: the followers' controllers wait for the
leader's odom too, and the graph records the same bytes as simulate."""

from __future__ import annotations

import numpy as np
import pytest
from support import kill_all, payloads, run_cli, unique_config, wait_gone

from ddmr_formation_ros.bag.reader import read_run

pytestmark = pytest.mark.slow
DURATION = "1.0"


@pytest.mark.parametrize(
    ("composed", "extra"),
    [
        (False, ()),
        # the push moved into the 1 s window, so the graph also shows the disturbed follower
        (True, ("-p", "push.start:=0.3", "-p", "push.duration:=0.4")),
    ],
)
def test_sbc_launch_records_what_simulate_writes(tmp_path, composed, extra):
    cfg = unique_config(tmp_path, "circle_push_sbc")
    try:
        graph = run_cli("launch", "--config", str(cfg), "--duration", DURATION, "--quiet",
                        "--bag", str(tmp_path / "graph"), *extra,
                        *(["--composed"] if composed else []))
        assert graph.returncode == 0, graph.stderr
        offline = run_cli("simulate", "--config", str(cfg), "--duration", DURATION, "--quiet",
                          "--out", str(tmp_path / "offline"), *extra)
        assert offline.returncode == 0, offline.stderr
        assert graph.stdout.split("\n", 1)[1] == offline.stdout.split("\n", 1)[1]
        a, b = payloads(tmp_path / "graph"), payloads(tmp_path / "offline")
        assert a.keys() == b.keys()
        different = [k for k in a if a[k] != b[k]]
        assert not different, f"{len(different)} payloads differ, first {different[:3]}"
        run = read_run(tmp_path / "graph")
        for robot in run.robots.values():
            assert robot.t.size == round(float(DURATION) / 0.01) + 1
            assert np.all(np.isfinite(robot.x))
        if extra:  # robot2 really was pushed off its slot
            r2 = run.robots["robot2"]
            assert np.hypot(r2.xd - r2.x, r2.yd - r2.y).max() > 5e-3
    finally:
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))
