"""The recorder killed with SIGKILL in the middle of a lockstep run: `reindex` recovers the bag.

Real rclpy, real DDS (this session's ROS_DOMAIN_ID, localhost only): the acceptance test of
the bags' data safety. Every process started is found by the test's unique config path in its
command line and is gone at the end.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from support import (
    CLI,
    REPO,
    assert_consecutive_steps,
    complete_chunk_messages,
    kill_all,
    payloads,
    processes_with,
    run_cli,
    unique_config,
    wait_gone,
)

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import open_bag

pytestmark = pytest.mark.slow

_PROGRESS = re.compile(r"progress t=([0-9.]+)")


def _sim_time(log: Path) -> float:
    """The latest sim time (s) the planner reported in its log, 0 before the first."""
    if not log.exists():
        return 0.0
    found = _PROGRESS.findall(log.read_text(errors="replace"))
    return float(found[-1]) if found else 0.0


def test_sigkilled_recorder_bag_is_recovered_by_reindex(tmp_path: Path) -> None:
    cfg = unique_config(tmp_path, "circle")
    bag = tmp_path / "run"
    proc = subprocess.Popen(
        [*CLI, "launch", "--config", str(cfg), "--duration", "60", "--bag", str(bag), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        stdin=subprocess.DEVNULL,
    )
    try:
        log = tmp_path / "run" / "logs" / "formation_planner_node.log"
        deadline = time.monotonic() + 120
        while _sim_time(log) < 10.0:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the graph did not reach 10 s of sim time"
            time.sleep(0.05)
        recorders = [pid for pid, cmd in processes_with(str(cfg)) if "bag_recorder_node" in cmd]
        assert len(recorders) == 1
        os.kill(recorders[0], signal.SIGKILL)
        killed_at = _sim_time(log)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=60)
        assert proc.returncode == 1, err
        assert "bag_recorder_node was killed by SIGKILL" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))

    # What the killed recorder left: one MCAP file without footer and no metadata.yaml.
    data = bag / "run_0.mcap"
    assert sorted(p.name for p in bag.iterdir()) == ["logs", "run_0.mcap"]
    raw = data.read_bytes()
    assert raw.startswith(b"\x89MCAP0\r\n") and not raw.endswith(b"\x89MCAP0\r\n")
    with pytest.raises(BagError, match="reindex"):
        open_bag(bag)
    expected = complete_chunk_messages(data)

    r = run_cli("reindex", str(bag))
    assert r.returncode == 0, r.stderr
    assert f"run_0.mcap: recovered {expected} messages" in r.stdout
    assert (bag / "run_0.mcap.orig").read_bytes() == raw

    # Opens in rosbags and in the mcap library, with every message of every complete chunk.
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == expected == reader.message_count
    with data.open("rb") as f:
        mcap = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = mcap.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == expected
        assert sum(1 for _ in mcap.iter_decoded_messages()) == expected
    # Every step from 0 without a gap on every topic, at least 5 s of them, and at most a
    # chunk (768 KiB, about 1 s of sim time here) plus what was in flight lost at the end.
    steps = assert_consecutive_steps(bag)
    assert steps >= 500
    assert steps * 0.01 > killed_at - 3.0, (steps, killed_at)
    # And byte for byte what simulate writes for those steps.
    offline = tmp_path / "offline"
    s = run_cli("simulate", "--config", str(cfg), "--duration", "60", "--quiet",
                "--out", str(offline))
    assert s.returncode == 0, s.stderr
    got, full = payloads(bag), payloads(offline)
    assert len(got) == expected
    assert all(full[key] == value for key, value in got.items())


def test_recorder_rejects_bad_bag_options(tmp_path: Path) -> None:
    marker = str(tmp_path / "bad")
    cmd = [*CLI[:1], "-m", "ddmr_formation_ros.nodes.bag_recorder_node", "--ros-args",
           "-p", f"bag.path:={marker}", "-p", "bag.compression:=lz4"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=REPO,
                           stdin=subprocess.DEVNULL)
        assert r.returncode == 2, r.stderr
        assert "parameter 'bag.compression': must be one of none, zstd" in r.stderr
        assert not Path(marker).exists()
    finally:
        kill_all(marker)
    assert not wait_gone(marker)
