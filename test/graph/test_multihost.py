"""The graph across hosts: one network namespace per host, joined by veth links to a bridge.

Hosts: ``planner`` (planner + recorder) and one per robot (its plant and controller), each
running its own ``ddmr-formation launch --only ...`` inside its namespace. Real rclpy, real
DDS over UDP only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4, so that no shared memory can carry the
messages between namespaces of one machine), real bags. Discovery: multicast on the subnet
(ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) in the first test, unicast to every host
(ROS_STATIC_PEERS, range LOCALHOST) in the second. The test skips itself, saying why,
where it cannot create network namespaces (no root / CAP_NET_ADMIN).

Every namespace, bridge and veth lives inside namespaces this test creates (nothing is added
to the root namespace) and is deleted at the end, even when the test fails.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from support import (
    CLI,
    REPO,
    assert_consecutive_steps,
    kill_all,
    payloads,
    processes_with,
    run_cli,
    unique_config,
    wait_gone,
)

from ddmr_formation_ros.analysis import metrics_from_bag

pytestmark = pytest.mark.slow
ROBOTS = ("robot1", "robot2", "robot3")
HOSTS = ("planner", *ROBOTS)
SUBNET = "10.77.0"
"""The hosts' /24 (inside the test's namespaces only, so it cannot clash with the machine's)."""
DURATION = "3.0"


@dataclass
class Network:
    """A "switch" namespace holding a bridge, and one namespace per host with a veth into it."""

    tag: str
    hosts: Sequence[str]
    created: list[str] = field(default_factory=list)

    def ns(self, host: str) -> str:
        """The namespace of ``host`` (or of the switch)."""
        return f"ddmr-{self.tag}-{host}"

    def address(self, host: str) -> str:
        """The IPv4 address of ``host``: 10.77.0.1 for the first host, then .2, ..."""
        return f"{SUBNET}.{self.hosts.index(host) + 1}"

    def port(self, host: str) -> str:
        """The switch's end of ``host``'s link (an interface name of at most 15 characters)."""
        return f"p{self.hosts.index(host)}"

    def create(self) -> None:
        """Namespaces, bridge, links and addresses; raises CalledProcessError on failure."""
        sw = self.ns("switch")
        self._add_ns(sw)
        _ip("-n", sw, "link", "add", "br0", "type", "bridge")
        _ip("-n", sw, "link", "set", "br0", "up")
        for host in self.hosts:
            ns = self.ns(host)
            self._add_ns(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "add", "eth0", "type", "veth",
                "peer", "name", self.port(host), "netns", sw)
            _ip("-n", sw, "link", "set", self.port(host), "master", "br0")
            _ip("-n", sw, "link", "set", self.port(host), "up")
            _ip("-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
        # `ip netns exec` also needs to mount /sys for the namespace: try it once.
        subprocess.run(self.exec(self.hosts[0], [sys.executable, "-c", "pass"]), check=True,
                       capture_output=True, text=True, timeout=30)

    def _add_ns(self, name: str) -> None:
        _ip("netns", "add", name)
        self.created.append(name)

    def delete(self) -> None:
        """Delete every namespace created (their veths and the bridge go with them)."""
        for name in reversed(self.created):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True, check=False)
        self.created.clear()

    def link(self, host: str, state: str) -> None:
        """Set ``host``'s switch port up or down (the cable pulled at the switch)."""
        _ip("-n", self.ns("switch"), "link", "set", self.port(host), state)

    def exec(self, host: str, argv: Sequence[str]) -> list[str]:
        """argv run inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.ns(host), *argv]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@pytest.fixture
def network() -> Iterator[Network]:
    """The namespaces of this test (unique names by pid), deleted afterwards; skips without
    the rights to create them."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2): cannot create network namespaces")
    net = Network(f"{os.getpid()}-{time.monotonic_ns() % 100000}", HOSTS)
    try:
        net.create()
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        net.delete()
        detail = (getattr(exc, "stderr", "") or "").strip()
        pytest.skip(f"cannot create network namespaces, a bridge or veth links "
                    f"(needs root or CAP_NET_ADMIN): {detail or exc}")
    try:
        yield net
    finally:
        net.delete()
    left = [n for n in subprocess.run(["ip", "netns", "list"], capture_output=True,
                                      text=True).stdout.split() if net.tag in n]
    assert not left, f"namespaces left behind: {left}"


def _env(net: Network, static_peers: bool) -> dict[str, str]:
    """DDS over UDP only; discovery by multicast on the subnet, or by unicast to every host
    (ROS_STATIC_PEERS) with automatic discovery kept to localhost."""
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS="UDPv4", PYTHONUNBUFFERED="1")
    if static_peers:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_STATIC_PEERS"] = ";".join(net.address(h) for h in net.hosts)
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        env.pop("ROS_STATIC_PEERS", None)
    return env


