"""ctc_controller_node: one robot's outer loop + computed torque + virtual-structure torque.

Lockstep: once it holds odom, joint_states and reference stamped t_k, it publishes
wheel_torque_cmd for t_k. Real time: it acts on every plant tick (its odom and joint_states) with
the latest reference, brought forward to the tick's time (SlotReference.advanced).

Leader-follower mode (``controller.mode: leader_follower``): a follower's controller also
subscribes to the leader's odom (/robot1/odom) and, in lockstep, waits for it stamped t_k as a
fourth input; its slot comes from that odom (core.control.sbc_slot), the reference only says
which step it is. The leader's controller is the plain virtual-structure one.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from .. import protocol as proto
from .. import wire
from ..conversions import base_link
from ..core.control import ControlOutput, LeaderFollowerController
from ..settings import Settings
from .base import EXIT_DIVERGED, FormationNode, finite, run_node

_INPUTS = (proto.ODOM, proto.JOINT_STATES, proto.REFERENCE)


class CtcControllerNode(FormationNode):
    """The core's controller behind three subscriptions (four for an SBC follower) and one
    publisher. Its active gain set, spring, damper and estimator noise are live parameters."""

    role = "controller"

    def __init__(self, **node_options: Any) -> None:
        super().__init__("ctc_controller_node", **node_options)
        self.robot = self.robot_name()
        self.controller = self.settings.controller(self.robot)
        s = self.settings.scenario
        qos = proto.offered_qos("")
        inputs = proto.input_qos(not self.lockstep)
        self.pub = self.create_publisher(JointState, proto.TORQUE_CMD, qos)
        self.gate_on(self.pub, consumers=1)  # the plant
        self.joint = base_link(self.robot)
        self.create_subscription(Odometry, proto.ODOM, self.on_odom, inputs, raw=True)
        self.create_subscription(JointState, proto.JOINT_STATES, self.on_joints, inputs, raw=True)
        self.create_subscription(
            MultiDOFJointTrajectory, proto.REFERENCE, self.on_reference, inputs, raw=True
        )
        self.input_names: tuple[str, ...] = _INPUTS
        self.topics = {n: f"{self.get_namespace()}/{n}" for n in _INPUTS}
        leader = proto.sbc_leader(self.settings.controller_mode, self.settings.robots, self.robot)
        if isinstance(self.controller, LeaderFollowerController) and leader is not None:
            self.input_names = (*_INPUTS, proto.LEADER_ODOM)
            self.topics[proto.LEADER_ODOM] = proto.robot_topic(leader, proto.ODOM)
            self.create_subscription(
                Odometry, self.topics[proto.LEADER_ODOM], self.on_leader_odom, inputs, raw=True
            )
        self.inputs: dict[int, dict[str, object]] = {}
        # Real time: the latest value of each input and when it was measured (monotonic s).
        self.latest: dict[str, tuple[float, object]] = {}
        self.stamps: dict[str, int] = {}  # real time: each input's latest stamp (ns)
        self.acted: int | None = None  # real time: the plant stamp last acted on (ns)
        self.stopped = False
        self.tracked = False  # real time: has it ever had every input (else: still starting)
        if self.lockstep:
            self.waiting(self.describe_missing)
        else:
            self.create_timer(s.control_period, self.watchdog)

    def describe_missing(self) -> str:
        have = self.inputs.get(self.clock.stamp(self.k), {})
        missing = [self.topics[n] for n in self.input_names if n not in have]
        return f"{', '.join(missing)} stamped {self.clock.stamp(self.k) * 1e-9:.3f} s"

    def on_odom(self, data: bytes) -> None:
        self.receive(proto.ODOM, data, wire.decode_odometry)

    def on_leader_odom(self, data: bytes) -> None:
        self.receive(proto.LEADER_ODOM, data, wire.decode_odometry)

    def on_joints(self, data: bytes) -> None:
        self.receive(proto.JOINT_STATES, data, wire.decode_joint_state)

    def on_reference(self, data: bytes) -> None:
        self.receive(proto.REFERENCE, data, lambda d: wire.decode_reference(d, self.joint))

    def receive(self, name: str, data: bytes, decode) -> None:
        """Decode one input; a message that cannot be used is rejected (rate-limited warning):
        lockstep waits on for a good one of t_k, real time keeps the last good one until it
        is older than graph.input_timeout (then the watchdog commands zero torque)."""
        topic = self.topics[name]
        try:
            stamp, value = decode(data)
        except ValueError as exc:
            self.rejects.reject(topic, str(exc))
            return
        if not self.lockstep:
            self.latest[name] = (self.measured_at(stamp), value)
            self.stamps[name] = stamp
            # Act once per plant tick, when its odom and joint_states (same stamp) are both
            # in: the plant applies the command over the period that tick began, so acting
            # on the measurement (not on the planner's timer) adds no delay.
            if name in (proto.ODOM, proto.JOINT_STATES) and self.stamps.get(
                proto.ODOM
            ) == self.stamps.get(proto.JOINT_STATES) != self.acted:
                self.acted = stamp
                self.act_realtime(stamp)
            return
        # The leader may run one step ahead of this follower: its odom of t_(k+1) can come
        # before this follower's own inputs of t_k (the leader's plant needs only the planner's
        # references of t_k, not this controller's command). It is kept for the next step.
        early = name == proto.LEADER_ODOM and stamp == self.clock.stamp(self.k + 1)
        if not early and not self.is_current(topic, stamp):
            return
        have = self.inputs.setdefault(stamp, {})
        if name in have:  # the first message of a step counts, as in the plant
            self.rejects.reject(topic, f"a second message stamped {stamp * 1e-9:.3f} s")
            return
        have[name] = value
        if len(have) == len(self.input_names):
            del self.inputs[stamp]
            self.when_open(lambda: self.act(stamp, have))

    def control(self, have: dict[str, object]) -> ControlOutput:
        """The controller's output for one step's inputs (the leader's odom for a follower)."""
        if isinstance(self.controller, LeaderFollowerController):
            return self.controller.compute(
                have[proto.REFERENCE], have[proto.ODOM], have[proto.JOINT_STATES],
                have[proto.LEADER_ODOM],
            )
        return self.controller.compute(
            have[proto.REFERENCE], have[proto.ODOM], have[proto.JOINT_STATES]
        )

    def retune(self, settings: Settings) -> None:
        """New gains (and estimator noise) from this step on; the controller's state carries
        on."""
        self.controller.retune(settings.gains, settings.estimator)

    def act(self, stamp: int, have: dict[str, object]) -> None:
        self.step_boundary()
        cmd = self.control(have)
        if not finite(cmd.tau_r, cmd.tau_l):
            self.fail(EXIT_DIVERGED, self.not_finite(stamp, cmd))
            return
        _, out = proto.controller_message(stamp, cmd)
        self.pub.publish(out)
        if self.k >= self.steps:
            self.waiting(None)
            self.finish([self.pub])
            return
        self.k += 1
        self.waiting(self.describe_missing)

    def not_finite(self, stamp: int, cmd: ControlOutput) -> str:
        """The error line for a command that is not finite (it is never published)."""
        return (f"the torque command of {self.robot} for t = {stamp * 1e-9:.3f} s is not finite "
                f"([{cmd.tau_r}, {cmd.tau_l}]) from finite inputs: they, or the gains, are too "
                "large; it was not published")

    # -- real time --------------------------------------------------------------------------
    def fresh_inputs(self) -> dict[str, object] | None:
        """The latest inputs if every one is younger than graph.input_timeout, else None."""
        limit = time.monotonic() - self.settings.graph.input_timeout
        stale = any(t < limit for t, _ in self.latest.values())
        if len(self.latest) < len(self.input_names) or stale:
            return None
        return {name: value for name, (_, value) in self.latest.items()}

    def measured_at(self, stamp: int) -> float:
        """When (monotonic s) an input stamped ``stamp`` (ns, ROS clock) was measured: its
        arrival, earlier by its age when it comes late (held up by a lost packet that DDS sent
        again), so a late input is as stale as its stamp says. Across hosts this needs the
        hosts' clocks synchronized (as every stamp-based check in ROS does)."""
        age = (self.get_clock().now().nanoseconds - stamp) * 1e-9
        return time.monotonic() - max(0.0, age)

    def act_realtime(self, stamp: int) -> None:
        if not self.context.ok():  # being stopped: rclpy's SIGINT handler shut it down
            return
        have = self.fresh_inputs()
        if have is None:
            self.safe_stop(self.get_clock().now().nanoseconds)  # computed from no input: now
            return
        if self.stopped:
            self.get_logger().info("inputs are back: control resumes" if self.tracked
                                   else "every input is in: control starts")
            self.stopped = False
            self.controller.reset()
        self.tracked = True
        # The reference was computed at its own stamp, a period or so before the measurement
        # (more when the planner's tick was late): bring it to the measurement's time (both
        # stamps are the ROS clock). Second order in the lag is accurate for as long as an
        # input may be old (graph.input_timeout); a slot left behind would make the robot brake
        # for the planner's lateness (a torque kick at every late planner tick).
        lag = (self.stamps[proto.ODOM] - self.stamps[proto.REFERENCE]) * 1e-9
        if 0.0 < lag <= self.settings.graph.input_timeout:
            have[proto.REFERENCE] = have[proto.REFERENCE].advanced(lag)
        self.step_boundary()
        cmd = self.control(have)
        if not finite(cmd.tau_r, cmd.tau_l):
            self.get_logger().error(self.not_finite(stamp, cmd), throttle_duration_sec=5.0)
            self.safe_stop(stamp)
            return
        self.publish(self.pub, proto.controller_message(stamp, cmd)[1])

    def watchdog(self) -> None:
        """Real time: command zero torque while any input is older than graph.input_timeout."""
        if not self.context.ok():  # being stopped: rclpy's SIGINT handler shut it down
            return
        if self.latest and self.fresh_inputs() is None:
            self.safe_stop(self.get_clock().now().nanoseconds)

    def safe_stop(self, stamp: int) -> None:
        """Zero wheel torque: the robot coasts to rest under its friction."""
        if not self.stopped:
            ages = {n: time.monotonic() - t for n, (t, _) in self.latest.items()}
            missing = [n for n in self.input_names if n not in ages or
                       ages[n] > self.settings.graph.input_timeout]
            if self.tracked:
                self.get_logger().warning(
                    f"stale inputs {missing} (older than {self.settings.graph.input_timeout:g} "
                    "s): commanding zero torque"
                )
            else:  # the start: the first reference is on its way
                self.get_logger().info(f"waiting for {missing}: zero torque until they come")
            self.stopped = True
        self.publish(self.pub, proto.stop_message(stamp)[1])


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ctc_controller_node``."""
    sys.exit(run_node(CtcControllerNode, args))


if __name__ == "__main__":
    main()
