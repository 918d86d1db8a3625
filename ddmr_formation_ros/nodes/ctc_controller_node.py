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
from typing import Any

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from .. import messages
from .. import protocol as proto
from ..conversions import base_link
from ..core.control import ControlOutput, LeaderFollowerController
from ..settings import Settings
from .base import EXIT_DIVERGED, FormationNode, finite, run_node
from .lockstep import LockstepInputs
from .realtime import RealtimeInputs, Watchdog

_INPUTS = (proto.ODOM, proto.JOINT_STATES, proto.REFERENCE)


class CtcControllerNode(FormationNode):
    """The core's controller behind three subscriptions (four for an SBC follower) and one
    publisher. Its active gain set, spring, damper and estimator noise are live parameters."""

    role = "controller"

    def __init__(self, **node_options: Any) -> None:
        super().__init__("ctc_controller_node", **node_options)
        self.robot = self.robot_name()
        self.controller = self.settings.controller(self.robot)
        self.pub = self.create_publisher(JointState, proto.TORQUE_CMD, proto.offered_qos(""))
        self.gate.add(self.pub, consumers=1)  # the plant
        topics = {n: f"{self.get_namespace()}/{n}" for n in _INPUTS}
        leader = proto.sbc_leader(self.settings.controller_mode, self.settings.robots, self.robot)
        if isinstance(self.controller, LeaderFollowerController) and leader is not None:
            topics[proto.LEADER_ODOM] = proto.robot_topic(leader, proto.ODOM)
        if self.lockstep:
            # The leader may run one step ahead of this follower: its odom of t_(k+1) can come
            # before this follower's own inputs of t_k (the leader's plant needs only the
            # planner's references of t_k, not this controller's command).
            self.inputs = LockstepInputs(self, topics, self.act, ahead=proto.LEADER_ODOM)
        else:
            self.inputs = RealtimeInputs(self, topics, self.act_realtime,
                                         tick=(proto.ODOM, proto.JOINT_STATES))
        joint = base_link(self.robot)
        self.decode_reference = lambda data: messages.decode_reference(data, joint)
        qos = proto.input_qos(not self.lockstep)
        self.create_subscription(Odometry, proto.ODOM, self.on_odom, qos, raw=True)
        self.create_subscription(JointState, proto.JOINT_STATES, self.on_joints, qos, raw=True)
        self.create_subscription(
            MultiDOFJointTrajectory, proto.REFERENCE, self.on_reference, qos, raw=True
        )
        if proto.LEADER_ODOM in topics:
            self.create_subscription(
                Odometry, topics[proto.LEADER_ODOM], self.on_leader_odom, qos, raw=True
            )
        if self.lockstep:
            self.wait.expect()
        else:
            self.watchdog = Watchdog(self, self.inputs, stop=self.publish_stop,
                                     resume=self.controller.reset)

    def on_odom(self, data: bytes) -> None:
        self.inputs.receive(proto.ODOM, data, messages.decode_odometry)

    def on_leader_odom(self, data: bytes) -> None:
        self.inputs.receive(proto.LEADER_ODOM, data, messages.decode_odometry)

    def on_joints(self, data: bytes) -> None:
        self.inputs.receive(proto.JOINT_STATES, data, messages.decode_joint_state)

    def on_reference(self, data: bytes) -> None:
        self.inputs.receive(proto.REFERENCE, data, self.decode_reference)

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

    def not_finite(self, stamp: int, cmd: ControlOutput) -> str:
        """The error line for a command that is not finite (it is never published)."""
        return (f"the torque command of {self.robot} for t = {stamp * 1e-9:.3f} s is not finite "
                f"([{cmd.tau_r}, {cmd.tau_l}]) from finite inputs: they, or the gains, are too "
                "large; it was not published")

    def act(self, stamp: int, have: dict[str, object]) -> None:
        """Lockstep: every input of t_k is in: publish wheel_torque_cmd for t_k."""
        self.step_boundary()
        cmd = self.control(have)
        if not finite(cmd.tau_r, cmd.tau_l):
            self.fail(EXIT_DIVERGED, self.not_finite(stamp, cmd))
            return
        self.pub.publish(proto.controller_message(stamp, cmd)[1])
        if self.k >= self.steps:
            self.finish([self.pub])
            return
        self.next_step()

    def act_realtime(self, stamp: int) -> None:
        """Real time: a plant tick (its odom and joint_states stamped ``stamp``) is in: publish
        the command for it from the latest inputs, or the safe stop if one is stale."""
        have = self.watchdog.fresh()
        if have is None:
            return
        # The reference was computed at its own stamp, a period or so before the measurement
        # (more when the planner's tick was late): bring it to the measurement's time (both
        # stamps are the ROS clock). Second order in the lag is accurate for as long as an
        # input may be old (graph.input_timeout); a slot left behind would make the robot brake
        # for the planner's lateness (a torque kick at every late planner tick).
        lag = (self.inputs.stamps[proto.ODOM] - self.inputs.stamps[proto.REFERENCE]) * 1e-9
        if 0.0 < lag <= self.settings.graph.input_timeout:
            have[proto.REFERENCE] = have[proto.REFERENCE].advanced(lag)
        self.step_boundary()
        cmd = self.control(have)
        if not finite(cmd.tau_r, cmd.tau_l):
            self.get_logger().error(self.not_finite(stamp, cmd), throttle_duration_sec=5.0)
            self.watchdog.trip(stamp)
            return
        self.publish(self.pub, proto.controller_message(stamp, cmd)[1])

    def publish_stop(self, stamp: int) -> None:
        """Real time's safe stop: zero wheel torque (the robot coasts to rest)."""
        self.publish(self.pub, proto.stop_message(stamp)[1])


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ctc_controller_node``."""
    sys.exit(run_node(CtcControllerNode, args))


if __name__ == "__main__":
    main()
