"""Malformed messages sent into running nodes: rejected with one warning, never integrated.

Each test starts one real node process in lockstep (no recorder) and drives it as its peers
would (docs/interfaces.md, the four lockstep rules), with the numbers of the core's own
TeamStepper: the plant gets the core's torques, the controller the core's plant state and
references, the planner the core's ground truth. Before the good message of a step the test
sends bad ones of every kind (wrong joint names, wrong array lengths, NaN and infinite
values, zero or non-unit quaternions, wrong point counts, stamps of past and future steps, a
stamp with an invalid nanosec that aliases the current one, a second message of the step).

What must hold: the node's next output equals, byte for byte, what the core says (so no bad
value was used), nothing non-finite is ever published, each kind of fault gives one warning
line naming the topic however many messages carry it, and a node left with only bad input
ends by the lockstep timeout (exit 3) naming the input it waits for and the rejections.
"""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import rclpy
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support import REPO, kill_all, unique_config, wait_gone
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.conversions import base_link
from ddmr_formation_ros.core.types import SlotReference
from ddmr_formation_ros.settings import load_settings

pytestmark = pytest.mark.slow

NAN, INF = math.nan, math.inf
STEP_TIMEOUT = 3.0  # s; the node's lockstep timeout in these tests
QOS = protocol.LOCKSTEP_QOS


# ------------------------------------------------------------------------- bad messages
def restamp(data: bytes, sec: int, nanosec: int) -> bytes:
    """The same serialized message with header.stamp = (sec, nanosec), unchecked."""
    return data[:4] + struct.pack("<iI", sec, nanosec) + data[12:]


def alias(stamp: int) -> bytes:
    """(sec, nanosec) = (-1, 1e9 + stamp): sec * 1e9 + nanosec == stamp, an invalid Time."""
    return struct.pack("<iI", -1, 1_000_000_000 + stamp)


def joint_msg(stamp: int, names: list[str], effort: list[float],
              position: tuple = (), velocity: tuple = ()) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.name, msg.effort = names, effort
    msg.position, msg.velocity = list(position), list(velocity)
    return msg


def odom_msg(stamp: int, x: float, y: float, q: tuple[float, float, float, float]) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.header.frame_id, msg.child_frame_id = "world", "robot1/base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = map(float, q)
    return msg


def reference_msg(stamp: int, joint: str, points: int, transforms: int) -> MultiDOFJointTrajectory:
    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.header.frame_id = "world"
    msg.joint_names = [joint]
    for _ in range(points):
        p = MultiDOFJointTrajectoryPoint()
        p.transforms = [Transform() for _ in range(transforms)]
        for t in p.transforms:
            t.rotation.w = 1.0
        p.velocities, p.accelerations = [Twist()], [Twist()]
        msg.points.append(p)
    return msg