def _start_hosts(net: Network, cfg: Path, tmp: Path, static_peers: bool,
                 *params: str) -> dict[str, subprocess.Popen]:
    """One ``launch --only`` per host inside its namespace; every host writes its logs to
    tmp/<host>/logs, and the planner's host records the bag tmp/planner."""
    env = _env(net, static_peers)
    procs = {}
    for host in net.hosts:
        parts = ["planner", "recorder"] if host == "planner" else [host]
        argv = [*CLI, "launch", "--config", str(cfg), "--quiet", "--bag", str(tmp / host),
                *(a for p in parts for a in ("--only", p)), *params]
        procs[host] = subprocess.Popen(
            net.exec(host, argv), cwd=REPO, env=env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
    return procs


def _finish(procs: dict[str, subprocess.Popen], timeout: float) -> dict[str, tuple[int, str, str]]:
    """Wait for every launcher: host -> (exit code, stdout, stderr)."""
    deadline = time.monotonic() + timeout
    out = {}
    for host, p in procs.items():
        stdout, stderr = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        out[host] = (p.returncode, stdout, stderr)
    return out


def _stop(procs: dict[str, subprocess.Popen], cfg: Path) -> None:
    """Last resort: kill the launchers still running, then every node by pid."""
    for p in procs.values():
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    kill_all(str(cfg))


def _simulate(cfg: Path, out: Path) -> dict[tuple[str, int], bytes]:
    """The payloads of the same scenario run by ``simulate`` (no ROS transport)."""
    offline = run_cli("simulate", "--config", str(cfg), "--duration", DURATION, "--quiet",
                      "--out", str(out))
    assert offline.returncode == 0, offline.stderr
    return payloads(out)


def _wait_progress(log: Path, mark: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not (log.exists() and mark in log.read_text()):
        assert time.monotonic() < deadline, f"the graph did not reach {mark}: {log}"
        time.sleep(0.1)


def test_graph_across_hosts_records_what_one_host_records(tmp_path, network):
    cfg = unique_config(tmp_path, "circle")
    procs: dict[str, subprocess.Popen] = {}
    try:
        t0 = time.monotonic()
        procs = _start_hosts(network, cfg, tmp_path, False, "--duration", DURATION)
        ends = _finish(procs, timeout=150)
        wall = time.monotonic() - t0
        for host, (code, _, err) in ends.items():
            assert code == 0, f"host {host}: exit {code}\n{err}"
        # Each robot's host ran exactly its robot, and says so; only the planner's host has a bag.
        for robot in ROBOTS:
            logs = sorted(p.name for p in (tmp_path / robot / "logs").iterdir())
            assert logs == [f"{robot}.ctc_controller_node.log", f"{robot}.plant_node.log"], logs
            assert not list((tmp_path / robot).glob("*.mcap"))
            assert not (tmp_path / robot / "metadata.yaml").exists()
        bag = tmp_path / "planner"
        steps = round(float(DURATION) / 0.01) + 1
        assert assert_consecutive_steps(bag) == steps
        a, b = payloads(bag), _simulate(cfg, tmp_path / "offline")
        assert a.keys() == b.keys()
        different = [k for k in a if a[k] != b[k]]
        assert not different, f"{len(different)} of {len(a)} payloads differ: {different[:3]}"
        assert metrics_from_bag(bag) == metrics_from_bag(tmp_path / "offline")
        # The metrics table the planner's host prints is the one simulate prints.
        offline = run_cli("metrics", str(tmp_path / "offline"))
        assert ends["planner"][1].split("\n", 1)[1] == offline.stdout
        print(f"across hosts: {steps} steps, {len(a)} payloads identical, {wall:.1f} s wall")
    finally:
        _stop(procs, cfg)
    assert not wait_gone(str(cfg))


def test_link_down_is_reported_and_everything_stops(tmp_path, network):
    cfg = unique_config(tmp_path, "circle")
    procs: dict[str, subprocess.Popen] = {}
    timeout = 2.0
    try:
        procs = _start_hosts(network, cfg, tmp_path, True, "--duration", "60",
                             "-p", f"scenario.step_timeout:={timeout}")
        _wait_progress(tmp_path / "planner" / "logs" / "formation_planner_node.log",
                       "progress t=1.000", timeout=90)
        launchers = {p.pid for p in procs.values()}
        nodes = {pid for pid, _ in processes_with(str(cfg))} - launchers
        assert len(nodes) >= 8  # recorder, planner, 3 controllers, 3 plants
        network.link("robot2", "down")
        down = time.monotonic()
        with contextlib.suppress(subprocess.TimeoutExpired):
            procs["planner"].wait(timeout=3 * timeout)
        held = time.monotonic() - down
        network.link("robot2", "up")  # back after longer than the timeout
        ends = _finish(procs, timeout=90)
        assert held > timeout
        # Every host's launcher reports the failed node and exits 1; the planner names the
        # input it lost: robot2's ground truth.
        for host, (code, _, err) in ends.items():
            assert code == 1, f"host {host}: exit {code}\n{err}"
            assert "launch: node /" in err and "timed out" in err, f"host {host}:\n{err}"
            assert "Traceback" not in err, f"host {host}:\n{err}"
        planner_err = ends["planner"][2]
        assert "formation_planner_node" in planner_err and "/robot2/ground_truth" in planner_err
        assert "/robot2/" in ends["robot2"][2]
        # The bag on the planner's host is closed, readable, every step up to the fault, and
        # those steps are the ones simulate computes.
        steps = assert_consecutive_steps(tmp_path / "planner")
        assert steps > 100
        a, b = payloads(tmp_path / "planner"), _simulate(cfg, tmp_path / "offline")
        assert a.keys() <= b.keys()
        assert not [k for k in a if a[k] != b[k]]
        for host, (_, _, err) in ends.items():
            print(host, [line for line in err.splitlines() if line.startswith("launch: node")])
        print(f"link down {held:.1f} s; {steps} steps recorded up to the fault")
        # Nothing left behind: neither a node nor a launcher.
        assert not [pid for pid in nodes | launchers if _alive(pid)]
    finally:
        _stop(procs, cfg)
    assert not wait_gone(str(cfg))


def _alive(pid: int) -> bool:
    """True if process ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"
