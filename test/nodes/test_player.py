"""bag_player_node and ``ddmr-formation play``: a replay recorded again is the same bag.

The ROS-free parts (schedule, selection, remapping, QoS) are checked directly; the rest with
real rclpy and DDS: a 2 s circle bag from ``simulate`` is played while the project's recorder
(lockstep: log time = header stamp) records it again, and the second bag must hold the same
bytes at the same log times on the same topics. Every process a test starts is stopped by its
pid (SIGINT, then SIGKILL) in a ``finally``.
"""

from __future__ import annotations

import os
import pty
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from support import CLI, REPO, run_cli

from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.player import (
    FALLBACK_QOS,
    PlaybackClock,
    PlayOptions,
    QosSpec,
    choose_qos,
    make_plan,
    offered_qos_profiles,
    options_from_parameters,
    parse_remaps,
)
from ddmr_formation_ros.bag.reader import open_bag
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.protocol import LOCKSTEP_QOS

BAG_SECONDS = 2.0
NODE = [sys.executable, "-m", "ddmr_formation_ros.nodes.bag_player_node"]
RECORDER = [sys.executable, "-m", "ddmr_formation_ros.nodes.bag_recorder_node"]


# ------------------------------------------------------------------------------------ helpers


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s circle bag written by ``simulate``."""
    out = tmp_path_factory.mktemp("player") / "source"
    done = run_cli("simulate", "--scenario", "circle", "--duration", str(BAG_SECONDS),
                   "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    return out


def by_topic(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(log time ns, bytes)] in log-time order."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open_bag(bag) as b:
        for topic, _, log_time, raw in b.raw_messages():
            out.setdefault(topic, []).append((log_time, bytes(raw)))
    return out


def stop(proc: subprocess.Popen, timeout: float = 30.0) -> int:
    """SIGINT ``proc`` (by its pid) and wait; SIGKILL if it does not end. Its exit status."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    return proc.returncode


@pytest.fixture
def ros() -> Iterator[Node]:
    """An rclpy node of the test, spun in a background thread."""
    rclpy.init()
    node = rclpy.create_node(f"player_test_{os.getpid()}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()

    def spin() -> None:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.02)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        done.set()
        thread.join(timeout=5)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout:g} s waiting for {what}"
        time.sleep(0.02)


@contextmanager
def recording(node: Node, out: Path) -> Iterator[subprocess.Popen]:
    """The project's recorder writing ``out`` (lockstep log times), up before the body runs.

    After the body, SIGINT by pid; the recorder must then close the bag and exit 0.
    """
    log = open(out.parent / f"{out.name}.recorder.log", "w+")  # noqa: SIM115
    proc = subprocess.Popen(
        [*RECORDER, "--ros-args", "-p", f"bag.path:={out}", "-p", "scenario.time_mode:=lockstep"],
        stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=REPO,
    )
    try:
        wait_until(lambda: "bag_recorder_node" in node.get_node_names() or proc.poll() is not None,
                   30, "the recorder to come up")
        assert proc.poll() is None, f"recorder exited {proc.returncode}"
        yield proc
        code = stop(proc)
        log.seek(0)
        assert code == 0, log.read()
    finally:
        stop(proc, timeout=10)
        log.close()