# ------------------------------------------------------------------------ the harness
class Harness:
    """One node process and the test's own rclpy node standing in for its peers."""

    def __init__(self, tmp_path: Path, module: str, *ros_args: str) -> None:
        self.cfg = unique_config(tmp_path, "circle")
        self.settings, _ = load_settings(None, self.cfg, {"scenario.duration": 1.0})
        self.log_path = tmp_path / f"{module}.log"
        self.log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", f"ddmr_formation_ros.nodes.{module}", "--ros-args",
             "--params-file", str(self.cfg), "-p", "scenario.duration:=1.0",
             "-p", f"scenario.step_timeout:={STEP_TIMEOUT}", *ros_args],
            stdout=self.log, stderr=subprocess.STDOUT, cwd=REPO, stdin=subprocess.DEVNULL,
        )
        self.context = Context()
        rclpy.init(context=self.context, args=[])
        self.node = rclpy.create_node("bad_input_driver", context=self.context,
                                      enable_rosout=False)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.inbox: dict[str, dict[int, list[bytes]]] = {}
        self.period_ns = self.settings.scenario.period_ns
        self.covariance = protocol.odom_covariance(self.settings.noise, self.settings.robot)

    def listen(self, topic: str, cls: type) -> None:
        """Keep every message of ``topic`` by its stamp."""
        box = self.inbox.setdefault(topic, {})
        self.node.create_subscription(
            cls, topic, lambda data: box.setdefault(messages.read_stamp(data), []).append(data),
            QOS, raw=True,
        )

    def publisher(self, topic: str, cls: type):
        return self.node.create_publisher(cls, topic, QOS)

    def spin_until(self, done: Callable[[], bool], what: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            self.executor.spin_once(timeout_sec=0.02)
            assert self.proc.poll() is None or done(), f"node exited: {self.output()}"
            assert time.monotonic() < deadline, f"{what}: {self.output()}"

    def settle(self, seconds: float = 0.3) -> None:
        """Spin a little so that the node has handled what was sent."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def matched(self, *publishers) -> None:
        self.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers),
                        "the node never subscribed")

    def output(self) -> str:
        self.log.flush()
        return self.log_path.read_text()

    def warnings(self, topic: str) -> list[str]:
        return [line for line in self.output().splitlines()
                if "rejected" in line and f"on {topic}" in line]

    def wait_exit(self, timeout: float = 30.0) -> int:
        deadline = time.monotonic() + timeout
        while self.proc.poll() is None and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return self.proc.wait(timeout=5)

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.log.close()
        kill_all(str(self.cfg))
        assert not wait_gone(str(self.cfg))


def all_finite_commands(box: dict[int, list[bytes]]) -> bool:
    return all(all(map(math.isfinite, messages.decode_torque_command(d)[1]))
               for msgs in box.values() for d in msgs)


# -------------------------------------------------------------------------------- plant
def test_plant_rejects_bad_commands_and_integrates_only_good_ones(tmp_path):
    h = Harness(tmp_path, "plant_node", "-r", "__ns:=/robot1")
    topic = "/robot1/wheel_torque_cmd"
    try:
        for name, cls in (("ground_truth", Odometry), ("odom", Odometry),
                          ("joint_states", JointState)):
            h.listen(f"/robot1/{name}", cls)
        cmd = h.publisher(topic, JointState)
        h.matched(cmd)
        core = iter(h.settings.stepper(link=messages.WireLink()))
        right, left = "right_wheel_joint", "left_wheel_joint"

        def bad_for(k: int, stamp: int) -> list:
            good = protocol.controller_message(stamp, step.commands[0])[1]
            t = h.period_ns
            return {
                0: [joint_msg(stamp, ["wheel_a", "wheel_b"], [0.1, 0.1]),
                    joint_msg(stamp, [right], [0.1]),
                    joint_msg(stamp, [right, left], [0.1]),
                    joint_msg(stamp, [right, left], [0.1, 0.1, 0.1])],
                1: [joint_msg(stamp, [right, left], [NAN, 0.0])] * 20
                   + [joint_msg(stamp, [left, right], [0.0, INF]),
                      joint_msg(stamp, [right, left], [-INF, -INF])],
                2: [restamp(good, 0, 0), restamp(good, *divmod(stamp + 3 * t, 10**9)),
                    good[:4] + alias(stamp) + good[12:]],
            }.get(k, [])

        for _ in range(4):
            step = next(core)
            stamp = step.k * h.period_ns
            h.spin_until(lambda s=stamp: all(s in box for box in h.inbox.values()),
                         f"no plant state for step {step.k}")
            expected = dict(protocol.plant_messages(stamp, "robot1", step.robots[0], h.covariance))
            for name, box in h.inbox.items():
                assert box[stamp] == [expected[name.rsplit("/", 1)[1]]], f"{name} {step.k}"
            for bad in bad_for(step.k, stamp):
                cmd.publish(bad)
            h.settle()
            assert all(max(box) == stamp for box in h.inbox.values()), "integrated a bad one"
            cmd.publish(protocol.controller_message(stamp, step.commands[0])[1])
            if step.k == 3:  # a second command for step 3: it must not count
                cmd.publish(messages.encode_torque_command(stamp, 5.0, 5.0))
        # Step 4: the plant's state is the core's (the duplicate of step 3 was not used).
        step = next(core)
        stamp = step.k * h.period_ns
        h.spin_until(lambda: all(stamp in box for box in h.inbox.values()), "no step 4")
        expected = dict(protocol.plant_messages(stamp, "robot1", step.robots[0], h.covariance))
        for name, box in h.inbox.items():
            assert box[stamp] == [expected[name.rsplit("/", 1)[1]]], name
        # Only bad commands from now on: the plant waits, then exits 3 naming its input.
        for _ in range(10):
            cmd.publish(joint_msg(stamp, [right, left], [NAN, NAN]))
        assert h.wait_exit() == 3
        out = h.output()
        last = out.strip().splitlines()[-1]
        assert f"waiting for {topic} stamped 0.040 s" in last, last
        assert "messages rejected" in last and "not finite" in last, last
        warned = h.warnings(topic)
        assert len([w for w in warned if "[nan, 0.0]" in w]) == 1, warned  # 20 messages
        for words in ("field 'name' must be exactly", "field 'effort' must have 2 values",
                      "inf", "from a past step", "from a step not reached yet",
                      "header.stamp.nanosec"):
            assert any(words in w for w in warned), (words, warned)
        assert len(warned) <= 10, warned  # 40 bad messages, about one line per kind
        assert all(max(box) == stamp for box in h.inbox.values())
    finally:
        h.close()


# --------------------------------------------------------------------------- controller
def test_controller_rejects_bad_inputs_and_never_publishes_a_nan(tmp_path):
    h = Harness(tmp_path, "ctc_controller_node", "-r", "__ns:=/robot1")
    try:
        h.listen("/robot1/wheel_torque_cmd", JointState)
        box = h.inbox["/robot1/wheel_torque_cmd"]
        pubs = {"odom": h.publisher("/robot1/odom", Odometry),
                "joint_states": h.publisher("/robot1/joint_states", JointState),
                "reference": h.publisher("/robot1/reference", MultiDOFJointTrajectory)}
        h.matched(*pubs.values())
        h.spin_until(lambda: h.node.get_publishers_info_by_topic("/robot1/wheel_torque_cmd"),
                     "no command publisher")
        joint = base_link("robot1")
        right, left = "right_wheel_joint", "left_wheel_joint"
        core = iter(h.settings.stepper(link=messages.WireLink()))

        def inputs(step, stamp: int) -> dict[str, bytes]:
            sample = dict(protocol.plant_messages(stamp, "robot1", step.robots[0], h.covariance))
            return {"odom": sample["odom"], "joint_states": sample["joint_states"],
                    "reference": messages.encode_reference(stamp, joint, step.references[0])}

        def bad_for(k: int, stamp: int, good: dict[str, bytes]) -> list[tuple[str, object]]:
            t = h.period_ns
            return {
                0: [("odom", odom_msg(stamp, NAN, 0.0, (0, 0, 0, 1)))] * 10
                   + [("odom", odom_msg(stamp, 0.0, 0.0, (0, 0, 0, 0))),
                      ("odom", odom_msg(stamp, 0.0, 0.0, (0, 0, 0, 2))),
                      ("joint_states", joint_msg(stamp, [right, "x"], [0, 0], (0, 0), (0, 0))),
                      ("joint_states", joint_msg(stamp, [right, left], [0, 0], (0, 0), (0,)))],
                1: [("reference", messages.encode_reference(stamp, joint, SlotReference(
                        0.0, 0.0, 0.0, INF, 0.0, 0.0, 0.0, 0.0, 0.0))),
                    ("reference", reference_msg(stamp, joint, points=2, transforms=1)),
                    ("reference", reference_msg(stamp, joint, points=1, transforms=2)),
                    ("reference", reference_msg(stamp, joint, points=0, transforms=1)),
                    ("reference", reference_msg(stamp, "robot2/base_link", 1, 1))],
                2: [("odom", restamp(good["odom"], 0, 0)),
                    ("reference", restamp(good["reference"], *divmod(stamp + 5 * t, 10**9))),
                    ("joint_states", good["joint_states"][:4] + alias(stamp)
                     + good["joint_states"][12:])],
            }.get(k, [])

        for _ in range(4):
            step = next(core)
            stamp = step.k * h.period_ns
            good = inputs(step, stamp)
            for name, msg in bad_for(step.k, stamp, good):
                pubs[name].publish(msg)
            h.settle()
            assert stamp not in box, f"a command for step {step.k} from bad inputs"
            if step.k == 3:  # a second odom of the step, after the first: not used
                pubs["odom"].publish(good.pop("odom"))
                pubs["odom"].publish(odom_msg(stamp, 9.0, 9.0, (0, 0, 0, 1)))
                h.settle()
            for name, data in good.items():
                pubs[name].publish(data)
            h.spin_until(lambda s=stamp: s in box, f"no command for step {step.k}")
            expected = protocol.controller_message(stamp, step.commands[0])[1]
            assert box[stamp] == [expected], f"command of step {step.k} differs from the core"
        # Finite inputs so large that the torque overflows: exit 4, nothing published.
        step = next(core)
        stamp = step.k * h.period_ns
        good = inputs(step, stamp)
        pubs["odom"].publish(odom_msg(stamp, 1e308, -1e308, (0, 0, 0, 1)))
        pubs["joint_states"].publish(good["joint_states"])
        pubs["reference"].publish(good["reference"])
        assert h.wait_exit() == 4
        last = h.output().strip().splitlines()[-1]
        assert "not finite" in last and "0.040 s" in last, last
        assert stamp not in box and all_finite_commands(box)
        for topic, words in (("/robot1/odom", "pose.position.x' is not finite"),
                             ("/robot1/odom", "zero quaternion"),
                             ("/robot1/odom", "not a unit quaternion"),
                             ("/robot1/odom", "from a past step"),
                             ("/robot1/odom", "a second message"),
                             ("/robot1/joint_states", "field 'name'"),
                             ("/robot1/joint_states", "field 'velocity' must have 2 values"),
                             ("/robot1/joint_states", "header.stamp.nanosec"),
                             ("/robot1/reference", "velocities[0].linear.x' is not finite"),
                             ("/robot1/reference", "field 'points' must hold exactly 1"),
                             ("/robot1/reference", "transforms' must hold exactly 1"),
                             ("/robot1/reference", "joint_names"),
                             ("/robot1/reference", "from a step not reached yet")):
            assert any(words in w for w in h.warnings(topic)), (topic, words, h.output())
        assert len([w for w in h.warnings("/robot1/odom") if "(nan)" in w]) == 1  # 10 sent
    finally:
        h.close()


# ------------------------------------------------------------------------------ planner
def test_planner_rejects_bad_ground_truth_and_times_out_naming_it(tmp_path):
    h = Harness(tmp_path, "formation_planner_node")
    robots = h.settings.robots
    try:
        for r in robots:
            h.listen(f"/{r}/reference", MultiDOFJointTrajectory)
        h.listen("/clock", Clock)
        truth = {r: h.publisher(f"/{r}/ground_truth", Odometry) for r in robots}
        h.matched(*truth.values())
        core = iter(h.settings.stepper(link=messages.WireLink()))
        for _ in range(3):
            step = next(core)
            stamp = step.k * h.period_ns
            good = {r: dict(protocol.plant_messages(stamp, r, s))["ground_truth"]
                    for r, s in zip(robots, step.robots, strict=True)}
            bad = {
                0: [("robot2", odom_msg(stamp, NAN, NAN, (0, 0, 0, 1)))] * 10
                   + [("robot3", odom_msg(stamp, 0.0, 0.0, (0, 0, 0, 0)))],
                1: [("robot1", restamp(good["robot1"], *divmod(stamp + h.period_ns, 10**9))),
                    ("robot1", restamp(good["robot1"], 0, 0)),
                    ("robot3", odom_msg(stamp, 0.0, INF, (0, 0, 0, 1)))],
            }.get(step.k, [])
            for r, msg in bad:
                truth[r].publish(msg)
            for r in robots[:-1]:
                truth[r].publish(good[r])
            h.settle()
            assert stamp not in h.inbox["/clock"], "a step without every good ground truth"
            truth[robots[-1]].publish(good[robots[-1]])
            h.spin_until(lambda s=stamp: all(s in h.inbox[f"/{r}/reference"] for r in robots),
                         f"no references for step {step.k}")
            expected = dict(protocol.PlannerMessages(h.settings).step(
                step.k, stamp, step.structure, step.references,
                [(stamp, s.ground_truth) for s in step.robots]))
            for r in robots:
                assert h.inbox[f"/{r}/reference"][stamp] == [expected[f"/{r}/reference"]]
        # Step 3: robot2 sends only NaN: the planner waits, then exits 3 naming it.
        step = next(core)
        stamp = step.k * h.period_ns
        for r, s in zip(robots, step.robots, strict=True):
            data = dict(protocol.plant_messages(stamp, r, s))["ground_truth"]
            truth[r].publish(odom_msg(stamp, NAN, 0.0, (0, 0, 0, 1)) if r == "robot2" else data)
        assert h.wait_exit() == 3
        last = h.output().strip().splitlines()[-1]
        assert "waiting for /robot2/ground_truth stamped 0.030 s" in last, last
        assert "/robot1/ground_truth" not in last.split("(")[0], last
        assert "messages rejected" in last, last
        for topic, words in (("/robot2/ground_truth", "not finite"),
                             ("/robot3/ground_truth", "zero quaternion"),
                             ("/robot1/ground_truth", "from a step not reached yet"),
                             ("/robot1/ground_truth", "from a past step"),
                             ("/robot3/ground_truth", "pose.position.y' is not finite")):
            assert any(words in w for w in h.warnings(topic)), (topic, words, h.output())
        assert len([w for w in h.warnings("/robot2/ground_truth") if "(nan)" in w]) <= 2
        assert stamp not in h.inbox["/clock"]
    finally:
        h.close()


# --------------------------------------------------------------------- real time (plant)
def test_realtime_plant_holds_the_last_good_command_then_zero_torque(tmp_path):
    """Real time: bad commands are rejected, the last good one is held for at most
    graph.input_timeout, then the wheels get zero torque; no NaN is ever applied."""
    h = Harness(tmp_path, "plant_node", "-r", "__ns:=/robot1", "-p",
                "scenario.time_mode:=realtime", "-p", "graph.input_timeout:=0.3")
    topic = "/robot1/wheel_torque_cmd"
    try:
        h.listen("/robot1/joint_states", JointState)
        box = h.inbox["/robot1/joint_states"]
        cmd = h.publisher(topic, JointState)
        h.matched(cmd)

        def efforts() -> list[tuple[float, float]]:
            return [(w.effort_r, w.effort_l) for msgs in box.values() for d in msgs
                    for w in [messages.decode_joint_state(d)[1]]]

        def send_for(seconds: float, msg) -> list[tuple[float, float]]:
            box.clear()
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                cmd.publish(msg)
                h.settle(0.02)
            return efforts()

        good = messages.encode_torque_command(0, 0.02, -0.02)
        assert (0.02, -0.02) in send_for(1.0, good)
        # NaN commands only: the good one is held (at most 0.3 s), then zero torque.
        bad = send_for(1.5, joint_msg(0, ["right_wheel_joint", "left_wheel_joint"], [NAN, 0.0]))
        assert all(math.isfinite(a) and math.isfinite(b) for a, b in bad), bad
        assert set(bad) <= {(0.02, -0.02), (0.0, 0.0)}, set(bad)
        assert bad[-1] == (0.0, 0.0), bad[-5:]
        warned = h.warnings(topic)
        assert len(warned) == 1 and "not finite" in warned[0], warned  # ~70 NaN commands
        h.proc.send_signal(2)  # SIGINT: how a real-time node is stopped
        assert h.wait_exit() == 0
    finally:
        h.close()
