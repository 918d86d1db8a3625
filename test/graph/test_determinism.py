"""Determinism and isolation of the lockstep graph (real rclpy, real DDS, real bags).

* The same noisy scenario run five times through the graph, with the process layout (one
  process per node / composed) and the executor (events / single_threaded) varied between
  runs, records the same payload bytes on every topic at every step each time, and they are
  those ``simulate`` writes. (test_launch.py compares each shipped scenario once with simulate.)
* Two graphs started at the same moment on two domain ids, one with another noise seed (same
  topics and stamps, different odometry bytes, so any message crossing over would show as a
  duplicate, a count or a payload that differs): each bag holds exactly its own run.
"""

from __future__ import annotations

import os
import subprocess

import pytest
from domain_coordinator import domain_id
from support import CLI, REPO, kill_all, payloads, run_cli, unique_config, wait_gone

from ddmr_formation_ros import protocol
from ddmr_formation_ros.jobs.bench import expected_messages
from ddmr_formation_ros.settings import load_settings

pytestmark = pytest.mark.slow
SCENARIO = "circle_disturbed"  # friction and seeded measurement noise on
DURATION = "1.0"
# (composed, executor) of the five runs: the layout and the executor must not matter (the
# parallel-domain test below runs two more graphs with one process per node).
RUNS = [(False, "events"), (True, "events"), (True, "single_threaded"),
        (False, "single_threaded"), (True, "events")]


def _simulate(cfg, out, *params: str) -> dict:
    r = run_cli("simulate", "--config", str(cfg), "--duration", DURATION, "--quiet",
                "--out", str(out), *params)
    assert r.returncode == 0, r.stderr
    return payloads(out)


def _differing(a: dict, b: dict) -> str:
    """'' when both bags hold the same messages, else what differs (for the assertion)."""
    if a.keys() != b.keys():
        return (f"{len(a.keys() - b.keys())} messages only in the first, "
                f"{len(b.keys() - a.keys())} only in the second")
    diff = [k for k in a if a[k] != b[k]]
    return f"{len(diff)} payloads differ, first {diff[:3]}" if diff else ""


def test_five_lockstep_runs_record_the_same_bytes_as_simulate(tmp_path):
    cfg = unique_config(tmp_path, SCENARIO)
    try:
        offline = _simulate(cfg, tmp_path / "offline")
        assert len(offline) > 1500
        for i, (composed, executor) in enumerate(RUNS):
            bag = tmp_path / f"run{i}"
            r = run_cli("launch", "--config", str(cfg), "--duration", DURATION, "--quiet",
                        "--bag", str(bag), "-p", f"graph.executor:={executor}",
                        *(["--composed"] if composed else []))
            assert r.returncode == 0, f"run {i}: {r.stderr}"
            problem = _differing(payloads(bag), offline)
            assert not problem, f"run {i} (composed={composed}, {executor}): {problem}"
            assert any((bag / "logs").glob("*.log")), "the node logs are inside the bag"
        # Nothing was written beside the bags (the logs went into them).
        assert {p.name for p in tmp_path.iterdir()} == {
            cfg.name, "offline", *(f"run{i}" for i in range(len(RUNS)))}
    finally:
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))


def _start(cfg, bag, domain: int, *params: str) -> subprocess.Popen:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    return subprocess.Popen(
        [*CLI, "launch", "--config", str(cfg), "--duration", DURATION, "--quiet",
         "--bag", str(bag), *params],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        stdin=subprocess.DEVNULL, env=env,
    )


def test_graphs_on_two_domains_at_once_do_not_hear_each_other(tmp_path):
    cfg_a = unique_config(tmp_path, SCENARIO)
    cfg_b = unique_config(tmp_path, SCENARIO)
    seed_b = ("-p", "noise.seed:=7")  # the same topics and stamps, other odometry bytes
    procs: list[subprocess.Popen] = []
    try:
        with domain_id() as dom_a, domain_id() as dom_b:
            assert dom_a != dom_b
            procs = [_start(cfg_a, tmp_path / "a", dom_a), _start(cfg_b, tmp_path / "b", dom_b,
                                                                  *seed_b)]
            for p in procs:
                _, err = p.communicate(timeout=180)
                assert p.returncode == 0, err
        solo_a = _simulate(cfg_a, tmp_path / "solo_a")
        solo_b = _simulate(cfg_b, tmp_path / "solo_b", *seed_b)
        # The check can see cross-talk: the two runs differ in their odometry bytes.
        assert _differing(solo_a, solo_b)
        settings, _ = load_settings(None, cfg_a, {"scenario.duration": float(DURATION)})
        topics = {t for t, _ in protocol.all_topics(settings.robots)}
        for name, solo in (("a", solo_a), ("b", solo_b)):
            got = payloads(tmp_path / name)
            assert {t for t, _ in got} == topics, name
            assert len(got) == expected_messages(settings), name
            problem = _differing(got, solo)
            assert not problem, f"bag {name}: {problem}"
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
        kill_all(str(cfg_a))
        kill_all(str(cfg_b))
    assert not wait_gone(str(cfg_a))
    assert not wait_gone(str(cfg_b))
