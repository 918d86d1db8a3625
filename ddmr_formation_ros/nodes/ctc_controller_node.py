"""ctc_controller_node: one robot's outer loop + computed torque + virtual-structure torque.

Lockstep: once it holds odom, joint_states and reference stamped t_k, it publishes
wheel_torque_cmd for t_k. Real time: it acts on every reference with the latest inputs.
"""

from __future__ import annotations

import sys
from typing import Any

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from .. import protocol as proto
from .. import wire
from ..conversions import base_link
from .base import FormationNode, run_node

_INPUTS = (proto.ODOM, proto.JOINT_STATES, proto.REFERENCE)


class CtcControllerNode(FormationNode):
    """The core's CtcController behind three subscriptions and one publisher."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("ctc_controller_node", **node_options)
        self.robot = self.robot_name()
        self.controller = self.settings.controller(self.robot)
        s = self.settings.scenario
        self.clock = proto.StepClock.from_periods(s.control_period, s.marker_period)
        self.steps = s.steps
        qos = proto.offered_qos("")
        self.pub = self.create_publisher(JointState, proto.TORQUE_CMD, qos)
        self.gate_on(self.pub, consumers=1)  # the plant
        self.joint = base_link(self.robot)
        self.create_subscription(Odometry, proto.ODOM, self.on_odom, qos, raw=True)
        self.create_subscription(JointState, proto.JOINT_STATES, self.on_joints, qos, raw=True)
        self.create_subscription(
            MultiDOFJointTrajectory, proto.REFERENCE, self.on_reference, qos, raw=True
        )
        self.inputs: dict[int, dict[str, object]] = {}
        self.k = 0
        self.waiting(self.describe_missing)

    def describe_missing(self) -> str:
        have = self.inputs.get(self.clock.stamp(self.k), {})
        missing = [f"{self.get_namespace()}/{n}" for n in _INPUTS if n not in have]
        return f"{', '.join(missing)} stamped {self.clock.stamp(self.k) * 1e-9:.3f} s"

    def on_odom(self, data: bytes) -> None:
        self.receive(proto.ODOM, data, wire.decode_odometry)

    def on_joints(self, data: bytes) -> None:
        self.receive(proto.JOINT_STATES, data, wire.decode_joint_state)

    def on_reference(self, data: bytes) -> None:
        self.receive(proto.REFERENCE, data, lambda d: wire.decode_reference(d, self.joint))

    def receive(self, name: str, data: bytes, decode) -> None:
        try:
            stamp, value = decode(data)
        except ValueError as exc:
            self.get_logger().error(f"ignored {name}: {exc}")
            return
        expected = self.clock.stamp(self.k)
        if stamp != expected:
            self.get_logger().warning(
                f"ignored {name} stamped {stamp * 1e-9:.3f} s, expected {expected * 1e-9:.3f} s"
            )
            return
        have = self.inputs.setdefault(stamp, {})
        have[name] = value
        if len(have) == len(_INPUTS):
            del self.inputs[stamp]
            self.when_open(lambda: self.act(stamp, have))

    def act(self, stamp: int, have: dict[str, object]) -> None:
        cmd = self.controller.compute(
            have[proto.REFERENCE], have[proto.ODOM], have[proto.JOINT_STATES]
        )
        _, out = proto.controller_message(stamp, cmd)
        self.pub.publish(out)
        if self.k >= self.steps:
            self.waiting(None)
            self.finish([self.pub])
            return
        self.k += 1
        self.waiting(self.describe_missing)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ctc_controller_node``."""
    sys.exit(run_node(CtcControllerNode, args))


if __name__ == "__main__":
    main()
