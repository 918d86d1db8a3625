"""Faults injected into a running graph: SIGKILL, SIGSTOP, random start order, a late node,
lost packets.

Real rclpy, real DDS (this session's ROS_DOMAIN_ID, localhost only; the packet-loss test in
a network namespace of its own), real bags read back. Each test starts the graph on a config
file unique to it, finds the node it hurts by that path (and the node's module and namespace)
in the command line, and checks at the end that no process carrying the path is left. What
each fault does is documented in docs/robustness.md, "Faults". (The recorder's SIGKILL is
test_recorder_crash.py; a Ctrl-C is test_launch.py.)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import random
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from support import (
    CLI,
    LOGS,
    REPO,
    assert_consecutive_steps,
    kill_all,
    launch_graph,
    payloads,
    processes_with,
    run_cli,
    sim_time,
    unique_config,
    wait_gone,
    wait_progress,
    wait_recorded,
    wait_started,
)

from ddmr_formation_ros import protocol as proto
from ddmr_formation_ros.bag.reader import open_bag, read_run
from ddmr_formation_ros.launcher.graph import NODE_MODULES, graph_nodes
from ddmr_formation_ros.settings import load_settings

pytestmark = pytest.mark.slow

STEP_TIMEOUT = 2.0  # s, scenario.step_timeout of the lockstep tests


# -- helpers -----------------------------------------------------------------------------------
def _pid_of(marker: str, executable: str, namespace: str = "") -> int:
    """The pid of the one process of ``executable`` in ``namespace`` carrying ``marker``."""
    module = NODE_MODULES[executable]
    found = [pid for pid, cmd in processes_with(marker)
             if f"-m {module} " in cmd and (f"__ns:={namespace} " in cmd) == bool(namespace)]
    assert len(found) == 1, (executable, namespace, processes_with(marker))
    return found[0]


ROBOT_TOPICS = [f"/{r}/{t}" for r in ("robot1", "robot2", "robot3")
                for t in ("ground_truth", "odom", "joint_states", "wheel_torque_cmd", "reference")]


def _finish(proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """Wait for the launcher to end; returns its stderr."""
    _, err = proc.communicate(timeout=timeout)
    return err


def _per_step_counts(bag: Path) -> dict[str, int]:
    """Messages per topic of a lockstep bag (the markers and /tf_static left out: not every
    step)."""
    counts: dict[str, int] = {}
    with open_bag(bag) as b:
        for topic, _, _, _ in b.raw_messages():
            if topic not in ("/formation/markers", "/tf_static"):
                counts[topic] = counts.get(topic, 0) + 1
    return counts


def _published_by(topic: str, executable: str, namespace: str) -> bool:
    """Whether ``executable`` in ``namespace`` publishes ``topic`` (the graph's topic table)."""
    if executable == "formation_planner_node":
        return not any(topic == f"/{r}/{t}" for r in ("robot1", "robot2", "robot3")
                       for t in (proto.GROUND_TRUTH, proto.ODOM, proto.JOINT_STATES,
                                 proto.TORQUE_CMD))
    mine = ((proto.GROUND_TRUTH, proto.ODOM, proto.JOINT_STATES) if executable == "plant_node"
            else (proto.TORQUE_CMD,))
    return topic in {f"{namespace}/{t}" for t in mine}


def _opens_in_rosbags(bag: Path) -> int:
    """Messages rosbags reads from the bag (it must open without reindexing)."""
    with AnyReader([bag]) as reader:
        n = sum(1 for _ in reader.messages())
        assert n == reader.message_count
    return n


# -- 1. SIGKILL in lockstep --------------------------------------------------------------------
@pytest.mark.parametrize(("executable", "namespace"), [
    ("plant_node", "/robot1"),
    ("ctc_controller_node", "/robot2"),
    ("formation_planner_node", ""),
])
def test_sigkill_in_lockstep(tmp_path: Path, executable: str, namespace: str) -> None:
    bag = tmp_path / "run"
    with launch_graph(tmp_path, "circle", "--duration", "60",
                 "-p", f"scenario.step_timeout:={STEP_TIMEOUT}") as (proc, cfg):
        log = tmp_path / "run" / LOGS / "formation_planner_node.log"
        wait_progress(proc, log, 1.0)
        os.kill(_pid_of(str(cfg), executable, namespace), signal.SIGKILL)
        killed_at = sim_time(log)
        err = _finish(proc)
        assert proc.returncode == 1, err
        assert f"launch: node {namespace}/{executable} was killed by SIGKILL" in err
        assert "Traceback" not in err
    # The bag is closed: it opens as it is, every topic from step 0 without a gap, and every
    # per-step topic of the nodes still alive stops within two steps of the others (only the
    # step in flight is lost). The killed node's own topics may end one step earlier still:
    # its last message can reach its peer and die with the process before it reached the
    # recorder (measured: robot2's plant acted on command 110 that the bag lacks: 113 / 110).
    assert _opens_in_rosbags(bag) > 0
    steps = assert_consecutive_steps(bag)
    counts = _per_step_counts(bag)
    own = {t for t in counts if _published_by(t, executable, namespace)}
    alive = [n for t, n in counts.items() if t not in own]
    assert max(alive) - min(alive) <= 2, counts
    assert all(max(alive) - counts[t] <= 3 for t in own), counts
    assert killed_at * 100 <= steps <= (killed_at + 1.5) * 100, (killed_at, steps)
    print(f"{namespace}/{executable}: killed after t = {killed_at:.2f} s, bag holds steps 0.."
          f"{steps - 1} on every topic, {max(counts.values())} on the longest")


# -- 2. SIGKILL in real time -------------------------------------------------------------------
def _stamps(bag: Path, topics: list[str]) -> dict[str, np.ndarray]:
    """Header stamps (s, system clock) of every message on each topic, in log order."""
    out: dict[str, list[float]] = {t: [] for t in topics}
    with open_bag(bag) as b:
        for topic, _, _, msg in b.messages(topics):
            out[topic].append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
    return {t: np.array(v) for t, v in out.items()}


@pytest.mark.parametrize(("executable", "namespace", "topic"), [
    ("plant_node", "/robot1", "/robot1/ground_truth"),
    ("ctc_controller_node", "/robot2", "/robot2/wheel_torque_cmd"),
])
def test_sigkill_in_real_time(tmp_path: Path, executable: str, namespace: str,
                              topic: str) -> None:
    bag = tmp_path / "run"
    with launch_graph(tmp_path, "circle", "--realtime", "--duration", "30") as (proc, cfg):
        wait_started(proc, tmp_path / "run" / LOGS / "formation_planner_node.log")
        wait_recorded(ROBOT_TOPICS)
        time.sleep(1.0)
        os.kill(_pid_of(str(cfg), executable, namespace), signal.SIGKILL)
        killed_at = time.time()
        err = _finish(proc)
        assert proc.returncode == 1, err
        assert f"launch: node {namespace}/{executable} was killed by SIGKILL" in err
        assert "Traceback" not in err
    # The bag is closed and holds the killed node's messages up to the kill, the others' up to
    # the moment the launcher stopped the graph.
    assert _opens_in_rosbags(bag) > 0
    other = "/robot3/wheel_torque_cmd"
    got = _stamps(bag, [topic, other])
    last, others_last = got[topic][-1], got[other][-1]
    assert killed_at - 0.5 < last <= killed_at, (killed_at, last)
    # The others ran on until stopped: their last command is stamped with their plant's last
    # tick, which may lie up to a period (plus latency) before the moment of the kill.
    assert others_last > killed_at - 0.05, (killed_at, last, others_last)
    print(f"{namespace}/{executable}: {len(got[topic])} messages on {topic}, the last "
          f"{killed_at - last:.3f} s before the kill; the others ran on "
          f"{others_last - killed_at:.3f} s until stopped")


# -- 3. real time: a controller that loses its inputs stops its robot -------------------------
INPUT_TIMEOUT = 0.2  # s, graph.input_timeout of the real-time tests


def _robot_series(bag: Path, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torque stamps (s), torques (n, 2) N m and ground truth rows (stamp s, v m/s, w rad/s)
    of one robot in a real-time bag."""
    cmd_t, cmd, truth = [], [], []
    with open_bag(bag) as b:
        for topic, _, _, msg in b.messages([f"/{robot}/wheel_torque_cmd",
                                            f"/{robot}/ground_truth"]):
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if topic.endswith("wheel_torque_cmd"):
                cmd_t.append(t)
                cmd.append(list(msg.effort))
            else:
                truth.append((t, msg.twist.twist.linear.x, msg.twist.twist.angular.z))
    return np.array(cmd_t), np.array(cmd), np.array(truth)


def test_real_time_controller_without_reference_stops_its_robot(tmp_path: Path) -> None:
    """SIGSTOP the planner for 2 s: no reference comes; after graph.input_timeout every
    controller commands zero torque and the robots (with friction) come to rest; after SIGCONT
    control resumes and the run ends normally."""
    bag = tmp_path / "run"
    with launch_graph(tmp_path, "circle_disturbed", "--realtime", "--duration", "9",
                 "-p", f"graph.input_timeout:={INPUT_TIMEOUT}") as (proc, cfg):
        logs = tmp_path / "run" / LOGS
        wait_started(proc, logs / "formation_planner_node.log")
        wait_recorded(ROBOT_TOPICS)
        time.sleep(1.0)
        planner = _pid_of(str(cfg), "formation_planner_node")
        os.kill(planner, signal.SIGSTOP)
        stopped_at = time.time()
        try:
            time.sleep(2.0)
        finally:
            os.kill(planner, signal.SIGCONT)
        continued_at = time.time()
        ran = sim_time(logs / "formation_planner_node.log")
        assert ran < 8.0, f"the pause came too late to see control resume (t = {ran} s)"
        err = _finish(proc)
        assert proc.returncode == 0, err
    for robot in ("robot1", "robot2", "robot3"):
        log = (logs / f"{robot}.ctc_controller_node.log").read_text()
        assert "stale inputs ['reference']" in log and "control resumes" in log, log
        cmd_t, cmd, truth = _robot_series(bag, robot)
        before = (cmd_t > stopped_at - 0.5) & (cmd_t < stopped_at)
        # (A command is stamped with the plant tick it acts on: the first after SIGCONT may
        # carry the stamp of a tick just before it.)
        cut = (cmd_t > stopped_at + INPUT_TIMEOUT + 0.05) & (cmd_t < continued_at - 0.05)
        after = cmd_t > continued_at + 0.3
        assert np.all(np.abs(cmd[before]).max(axis=1) > 0), robot
        assert cut.sum() > 100 and np.all(cmd[cut] == 0.0), (robot, cut.sum())
        assert np.abs(cmd[after]).max() > 0, robot
        at_stop = truth[np.searchsorted(truth[:, 0], stopped_at)]
        at_rest = truth[(truth[:, 0] > stopped_at + INPUT_TIMEOUT + 1.0)
                        & (truth[:, 0] < continued_at)]
        assert abs(at_stop[1]) > 0.05, at_stop
        assert len(at_rest) > 50 and np.all(np.abs(at_rest[:, 1:]) < 1e-6), at_rest[:3]
        paused = cmd_t > stopped_at
        zero_from = cmd_t[paused][np.argmax(np.all(cmd[paused] == 0.0, axis=1))] - stopped_at
        moving = truth[(truth[:, 0] > stopped_at) & (truth[:, 0] < continued_at)
                       & (np.abs(truth[:, 1]) > 1e-6)]
        print(f"{robot}: v = {at_stop[1]:.3f} m/s at the stop; zero torque from "
              f"{zero_from:.3f} s after it ({cut.sum()} zero commands), at rest "
              f"{moving[-1, 0] - stopped_at:.3f} s after it")


# -- 4. SIGSTOP in lockstep --------------------------------------------------------------------
def test_sigstopped_plant_in_lockstep(tmp_path: Path) -> None:
    """A plant stopped (not killed) past scenario.step_timeout: its controller and the planner
    time out naming the input and robot they waited for, the launcher reports it and the
    stopped plant, and the clean-up ends the stopped process too."""
    bag = tmp_path / "run"
    with launch_graph(tmp_path, "circle", "--duration", "60",
                 "-p", f"scenario.step_timeout:={STEP_TIMEOUT}") as (proc, cfg):
        log = tmp_path / "run" / LOGS / "formation_planner_node.log"
        wait_progress(proc, log, 1.0)
        os.kill(_pid_of(str(cfg), "plant_node", "/robot2"), signal.SIGSTOP)
        stopped_at = time.monotonic()
        err = _finish(proc)
        took = time.monotonic() - stopped_at
        assert proc.returncode == 1, err
        # The first node to time out is reported (which one is a race: every node of the
        # graph waits from about the same step on), then the stopped one, the cause.
        assert re.search(r"launch: node /\S+ exited with status 3: .*timed out after 2 s "
                         r"waiting for /robot\d/[^\n]* stamped [0-9.]+ s", err), err
        assert "launch: node /robot2/plant_node is stopped (SIGSTOP)" in err, err
        logs = tmp_path / "run" / LOGS
        # The two nodes that wait for robot2's plant time out at about the same moment; the
        # launcher stops the graph on the first, so the other may be stopped before it says
        # so. At least one names robot2's missing input.
        # (Stopped between two of its messages, the plant may have sent odom, not joint_states.)
        controller = (logs / "robot2.ctc_controller_node.log").read_text()
        said = [
            re.search(r"timed out after 2 s waiting for (/robot2/odom, )?/robot2/joint_states"
                      r"(, /robot2/reference)? stamped [0-9.]+ s", controller),
            re.search(r"timed out after 2 s waiting for [^\n]*/robot2/ground_truth stamped",
                      log.read_text()),
        ]
        assert any(said), (controller, log.read_text())
    steps = assert_consecutive_steps(bag)
    print(f"stopped /robot2/plant_node: the launcher ended {took:.1f} s later; "
          f"bag holds steps 0..{steps - 1}")


# -- 5. start order ----------------------------------------------------------------------------
START_TIMEOUT = 6.0  # s, graph.start_timeout of the late-start test (the others need to start)
START_SEED = 20260613  # the order and delays below are printed, so a failure can be replayed


@contextlib.contextmanager
def _by_hand(cfg: Path, logs: Path) -> Iterator[dict[str, subprocess.Popen]]:
    """Start node processes by hand; yields {label: process} to fill. Afterwards every process
    carrying cfg is gone."""
    procs: dict[str, subprocess.Popen] = {}
    logs.mkdir(parents=True)
    try:
        yield procs
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
            p.wait()
        kill_all(str(cfg))
    assert not wait_gone(str(cfg)), "processes left behind"


def _start(procs: dict[str, subprocess.Popen], spec, cfg: Path, logs: Path) -> None:
    """Start one NodeSpec as the launcher would (its own argv, no shell), output to a log."""
    with (logs / f"{spec.label.strip('/').replace('/', '.')}.log").open("w") as log:
        procs[spec.label] = subprocess.Popen(
            spec.command(cfg), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            cwd=REPO, env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True)


def _specs(cfg: Path, bag: Path, **overrides) -> list:
    settings, _ = load_settings(None, cfg, overrides)
    return graph_nodes(settings, overrides, bag)


def test_random_start_order_gives_the_same_run(tmp_path: Path) -> None:
    """The node executables started by hand in a random order at random times (within 3 s)
    record the same bag, byte for byte, as the launcher."""
    cfg = unique_config(tmp_path, "circle")
    launched = tmp_path / "launched"
    try:
        r = run_cli("launch", "--config", str(cfg), "--duration", "1.0", "--quiet",
                    "--bag", str(launched))
        assert r.returncode == 0, r.stderr
    finally:
        kill_all(str(cfg))
    bag, logs = tmp_path / "by_hand", tmp_path / "by_hand_logs"
    specs = _specs(cfg, bag, **{"scenario.duration": 1.0})
    rng = random.Random(START_SEED)
    rng.shuffle(specs)
    order = list(zip(specs, sorted(rng.uniform(0.0, 3.0) for _ in specs), strict=True))
    print(f"seed {START_SEED}, start order:", ", ".join(f"{s.label} at {t:.2f} s"
                                                       for s, t in order))
    with _by_hand(cfg, logs) as procs:
        t0 = time.monotonic()
        for spec, at in order:
            time.sleep(max(0.0, t0 + at - time.monotonic()))
            _start(procs, spec, cfg, logs)
        workers = [p for label, p in procs.items() if "bag_recorder_node" not in label]
        for p in workers:
            assert p.wait(timeout=120) == 0, [(lbl, q.poll()) for lbl, q in procs.items()]
        recorder = procs["/bag_recorder_node"]
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=60) == 0
    a, b = payloads(bag), payloads(launched)
    assert a.keys() == b.keys()
    assert a == b


def test_node_started_after_the_start_timeout(tmp_path: Path) -> None:
    """Every node but /robot3/plant_node starts; the nodes that need it exit 3 after
    graph.start_timeout naming what was missing; the plant started after that finds nobody
    and does the same."""
    cfg = unique_config(tmp_path, "circle")
    bag, logs = tmp_path / "late", tmp_path / "late_logs"
    specs = _specs(cfg, bag, **{"scenario.duration": 1.0, "graph.start_timeout": START_TIMEOUT})
    late = next(s for s in specs if s.label == "/robot3/plant_node")
    # It gives up sooner: nobody is left to match it.
    late_alone = dataclasses.replace(late, params={**late.params, "graph.start_timeout": 2.0})
    with _by_hand(cfg, logs) as procs:
        for spec in specs:
            if spec is not late:
                _start(procs, spec, cfg, logs)
        for label in ("/robot3/ctc_controller_node", "/formation_planner_node"):
            assert procs[label].wait(timeout=60) == 3, label
        _start(procs, late_alone, cfg, logs)
        assert procs[late.label].wait(timeout=60) == 3
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                p.wait(timeout=30)
    text = {lbl: (logs / f"{lbl.strip('/').replace('/', '.')}.log").read_text()
            for lbl in procs}
    for lbl, t in text.items():
        print(lbl, t.strip().splitlines()[-1][:200])
    after = f"timed out after {START_TIMEOUT:g} s waiting for"
    assert (f"{after} peers: /robot3/wheel_torque_cmd (1/2 subscribers); /robot3/odom, "
            "/robot3/joint_states" in text["/robot3/ctc_controller_node"])
    # The planner waits for robot3's ground truth (by the time it gives up, controllers that
    # gave up already are named as lost peers before it).
    assert re.search(f"{after} (peers: .*; )?/robot3/ground_truth stamped 0.000 s",
                     text["/formation_planner_node"])
    assert re.search(f"{after} (peers: .*; )?/robot1/reference stamped 0.000 s",
                     text["/robot1/ctc_controller_node"])
    assert re.search(r"timed out after 2 s waiting for peers: /robot3/ground_truth "
                     r"\(\d/2 subscribers\)", text[late.label])


# -- 6. lost and late messages in real time ----------------------------------------------------
class _LossyLoopback:
    """A network namespace whose loopback drops packets at random: a classic BPF program on
    the egress of lo (cls_bpf, direct action) drops each packet with probability p (the
    kernel's random number, ``ld rand``). The kernel here has no netem (no delay qdisc), so
    delay comes the way a lossy network gives it: reliable DDS holds every later sample of a
    topic until the lost one is sent again. DDS must run over UDP only, or Fast DDS's
    shared-memory transport bypasses the network: FASTDDS_BUILTIN_TRANSPORTS=UDPv4 does that
    only with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (with LOCALHOST, rmw_fastrtps sets up its
    own transports, shared memory included); the namespace has no interface but lo, with
    multicast on for discovery, so SUBNET is as isolated as LOCALHOST."""

    def __init__(self) -> None:
        self.name = f"ddmr-faults-{os.getpid()}"
        self.env = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}

    def __enter__(self) -> _LossyLoopback:
        for cmd in (["ip", "netns", "add", self.name],
                    [*self.exec, "ip", "link", "set", "lo", "up", "multicast", "on"],
                    [*self.exec, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"],
                    [*self.exec, "tc", "qdisc", "add", "dev", "lo", "clsact"]):
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                self.__exit__()
                pytest.skip(f"no network namespace with tc here ({' '.join(cmd)}: "
                            f"{r.stderr.strip()})")
        self.loss(0.0)
        return self

    def __exit__(self, *exc: object) -> None:
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True)

    @property
    def exec(self) -> list[str]:
        """Prefix of a command run in the namespace."""
        return ["ip", "netns", "exec", self.name]

    def loss(self, p: float) -> None:
        """Drop each packet sent on lo with probability p (0 <= p <= 1)."""
        if p >= 1.0:
            program = "1,6 0 0 2"  # return TC_ACT_SHOT
        else:  # A = random u32; A >= p 2^32 ? TC_ACT_OK : TC_ACT_SHOT
            program = f"4,32 0 0 {2**32 - 0x1000 + 56},53 0 1 {int(p * 2**32)},6 0 0 0,6 0 0 2"
        r = subprocess.run([*self.exec, "tc", "filter", "replace", "dev", "lo", "egress", "pref",
                            "1", "handle", "1", "bpf", "da", "bytecode", program],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"tc cannot drop packets here (cls_bpf): {r.stderr.strip()}")

    def packets(self) -> int:
        """Packets sent on lo in the namespace so far."""
        r = subprocess.run([*self.exec, "cat", "/sys/class/net/lo/statistics/tx_packets"],
                           capture_output=True, text=True, check=True)
        return int(r.stdout)


def _latencies(bag: Path, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """(header stamps s, log time - stamp s) of a real-time bag's topic: how late the
    recorder got each message (one clock: every node runs on this machine)."""
    rows = []
    with open_bag(bag) as b:
        for _, _, log_time, msg in b.messages([topic]):
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            rows.append((stamp, log_time * 1e-9 - stamp))
    a = np.array(rows)
    return a[:, 0], a[:, 1]


@dataclasses.dataclass
class _LossyRun:
    """What one real-time run through a lossy loopback left: its bag and when (s, system
    clock) the loss began, the outage began and the outage ended."""

    bag: Path
    out: str
    packets: int
    lossy_from: float
    cut_at: float
    back_at: float


@pytest.fixture(scope="module")
def lossy_run(tmp_path_factory: pytest.TempPathFactory) -> _LossyRun:
    """5 % packet loss from 1 s after the start on, and a 1 s outage (every packet lost) from
    2.5 s, in a 6 s real-time run of circle_disturbed (graph.input_timeout 0.2 s)."""
    tmp_path = tmp_path_factory.mktemp("lossy")
    cfg = unique_config(tmp_path, "circle_disturbed")
    bag = tmp_path / "run"
    with _LossyLoopback() as net:
        cmd = [*net.exec, *CLI, "launch", "--config", str(cfg), "--bag", str(bag), "--quiet",
               "--realtime", "--duration", "6", "-p", f"graph.input_timeout:={INPUT_TIMEOUT}"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=REPO, stdin=subprocess.DEVNULL, env={**os.environ, **net.env})
        try:
            log = bag / LOGS / "formation_planner_node.log"
            wait_started(proc, log)
            time.sleep(1.0)
            net.loss(0.05)
            lossy_from = time.time()
            time.sleep(1.5)
            net.loss(1.0)
            cut_at = time.time()
            time.sleep(1.0)
            net.loss(0.05)
            back_at = time.time()
            out, err = proc.communicate(timeout=60)
            assert proc.returncode == 0, err
            packets = net.packets()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
            kill_all(str(cfg))
        assert not wait_gone(str(cfg)), "processes left behind"
    return _LossyRun(bag, out, packets, lossy_from, cut_at, back_at)


def test_lost_and_late_messages_in_real_time(lossy_run: _LossyRun) -> None:
    """The lossy run ends normally with its metrics, the late messages are in the bag, and
    the controllers command zero torque through the outage."""
    run = lossy_run
    assert "MSE e_x" in run.out
    assert run.packets > 10_000, f"only {run.packets} packets on lo: DDS did not go over UDP"
    m = run_cli("metrics", str(run.bag), "--json")
    assert m.returncode == 0, m.stderr
    assert set(json.loads(m.stdout)["robots"]) == {"robot1", "robot2", "robot3"}
    # Late messages are visible: the recorder got odom long after its stamp.
    stamps, late = _latencies(run.bag, "/robot1/odom")
    lossy = (stamps > run.lossy_from) & ((stamps < run.cut_at) | (stamps > run.back_at + 0.5))
    clean = stamps < run.lossy_from
    assert np.sum(late[lossy] > 0.02) > 0, np.percentile(late[lossy], [50, 99])
    p99_clean = np.percentile(late[clean], 99) * 1e3
    print(f"packets on lo {run.packets}; /robot1/odom late by > 20 ms: before the loss "
          f"{np.sum(late[clean] > 0.02)}/{clean.sum()} (p99 {p99_clean:.0f} ms), with 5 % loss "
          f"{np.sum(late[lossy] > 0.02)}/{lossy.sum()} (p50 "
          f"{np.median(late[lossy]) * 1e3:.0f} ms, p99 {np.percentile(late[lossy], 99) * 1e3:.0f}"
          f" ms, max {late[lossy].max() * 1e3:.0f} ms)")
    # Through the outage every controller commands zero torque. The commands reach the
    # recorder only when the network is back, by DDS resending them over a still lossy link
    # before the run ends: a robot whose backlog did not make it in time has none recorded
    # (seen once in ten runs), so two robots of three with a full record are asked for. The
    # window ends 0.1 s before the link came back (the restore command takes some ms).
    recorded = 0
    for robot in ("robot1", "robot2", "robot3"):
        cmd_t, effort, _ = _robot_series(run.bag, robot)
        cut = (cmd_t > run.cut_at + INPUT_TIMEOUT + 0.1) & (cmd_t < run.back_at - 0.1)
        nonzero = cmd_t[cut][np.any(effort[cut] != 0.0, axis=1)]
        print(robot, "commands recorded in the outage:", cut.sum(), "non-zero at (s after the "
              "cut):", np.round(nonzero - run.cut_at, 3))
        assert nonzero.size == 0, (robot, nonzero - run.cut_at)
        recorded += cut.sum() > 30
    assert recorded >= 2, recorded


def test_robots_stay_near_their_slots_despite_loss(lossy_run: _LossyRun) -> None:
    """While the planner runs, outage included, every robot stays within 0.5 m of its slot."""
    refs, _ = _latencies(lossy_run.bag, "/robot1/reference")
    worst = {}
    for name, r in read_run(lossy_run.bag).robots.items():
        active = (r.t >= refs[0]) & (r.t <= refs[-1])
        worst[name] = round(float(np.nanmax(np.hypot(r.xd - r.x, r.yd - r.y)[active])), 3)
    print(f"worst distance from the slot (m): {worst}")
    assert max(worst.values()) < 0.5, worst
