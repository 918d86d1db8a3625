"""Helpers of the tests that start processes: run the CLI, find processes, compare bags."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from ddmr_formation_ros.bag.reader import open_bag

REPO = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "ddmr_formation_ros.cli.main"]
LOGS = "logs"  # the node logs' folder in the bag directory
_PROGRESS = re.compile(r"progress t=([0-9.]+)")


def unique_config(tmp_path: Path, scenario: str) -> Path:
    """A copy of a shipped scenario file at a path unique to this test: every process the
    test starts carries it in its command line, so the test can find them by it."""
    dst = tmp_path / f"{scenario}-{os.getpid()}-{time.monotonic_ns()}.yaml"
    shutil.copy(REPO / "config" / f"{scenario}.yaml", dst)
    return dst


def processes_with(marker: str) -> list[tuple[int, str]]:
    """(pid, command line) of every live process whose command line contains marker."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().split(")")[-1].split()[0]
        except OSError:
            continue
        if marker in cmd and state != "Z":
            out.append((int(entry.name), cmd))
    return out


def kill_all(marker: str) -> None:
    """Clean-up of last resort: SIGKILL whatever a failed test left behind."""
    for pid, _ in processes_with(marker):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def wait_gone(marker: str, timeout: float = 10.0) -> list[tuple[int, str]]:
    """Wait until no process carries marker; returns those still there after timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = processes_with(marker)
        if not left:
            return []
        time.sleep(0.1)
    return processes_with(marker)


def run_cli(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    """Run ``ddmr-formation ARGS`` to its end."""
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO, stdin=subprocess.DEVNULL)


def run_ok(*args: str) -> str:
    """Run ``ddmr-formation ARGS``; it must exit 0. Returns its stdout."""
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def payloads(bag: Path) -> dict[tuple[str, int], bytes]:
    """Every message of a bag keyed by (topic, log time)."""
    out = {}
    with open_bag(bag) as b:
        for topic, _, log_time, raw in b.raw_messages():
            key = (topic, log_time)
            assert key not in out, f"two messages on {topic} at {log_time}"
            out[key] = bytes(raw)
    return out


def assert_consecutive_steps(bag: Path, period_ns: int = 10_000_000) -> int:
    """Every per-step topic holds the steps 0, 1, ..., n-1 without a gap; returns min n.

    Not per step: the markers (every marker_period) and /tf_static (once, at the start)."""
    stamps: dict[str, list[int]] = {}
    with open_bag(bag) as b:
        for topic, _, log_time, _ in b.raw_messages():
            if topic not in ("/formation/markers", "/tf_static"):
                stamps.setdefault(topic, []).append(log_time)
    assert stamps, f"{bag} holds no messages"
    for topic, ts in stamps.items():
        expected = [k * period_ns for k in range(len(ts))]
        assert sorted(ts) == expected, f"{topic}: steps missing or repeated"
    return min(len(ts) for ts in stamps.values())


def complete_chunk_messages(path: Path) -> int:
    """Messages in the chunks that lie wholly in a (cut) MCAP file, counted independently of
    the package with the mcap library: what a recovery of that file must give back."""
    n = 0
    with path.open("rb") as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    if len(record.data) != record.uncompressed_size:
                        break  # the cut one: the reader returns its data short
                    n += sum(isinstance(r, Message) for r in breakup_chunk(record))
        except Exception:  # the file ends inside a record header: the chunks before it count
            pass
    return n


# -- running graphs -----------------------------------------------------------------------
def sim_time(log: Path) -> float:
    """The latest time (s) the planner reported in its log, -1 before the first report."""
    if not log.exists():
        return -1.0
    found = _PROGRESS.findall(log.read_text(errors="replace"))
    return float(found[-1]) if found else -1.0


def wait_progress(proc: subprocess.Popen, log: Path, t: float, timeout: float = 90.0) -> float:
    """Wait until the planner reports time >= t (s); returns the time it reported."""
    deadline = time.monotonic() + timeout
    while (now := sim_time(log)) < t:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"the graph did not reach t = {t} s: {log}"
        time.sleep(0.02)
    return now


def wait_started(proc: subprocess.Popen, log: Path, timeout: float = 90.0) -> None:
    """Real time: wait until the planner has started the run ("all peers matched: starting";
    its progress lines come every 100 ticks, which take long on a loaded machine)."""
    deadline = time.monotonic() + timeout
    while not (log.exists() and "all peers matched: starting" in log.read_text()):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"the real-time run did not start: {log}"
        time.sleep(0.02)


@contextlib.contextmanager
def launch_graph(tmp_path: Path, scenario: str,
                 *args: str) -> Iterator[tuple[subprocess.Popen, Path]]:
    """``ddmr-formation launch`` on a unique copy of ``scenario``, bag tmp_path/run; yields
    (process, config path). Afterwards every process carrying the path is gone."""
    cfg = unique_config(tmp_path, scenario)
    cmd = [*CLI, "launch", "--config", str(cfg), "--bag", str(tmp_path / "run"), "--quiet", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO, stdin=subprocess.DEVNULL)
    try:
        yield proc, cfg
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        kill_all(str(cfg))
    assert not wait_gone(str(cfg)), "processes left behind"


def wait_recorded(topics: list[str], timeout: float = 60.0) -> None:
    """Wait until the recorder subscribes to every topic. In real time nothing waits for it
    (docs/robustness.md, Faults), so a test that needs a topic in the bag from some moment on
    waits for this first (asked of the ROS graph by a node of the test's own)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("fault_test_probe", context=context)
    try:
        deadline = time.monotonic() + timeout
        while missing := [t for t in topics if not any(
                i.node_name == "bag_recorder_node"
                for i in node.get_subscriptions_info_by_topic(t))]:
            assert time.monotonic() < deadline, f"the recorder never subscribed to {missing}"
            time.sleep(0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
