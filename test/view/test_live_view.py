"""The live view against a real-time graph, with real WebSocket clients speaking Foxglove.

One graph run (``launch --view``, 6 s of real time) serves every test of the module: a client
offering ``foxglove.sdk.v1`` sees every topic advertised with a ``ros2msg`` schema and gets
/robot1/ground_truth byte for byte as the recorder wrote it; a client offering only
``foxglove.websocket.v1`` is refused (HTTP 400, the SDK's handshake); clients that vanish
abruptly, send garbage or never read leave the graph and the first client unharmed; the
server is not reachable on a non-loopback address. A standalone ``ddmr-formation view``
started before the graph adds the graph's topics as they appear; ``play --view`` serves a bag.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import socket
import struct
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import websockets
from rosbags.typesys import Stores, get_typestore
from support import CLI, REPO, kill_all, unique_config, wait_gone

from ddmr_formation_ros import protocol as proto
from ddmr_formation_ros.bag.reader import open_bag

pytestmark = pytest.mark.slow
SDK = "foxglove.sdk.v1"
OLD = "foxglove.websocket.v1"
GT = "/robot1/ground_truth"
ODOMETRY = "nav_msgs/msg/Odometry"
_DATA = struct.Struct("<BIQ")  # opcode 1, subscription id, log time (ns)
_STORE = get_typestore(Stores.ROS2_JAZZY)


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def non_loopback_ip() -> str | None:
    """This machine's address on its default route, if it has one (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))
            ip = s.getsockname()[0]
        except OSError:
            return None
    return None if ip.startswith("127.") else ip


