"""``launch --pace X``: lockstep at most X times real time, the same bytes as unpaced.

The planner's log gives the wall time of the run proper ("all peers matched: starting" to
"run complete", ROS log stamps in s), without the process start and the recorder's final
acknowledgements. Only lower bounds are asserted on wall times: a loaded machine makes a run
slower, never faster.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from support import kill_all, payloads, run_cli, unique_config, wait_gone

pytestmark = pytest.mark.slow
SCENARIO = "circle"
DURATION = 2.0  # s of sim time
_LOG = re.compile(r"^\[INFO\] \[(?P<t>\d+\.\d+)\] \[formation_planner_node\]: (?P<what>.*)$")


def _run_wall_time(bag: Path) -> float:
    """Wall seconds from the planner's start (all peers matched) to its last step."""
    stamps = {}
    for line in (bag / "logs" / "formation_planner_node.log").read_text().splitlines():
        m = _LOG.match(line)
        if m and m["what"] in ("all peers matched: starting", "run complete"):
            stamps[m["what"]] = float(m["t"])
    return stamps["run complete"] - stamps["all peers matched: starting"]


def test_a_paced_run_takes_its_sim_time_and_records_the_same_bytes(tmp_path):
    cfg = unique_config(tmp_path, SCENARIO)
    try:
        bags = {}
        for name, extra in (("unpaced", ()), ("paced", ("--pace", "1"))):
            bags[name] = tmp_path / name
            r = run_cli("launch", "--config", str(cfg), "--duration", str(DURATION), "--quiet",
                        "--bag", str(bags[name]), *extra)
            assert r.returncode == 0, f"{name}: {r.stderr}"
        paced, unpaced = payloads(bags["paced"]), payloads(bags["unpaced"])
        assert len(paced) > 1000
        assert paced.keys() == unpaced.keys()
        differ = sorted({topic for topic, stamp in paced if paced[topic, stamp]
                         != unpaced[topic, stamp]})
        assert not differ, f"payloads differ on {differ}"
        # Step k goes out no earlier than t_k / pace after step 0: the last at 2 s.
        assert _run_wall_time(bags["paced"]) >= 0.95 * DURATION
    finally:
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))


@pytest.mark.parametrize("value", ["-1", "0.0001"])
def test_a_bad_pace_is_one_line_naming_it(tmp_path, value):
    r = run_cli("launch", "--scenario", SCENARIO, "--duration", "0.1", "--no-bag", "--pace",
                value)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "scenario.pace" in lines[0], r.stderr


def test_pace_is_refused_with_realtime(tmp_path):
    r = run_cli("launch", "--scenario", SCENARIO, "--duration", "0.1", "--no-bag", "--realtime",
                "--pace", "1")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--pace" in r.stderr
