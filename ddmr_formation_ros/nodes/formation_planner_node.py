"""formation_planner_node: moves the virtual structure and publishes every robot's reference.

Lockstep: once it holds ground_truth stamped t_k from every robot, it publishes /clock = t_k,
every robot's reference and tracking error for t_k, the /formation/ topics and /tf, then advances
the structure.
It is the graph's time keeper: /clock carries the sim time (in real time the graph runs on the
system clock and there is no /clock). It publishes /tf_static once, at its start. With
scenario.pace X > 0 it publishes step k no earlier than t0 + t_k / X of wall time (t0: when step
0 went out), so the run goes at most X times real time and publishes the same bytes.

Real time: every period it moves the structure by the wall time elapsed. It starts only once
every robot's controller tracks its slot (a wheel_torque_cmd carrying a wheel-speed
reference): until then it publishes the slots at s = 0 at rest (VirtualStructure.hold), so
the structure does not run ahead of robots whose first references DDS has not delivered yet.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from .. import messages
from .. import protocol as proto
from ..core.types import Pose2D
from ..settings import Settings
from .base import EXIT_DIVERGED, FormationNode, finite, run_node
from .lockstep import LockstepInputs
from .pacing import PacedSteps
from .realtime import LatestInputs


class FormationPlannerNode(FormationNode):
    """The virtual structure behind one subscription per robot and the reference publishers."""

    keeps_time = True
    role = "planner"

    def __init__(self, **node_options: Any) -> None:
        super().__init__("formation_planner_node", **node_options)
        s = self.settings
        self.robots = s.robots
        self.structure = s.virtual_structure()
        self.messages = proto.PlannerMessages(s)
        inputs = proto.input_qos(not self.lockstep)
        self.ref_pubs = {
            r: self.create_publisher(
                MultiDOFJointTrajectory, proto.robot_topic(r, proto.REFERENCE),
                proto.offered_qos(proto.REFERENCE),
            )
            for r in self.robots
        }
        types = {proto.FORMATION_STATE: Odometry, proto.FORMATION_PROGRESS: TimeReference,
                 proto.FORMATION_MARKERS: MarkerArray,
                 **{proto.robot_topic(r, proto.TRACKING_ERROR): Vector3Stamped
                    for r in self.robots}}
        if self.lockstep:
            types[proto.CLOCK_TOPIC] = Clock
        if proto.TF_AVAILABLE:
            from tf2_msgs.msg import TFMessage

            types[proto.TF_TOPIC] = types[proto.TF_STATIC_TOPIC] = TFMessage
        self.graph_pubs = {t: self.create_publisher(cls, t, proto.offered_qos(t))
                           for t, cls in types.items()}
        self.pubs = {**{proto.robot_topic(r, proto.REFERENCE): p for r, p in self.ref_pubs.items()},
                     **self.graph_pubs}
        for p in self.ref_pubs.values():
            self.gate.add(p, consumers=1)  # the robot's controller
        for p in self.graph_pubs.values():
            self.gate.add(p, consumers=0)  # only the recorder, when there is one
        topics = {r: proto.robot_topic(r, proto.GROUND_TRUTH) for r in self.robots}
        if self.lockstep:
            self.truths = LockstepInputs(self, topics, self.step_in)
            pace = s.scenario.pace
            self.publish_paced = (PacedSteps(self, pace, self.publish_step) if pace > 0
                                  else self.publish_step)
        else:
            self.truths = LatestInputs(self, topics)  # a robot keeps its last good position
        receive = self.truths.receive
        for r in self.robots:
            self.create_subscription(
                Odometry, topics[r],
                lambda data, r=r: receive(r, data, messages.decode_odometry), inputs, raw=True,
            )
        self.tracking: set[str] = set()  # real time: robots whose controller tracks its slot
        self.command_subs = [] if self.lockstep else [
            self.create_subscription(
                JointState, proto.robot_topic(r, proto.TORQUE_CMD),
                lambda data, r=r: self.on_command(r, data), inputs, raw=True,
            )
            for r in self.robots
        ]
        self.t0: float | None = None
        self.last_tick = 0.0
        self.warm_up()
        stamp = 0 if self.lockstep else self.get_clock().now().nanoseconds
        for topic, msg in self.messages.static(stamp):  # transient local: late joiners get it
            self.pubs[topic].publish(msg)
        if self.lockstep:
            self.wait.expect()
        else:
            self.create_timer(s.scenario.control_period, self.realtime_tick)

    def warm_up(self) -> None:
        """Build one step's messages before the run: the first marker serialization builds
        rosbags' type store (about 0.2 s), which would otherwise stall the first real-time
        ticks while the plants already run."""
        structure = self.settings.virtual_structure()
        slots = structure.initial_slots()
        state, refs = structure.step([(r.x, r.y) for r in slots])
        truth = [(0, Pose2D(r.x, r.y, r.theta, 0.0, 0.0)) for r in slots]
        proto.PlannerMessages(self.settings).step(0, 0, state, refs, truth)

    def step_in(self, stamp: int, have: dict[str, Pose2D]) -> None:
        """Lockstep: every robot's ground truth of t_k is in: publish step k (paced)."""
        self.publish_paced(stamp, [(stamp, have[r]) for r in self.robots])

    def on_command(self, robot: str, data: bytes) -> None:
        """Real time, before the start: a command with a wheel-speed reference means the
        robot's controller has its reference and tracks it."""
        try:
            _, speed_ref = messages.decode_speed_reference(data)
        except ValueError:
            return  # the plant rejects (and reports) a bad command; here it only does not count
        if speed_ref is not None:
            self.tracking.add(robot)

    def realtime_tick(self) -> None:
        """Move the structure by the wall time elapsed and publish with the latest positions.

        The structure's clock starts when every robot has reported once and every controller
        tracks its slot (held at rest until then); references are stamped with the ROS clock
        (system time), each robot's /tf transform with the stamp of its latest ground truth.
        """
        if not self.context.ok():  # being stopped: rclpy's SIGINT handler shut it down
            return
        now = time.monotonic()
        if self.t0 is None:
            if not self.truths.complete() or not self.gate.is_open():
                return
            if len(self.tracking) < len(self.robots):
                self.publish_hold(self.get_clock().now().nanoseconds)
                return
            for sub in self.command_subs:  # started: no longer needed
                self.destroy_subscription(sub)
            self.command_subs = []
            self.t0 = self.last_tick = now
        dt, self.last_tick = now - self.last_tick, now
        stamp = self.get_clock().now().nanoseconds
        latest = self.truths.latest
        self.publish_step(stamp, [latest[r] for r in self.robots], dt)

    def retune(self, settings: Settings) -> None:
        """A new formation feedback gain from this step on (s and its rate carry on)."""
        self.structure.retune(settings.feedback_gain)

    def publish_hold(self, stamp: int) -> None:
        """Real time, before the start: every robot's slot at s = 0, at rest."""
        for topic, msg in proto.reference_messages(stamp, self.robots, self.structure.hold()[1]):
            self.pubs[topic].publish(msg)

    def publish_step(self, stamp: int, truth: list[tuple[int, Pose2D]],
                     dt: float | None = None) -> None:
        """Advance the structure from the robots' ground truths (stamp ns, pose) and publish
        step k (stamped ``stamp``, int ns); ``dt`` (s): real time's elapsed wall time."""
        self.step_boundary()
        actual = [(p.x, p.y) for _, p in truth]
        state, refs = self.structure.step(actual, dt)
        if not all(finite(r.x, r.y, r.theta, r.vx, r.vy, r.omega, r.ax, r.ay, r.alpha)
                   for r in refs):
            t = stamp * 1e-9
            self.fail(EXIT_DIVERGED, f"the references for t = {t:.3f} s are not finite (robot "
                                     f"positions {actual}): nothing was published")
            return
        for topic, msg in self.messages.step(self.k, stamp, state, refs, truth):
            if not self.publish(self.pubs[topic], msg):
                return  # being stopped
        t = self.clock.stamp(self.k) * 1e-9 if self.lockstep else self.last_tick - self.t0
        if self.k % 100 == 0 or self.k >= self.steps:
            print(f"progress t={t:.3f}", flush=True)
        done = self.k >= self.steps if self.lockstep else t >= self.settings.scenario.duration
        if done:
            self.finish(list(self.pubs.values()))
            return
        self.next_step()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``formation_planner_node``."""
    sys.exit(run_node(FormationPlannerNode, args))


if __name__ == "__main__":
    main()