def stamp_of(payload: bytes) -> int:
    """Header stamp (ns) of a serialized Odometry."""
    msg = _STORE.deserialize_cdr(payload, ODOMETRY)
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@dataclass
class Client:
    """A Foxglove protocol client: advertised channels, and the messages of its subscriptions."""

    ws: websockets.ClientConnection
    channels: dict[int, dict] = field(default_factory=dict)
    by_topic: dict[str, dict] = field(default_factory=dict)
    subscribed: dict[int, str] = field(default_factory=dict)
    messages: list[tuple[str, int, bytes, float]] = field(default_factory=list)
    other_ops: list[str] = field(default_factory=list)

    @classmethod
    async def connect(cls, port: int, timeout: float = 30.0) -> Client:
        """Connect (offering foxglove.sdk.v1), retrying until the server listens."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SDK],
                                              max_size=None, open_timeout=5)
                return cls(ws)
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)

    async def subscribe(self, topic: str) -> None:
        """Subscribe to an advertised topic."""
        sid = len(self.subscribed) + 1
        self.subscribed[sid] = topic
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": self.by_topic[topic]["id"]}]}))

    async def run(self, until: float, want: tuple[str, ...] = ()) -> None:
        """Read until the monotonic time ``until`` (or the server closes), subscribing to the
        topics of ``want`` once they are advertised."""
        with contextlib.suppress(websockets.ConnectionClosed):
            while (left := until - time.monotonic()) > 0:
                try:
                    frame = await asyncio.wait_for(self.ws.recv(), left)
                except TimeoutError:
                    break
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "advertise":
                        for ch in op["channels"]:
                            self.channels[ch["id"]] = ch
                            self.by_topic[ch["topic"]] = ch
                            if ch["topic"] in want and ch["topic"] not in self.subscribed.values():
                                await self.subscribe(ch["topic"])
                    else:
                        self.other_ops.append(op["op"])
                elif frame[0] == 1:
                    _, sid, log_time = _DATA.unpack_from(frame)
                    self.messages.append((self.subscribed[sid], log_time,
                                          bytes(frame[_DATA.size:]), time.monotonic()))


@dataclass
class Outcome:
    """What the clients of one graph run saw."""

    launch: subprocess.CompletedProcess
    bag: Path
    main: Client
    early: Client
    refused: BaseException | None
    after_abuse: int
    abuse_at: float
    outside: BaseException | str | None


async def _abuse(port: int) -> None:
    """Clients that misbehave: one vanishes without a close, one sends garbage, one subscribes
    to everything and never reads again."""
    gone = await Client.connect(port)
    await gone.run(time.monotonic() + 1.0, want=(GT,))
    gone.ws.transport.abort()  # TCP reset, no close frame
    junk = await Client.connect(port)
    await junk.run(time.monotonic() + 0.5)
    for frame in ("not json", json.dumps({"op": "subscribe", "subscriptions": [{"id": 1,
                  "channelId": 999999}]}), json.dumps({"op": "nonsense"}), "{}"):
        await junk.ws.send(frame)
    await junk.ws.send(b"\x07garbage" * 100)
    await junk.ws.send(bytes(range(256)))
    stuck = await Client.connect(port)
    await stuck.run(time.monotonic() + 0.5)
    for topic in stuck.by_topic:
        await stuck.subscribe(topic)
    # stuck is never read again: its socket fills and the server must drop for it.
    return stuck


async def _clients(port: int, early_port: int, launch: subprocess.Popen) -> dict:
    early = await Client.connect(early_port)  # the standalone view, up before the graph
    early_task = asyncio.create_task(early.run(time.monotonic() + 60, want=(GT,)))
    main = await Client.connect(port)
    main_task = asyncio.create_task(main.run(time.monotonic() + 60, want=(GT, "/tf")))
    refused = None
    try:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[OLD],
                                      open_timeout=5):
            pass
    except BaseException as err:
        refused = err
    while not main.messages and launch.poll() is None:
        await asyncio.sleep(0.05)
    await asyncio.sleep(1.0)
    stuck = await _abuse(port)
    abuse_at = time.monotonic()
    outside: BaseException | str | None = "no non-loopback address"
    if (ip := non_loopback_ip()) is not None:
        try:
            async with websockets.connect(f"ws://{ip}:{port}", subprotocols=[SDK],
                                          open_timeout=3):
                outside = None
        except BaseException as err:
            outside = err
    while launch.poll() is None:
        await asyncio.sleep(0.1)
    for c in (main, early, stuck):
        await c.ws.close()
    await asyncio.gather(main_task, early_task, return_exceptions=True)
    after = sum(1 for m in main.messages if m[3] > abuse_at)
    return dict(main=main, early=early, refused=refused, after_abuse=after,
                abuse_at=abuse_at, outside=outside)


@pytest.fixture(scope="module")
def outcome(tmp_path_factory) -> Outcome:
    tmp = tmp_path_factory.mktemp("live")
    cfg = unique_config(tmp, "circle")
    port, early_port = free_port(), free_port()
    bag = tmp / "bag"
    standalone = subprocess.Popen([*CLI, "view", str(early_port)], cwd=REPO, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL)
    launch = subprocess.Popen(
        [*CLI, "launch", "--config", str(cfg), "-p", "scenario.time_mode:=realtime",
         "-p", "scenario.duration:=6", "--view", f"127.0.0.1:{port}", "--bag", str(bag),
         "--quiet"], cwd=REPO, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL)
    try:
        seen = asyncio.run(asyncio.wait_for(_clients(port, early_port, launch), 180))
        out, err = launch.communicate(timeout=60)
        standalone.send_signal(2)
        standalone.wait(timeout=20)
    finally:
        for p in (launch, standalone):
            if p.poll() is None:
                p.kill()
        kill_all(cfg.name)
    assert standalone.returncode == 0, standalone.stdout.read()
    assert not wait_gone(cfg.name)
    return Outcome(subprocess.CompletedProcess(launch.args, launch.returncode, out, err), bag,
                   **seen)


def test_graph_ran_to_its_end(outcome):
    assert outcome.launch.returncode == 0, outcome.launch.stderr
    assert "MSE e_x" in outcome.launch.stdout


def test_every_graph_topic_advertised_with_schema(outcome):
    robots = ("robot1", "robot2", "robot3")
    for client in (outcome.main, outcome.early):
        for topic, msgtype in proto.all_topics(robots, lockstep=False):
            ch = client.by_topic[topic]
            assert ch["schemaName"] == msgtype
            assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
            assert "MSG: std_msgs/Header" in ch["schema"] or "Header" not in ch["schema"]
            assert ch["schema"].strip(), topic


def test_ground_truth_equals_the_bag(outcome):
    got = [m for m in outcome.main.messages if m[0] == GT]
    assert len(got) > 100, f"only {len(got)} messages of {GT}"
    with open_bag(outcome.bag) as b:
        recorded = {stamp_of(bytes(raw)): bytes(raw)
                    for topic, _, _, raw in b.raw_messages() if topic == GT}
    now = time.time_ns()
    # In real time the plants publish from their start, before the recorder's subscription is
    # matched: the view sees stamps before the bag's first. Within the bag's span, a volatile
    # sample can still reach one reader and not yet the other at the edges: a few at most.
    first, last = min(recorded), max(recorded)
    inside = [p for _, _, p, _ in got if first <= stamp_of(p) <= last]
    common = [(stamp_of(p), p) for p in inside if stamp_of(p) in recorded]
    assert len(inside) > 100, f"only {len(inside)} of {len(got)} within the bag's span"
    assert len(common) >= len(inside) - 3, f"{len(inside) - len(common)} stamps not in the bag"
    for stamp, payload in common:
        assert recorded[stamp] == payload, stamp
    for _, log_time, _, _ in got:
        assert abs(log_time - now) < 600e9  # receipt time on the wall clock
    a = _STORE.deserialize_cdr(got[-1][2], ODOMETRY)
    b = _STORE.deserialize_cdr(recorded[stamp_of(got[-1][2])], ODOMETRY)
    assert a.pose.pose.position.x == b.pose.pose.position.x
    if "/tf" in outcome.main.by_topic:
        assert any(m[0] == "/tf" for m in outcome.main.messages)


def test_only_subscribed_topics_are_forwarded(outcome):
    assert {m[0] for m in outcome.main.messages} <= {GT, "/tf"}


def test_foxglove_websocket_v1_only_client_is_refused(outcome):
    err = outcome.refused
    assert isinstance(err, websockets.InvalidStatus), err
    assert err.response.status_code == 400


def test_bad_clients_leave_the_others_unharmed(outcome):
    # the first client kept receiving after the others vanished, sent garbage, stalled
    assert outcome.after_abuse > 50, outcome.after_abuse


def test_standalone_view_adds_topics_that_appear_later(outcome):
    got = [m for m in outcome.early.messages if m[0] == GT]
    assert len(got) > 100, (len(got), GT in outcome.early.by_topic, outcome.early.subscribed)


def test_not_reachable_from_outside(outcome):
    if isinstance(outcome.outside, str):
        pytest.skip(outcome.outside)
    assert isinstance(outcome.outside, OSError), outcome.outside


def test_play_view_serves_the_bag(outcome, tmp_path):
    port = free_port()
    play = subprocess.Popen([*CLI, "play", str(outcome.bag), "--view", str(port)], cwd=REPO,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)

    async def watch() -> Client:
        c = await Client.connect(port)
        task = asyncio.create_task(c.run(time.monotonic() + 60, want=(GT,)))
        while play.poll() is None:
            await asyncio.sleep(0.1)
        await c.ws.close()
        await task
        return c

    try:
        client = asyncio.run(asyncio.wait_for(watch(), 120))
        _, err = play.communicate(timeout=30)
    finally:
        if play.poll() is None:
            play.kill()
    assert play.returncode == 0, err
    with open_bag(outcome.bag) as b:
        recorded = {bytes(raw) for topic, _, _, raw in b.raw_messages() if topic == GT}
    got = [m[2] for m in client.messages if m[0] == GT]
    assert len(got) > 100, (len(got), GT in client.by_topic, client.subscribed, err)
    assert all(p in recorded for p in got)