def play(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """``ddmr-formation play ARGS``, waiting for subscribers (the recorder) first."""
    done = subprocess.run([*CLI, "play", *args, "--wait-for-subscribers", "30"],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    return done


def played_seconds(output: str) -> float:
    """The span the player reports between its first and last message (s)."""
    m = re.search(r"played \d+ messages in ([0-9.]+) s", output)
    assert m, output
    return float(m.group(1))


# ------------------------------------------------------------------------ ROS-free: schedule


def test_clock_divides_log_time_by_rate_and_pauses():
    c = PlaybackClock(rate=5.0, start_ns=1_000_000_000, wall=100.0)
    assert c.bag_ns(100.0) == 1_000_000_000
    assert c.bag_ns(100.2) == 2_000_000_000  # 0.2 s of wall time = 1 s of bag at rate 5
    assert c.wall_at(3_000_000_000) == pytest.approx(100.4)
    assert c.pause(100.2) and not c.pause(100.3)
    assert c.bag_ns(105.0) == 2_000_000_000
    assert c.wall_at(3_000_000_000) is None
    assert c.resume(110.0) and not c.resume(110.0)
    assert c.bag_ns(110.1) == 2_500_000_000
    c.seek(0, 120.0)
    assert c.bag_ns(120.0) == 0 and c.wall_at(1_000_000_000) == pytest.approx(120.2)


def test_clock_starts_paused_and_seek_keeps_the_pause():
    c = PlaybackClock(rate=1.0, start_ns=0, wall=0.0, paused=True)
    c.seek(5, 10.0)
    assert c.paused and c.bag_ns(20.0) == 5
    c.resume(20.0)
    assert c.bag_ns(21.0) == 1_000_000_005


def test_qos_follows_the_offered_profiles_and_falls_back():
    offered = QosSpec(reliability="best_effort", durability="transient_local",
                      history="keep_last", depth=7)
    assert choose_qos([offered]) == offered
    assert choose_qos([]) == FALLBACK_QOS == QosSpec(
        reliability="reliable", durability="volatile", history="keep_last", depth=1000)
    mixed = [offered, replace(offered, reliability="reliable", depth=0)]
    assert choose_qos(mixed) == QosSpec(
        reliability="reliable", durability="transient_local", history="keep_last", depth=7)
    assert choose_qos([QosSpec(depth=0, reliability="system_default", history="keep_all")]
                      ) == QosSpec(reliability="reliable", durability="volatile",
                                   history="keep_all", depth=1000)


def test_remaps_and_bad_options():
    assert parse_remaps(["/a:=/b", "c/d:=e"]) == {"/a": "/b", "/c/d": "/e"}
    for bad in ("/a", ":=/b", "/a:=", "/a:=/b c", "/a:=/b//c"):
        with pytest.raises(BagError, match="remap"):
            parse_remaps([bad])
    with pytest.raises(BagError, match="already remapped"):
        parse_remaps(["/a:=/b", "/a:=/c"])
    for bad, name in (({"rate": 0.0}, "rate"), ({"rate": -1.0}, "rate"),
                      ({"rate": float("nan")}, "rate"), ({"start_offset": -1.0}, "start_offset"),
                      ({"clock_hz": -5.0}, "clock"), ({"regex": "("}, "regex"),
                      ({"wait_for_subscribers": -1.0}, "wait_for_subscribers")):
        with pytest.raises(ParameterError, match=rf"^parameter 'play\.{name}': "):
            PlayOptions(bag="x", **bad).check()
    with pytest.raises(ParameterError, match=r"^parameter 'play\.rate': must be a number"):
        options_from_parameters({"bag.path": "x", "play.rate": "fast"})
    got = options_from_parameters({"bag.path": "x", "play.rate": 5, "play.topics": "/a",
                                   "play.remap": ["/a:=/b"], "play.exclude_topics": []})
    assert (got.rate, got.topics, got.remap) == (5.0, ("/a",), ("/a:=/b",))
    assert got.exclude_topics == ()
    options = PlayOptions(bag="x", topics=("/a",), loop=True)
    assert options_from_parameters(options.parameters()) == options


def test_plan_selects_remaps_and_reads_qos(source):
    offered = offered_qos_profiles(source)
    assert offered["/robot1/odom"][0].depth == LOCKSTEP_QOS.depth
    mcap_file = next(source.glob("*.mcap"))
    assert offered_qos_profiles(mcap_file)["/robot1/odom"][0].reliability == "reliable"
    with open_bag(source) as bag:
        plan = make_plan(bag, PlayOptions(bag=str(source), regex=r"^/robot2/",
                                          exclude_topics=("/robot2/odom", "/nope"),
                                          exclude_regex="torque", clock_hz=40.0,
                                          remap=("/robot2/reference:=/ref2",)))
        assert [(t.source, t.target) for t in plan.topics] == [
            ("/robot2/ground_truth", "/robot2/ground_truth"),
            ("/robot2/joint_states", "/robot2/joint_states"),
            ("/robot2/reference", "/ref2"),
            ("/robot2/tracking_error", "/robot2/tracking_error"),
        ]
        recorded = QosSpec(reliability="reliable", durability="volatile", history="keep_last",
                           depth=protocol.LOCKSTEP_QOS.depth)
        assert all(t.qos == recorded for t in plan.topics)
        assert plan.clock_hz == 40.0  # /clock is not played: the player publishes its own
        assert any("/nope" in w for w in plan.warnings)
        assert make_plan(bag, PlayOptions(bag=str(source), clock_hz=40.0)).clock_hz == 0.0
        offset = make_plan(bag, PlayOptions(bag=str(source), start_offset=1.5))
        first = next(offset.messages(bag))
        assert offset.start_ns == bag.start_ns + 1_500_000_000 == first[1]
        with pytest.raises(BagError, match="no topic /nope"):
            make_plan(bag, PlayOptions(bag=str(source), topics=("/nope",)))
        with pytest.raises(BagError, match="past the bag's end"):
            make_plan(bag, PlayOptions(bag=str(source), start_offset=2.5))
        with pytest.raises(BagError, match="both be published"):
            make_plan(bag, PlayOptions(bag=str(source), remap=("/clock:=/robot1/odom",)))


# ---------------------------------------------------------------------- the command line: bad


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["{tmp}/missing"], "no such bag"),
        (["{tmp}"], "not a rosbag2 bag"),
        (["{src}", "--topics", "/robot1/odom", "/nope"], "no topic /nope"),
        (["{src}", "--rate", "0"], "parameter 'play.rate': must be > 0, got 0.0"),
        (["{src}", "--rate", "-2"], "parameter 'play.rate': must be > 0, got -2.0"),
        (["{src}", "--remap", "/robot1/odom"], "expected OLD:=NEW"),
        (["{src}", "--remap", "/nope:=/x"], "/nope is not in the bag"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(source, tmp_path, args, message):
    argv = [a.format(tmp=tmp_path, src=source) for a in args]
    done = run_cli("play", *argv, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr
    assert lines[0].startswith("ddmr-formation play: error: ")


def test_node_bad_parameters_exit_2(source):
    for params in (["-p", "play.rate:=0.0", "-p", f"bag.path:={source}"], []):
        done = subprocess.run([*NODE, "--ros-args", *params], capture_output=True, text=True,
                              timeout=60, cwd=REPO, stdin=subprocess.DEVNULL)
        assert done.returncode == 2, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr


# ------------------------------------------------------------------------ replay, re-recorded


def test_replay_at_rate_5_records_the_same_bag(source, tmp_path, ros):
    again = tmp_path / "again"
    with recording(ros, again):
        done = play(str(source), "--rate", "5", "--clock")
    assert "bag's own /clock is played" in done.stderr  # no second /clock
    original, replayed = by_topic(source), by_topic(again)
    assert sorted(replayed) == sorted(original)
    for topic, recorded in original.items():
        assert len(replayed[topic]) == len(recorded), topic
        assert replayed[topic] == recorded, f"{topic}: payloads or log times differ"
    span = BAG_SECONDS / 5  # the bag spans 2 s: about 0.4 s at rate 5
    assert 0.9 * span < played_seconds(done.stdout) < 2.5 * span


def test_rate_5_takes_a_fifth_of_the_bag(source, ros):
    """Timed by the receiver: this test's node is the only subscriber of the played /clock."""
    arrivals: list[tuple[float, int]] = []  # (wall time s, the Clock's stamp ns)
    ros.create_subscription(
        Clock, "/clock",
        lambda data: arrivals.append((time.monotonic(), messages.read_stamp(data))),
        LOCKSTEP_QOS, raw=True)
    play(str(source), "--rate", "5", "--topics", "/clock")
    stamps = [t for t, _ in by_topic(source)["/clock"]]
    wait_until(lambda: len(arrivals) >= len(stamps), 10, "every /clock")
    assert [stamp for _, stamp in arrivals] == stamps
    expected = (stamps[-1] - stamps[0]) * 1e-9 / 5
    assert 0.9 * expected < arrivals[-1][0] - arrivals[0][0] < 2.5 * expected


def test_topics_and_remap(source, tmp_path, ros):
    again = tmp_path / "again"
    with recording(ros, again):
        play(str(source), "--rate", "5", "--topics", "/robot1/odom", "/clock",
             "--remap", "/robot1/odom:=/r1/odom")
    original, replayed = by_topic(source), by_topic(again)
    assert sorted(replayed) == ["/clock", "/r1/odom"]
    assert replayed["/r1/odom"] == original["/robot1/odom"]
    assert replayed["/clock"] == original["/clock"]
    with open_bag(again) as bag:
        assert bag.topics["/r1/odom"] == "nav_msgs/msg/Odometry"


def test_start_offset_and_exclusions(source, tmp_path, ros):
    again = tmp_path / "again"
    with recording(ros, again):
        play(str(source), "--rate", "5", "--start-offset", "1.25",
             "--exclude-topics", "/formation/markers", "--exclude-regex", "^/robot3/")
    original, replayed = by_topic(source), by_topic(again)
    offset_ns = 1_250_000_000
    expected = {topic: [(t, b) for t, b in recorded if t >= offset_ns]
                for topic, recorded in original.items()
                if topic != "/formation/markers" and not topic.startswith("/robot3/")}
    expected = {topic: recorded for topic, recorded in expected.items() if recorded}  # /tf_static
    assert sorted(replayed) == sorted(expected)
    for topic, recorded in expected.items():
        assert replayed[topic] == recorded, topic
        assert replayed[topic][0][0] == offset_ns, f"{topic}: first message not the offset's"


def test_generated_clock_follows_the_bag_time(source, tmp_path, ros):
    again = tmp_path / "again"
    with recording(ros, again):
        done = play(str(source), "--rate", "2", "--topics", "/robot1/ground_truth",
                    "--clock", "50")
    replayed = by_topic(again)
    assert replayed["/robot1/ground_truth"] == by_topic(source)["/robot1/ground_truth"]
    stamps = [t for t, _ in replayed["/clock"]]
    assert stamps == sorted(stamps) and stamps[0] >= 0 and stamps[-1] <= 2_000_000_000
    seconds = played_seconds(done.stdout)  # about 1 s at 50 Hz: about 50 ticks
    assert 0.6 * 50 * seconds < len(stamps) < 1.5 * 50 * seconds + 2
    assert stamps[-1] - stamps[0] > 1_500_000_000  # the clock went through the bag


# ------------------------------------------------------------------- pause, resume, stopping


def count_messages(node: Node, topic: str) -> list[int]:
    from nav_msgs.msg import Odometry

    got: list[int] = []
    node.create_subscription(Odometry, topic, lambda _: got.append(1), LOCKSTEP_QOS, raw=True)
    return got


def test_start_paused_resumes_by_service(source, tmp_path, ros):
    got = count_messages(ros, "/robot1/odom")
    log = tmp_path / "player.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [*NODE, "--ros-args", "-p", f"bag.path:={source}", "-p", "play.rate:=5.0",
             "-p", "play.topics:=[/robot1/odom]", "-p", "play.start_paused:=true",
             "-p", "play.wait_for_subscribers:=30.0"],
            stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=REPO,
        )
    try:
        wait_until(lambda: "paused:" in log.read_text() or proc.poll() is not None, 30,
                   "the player to wait paused")
        time.sleep(1.0)
        assert got == [] and proc.poll() is None, log.read_text()
        for name, reply in (("pause", "already paused"), ("resume", "resumed")):
            client = ros.create_client(Trigger, "/bag_player_node/" + name)
            assert client.wait_for_service(timeout_sec=10)
            response = client.call_async(Trigger.Request())
            wait_until(response.done, 10, f"the {name} service")
            assert response.result().success and response.result().message == reply
        assert proc.wait(timeout=30) == 0, log.read_text()
        wait_until(lambda: len(got) >= 201, 10, "every /robot1/odom")
        assert len(got) == 201
    finally:
        stop(proc, timeout=10)


def test_space_key_resumes_in_a_terminal(source, tmp_path, ros):
    got = count_messages(ros, "/robot1/odom")
    master, slave = pty.openpty()
    log = tmp_path / "player.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [*CLI, "play", str(source), "--rate", "5", "--topics", "/robot1/odom",
             "--start-paused", "--wait-for-subscribers", "30"],
            stdout=out, stderr=subprocess.STDOUT, stdin=slave, cwd=REPO,
        )
    os.close(slave)
    try:
        wait_until(lambda: "press space" in log.read_text() or proc.poll() is not None, 30,
                   "the player to wait for a key")
        time.sleep(0.5)
        assert got == [] and proc.poll() is None, log.read_text()
        os.write(master, b" ")
        assert proc.wait(timeout=30) == 0, log.read_text()
        wait_until(lambda: len(got) >= 201, 10, "every /robot1/odom")
        assert len(got) == 201 and "resumed" in log.read_text()
    finally:
        stop(proc, timeout=10)
        os.close(master)


def test_loop_until_ctrl_c(source, tmp_path, ros):
    got = count_messages(ros, "/robot1/odom")
    log = tmp_path / "player.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [*CLI, "play", str(source), "--rate", "10", "--loop", "--topics", "/robot1/odom",
             "--wait-for-subscribers", "30"],
            stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=REPO,
        )
    try:
        wait_until(lambda: len(got) > 2 * 201 or proc.poll() is not None, 60,
                   "a third loop")
        assert proc.poll() is None, log.read_text()
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=10) == 130
        text = log.read_text()
        assert "Traceback" not in text and "stopped after" in text, text
    finally:
        stop(proc, timeout=10)
