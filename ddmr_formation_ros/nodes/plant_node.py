"""plant_node: integrates one robot's dynamics and publishes what it measures.

Lockstep (shared/INTERFACES.md, Time): publish ground_truth, odom and joint_states for t_k,
wait for wheel_torque_cmd stamped t_k, hold it over the period, integrate to t_(k+1), repeat.
Real time: every period of the wall clock, integrate with the latest command and publish.
"""

from __future__ import annotations

import sys
from typing import Any

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from .. import protocol as proto
from .. import wire
from .base import EXIT_BAD_INPUT, FormationNode, run_node


class PlantNode(FormationNode):
    """One robot's plant: the core's RobotUnit behind three publishers and one subscription."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("plant_node", **node_options)
        self.robot = self.robot_name()
        self.unit = self.settings.robot_unit(self.robot)
        self.clock = proto.StepClock.from_periods(
            self.settings.scenario.control_period, self.settings.scenario.marker_period
        )
        self.period = self.settings.scenario.control_period
        self.steps = self.settings.scenario.steps
        qos = proto.offered_qos("")
        self.pubs = {
            proto.GROUND_TRUTH: self.create_publisher(Odometry, proto.GROUND_TRUTH, qos),
            proto.ODOM: self.create_publisher(Odometry, proto.ODOM, qos),
            proto.JOINT_STATES: self.create_publisher(JointState, proto.JOINT_STATES, qos),
        }
        self.create_subscription(JointState, proto.TORQUE_CMD, self.on_command, qos, raw=True)
        self.gate_on(self.pubs[proto.GROUND_TRUTH], consumers=1)  # the planner
        self.gate_on(self.pubs[proto.ODOM], consumers=1)  # the controller
        self.gate_on(self.pubs[proto.JOINT_STATES], consumers=1)  # the controller
        self.k = 0
        self.latest_command = (0.0, 0.0)
        if self.lockstep:
            self.when_open(self.publish_state)
        else:
            self.create_timer(self.period, self.realtime_tick)

    def publish_state(self) -> None:
        stamp = self.clock.stamp(self.k)
        for name, msg in proto.plant_messages(stamp, self.robot, self.unit.sample()):
            self.pubs[name].publish(msg)
        self.waiting(
            lambda: (
                f"{self.get_namespace()}/{proto.TORQUE_CMD} stamped "
                f"{self.clock.stamp(self.k) * 1e-9:.3f} s"
            )
        )

    # -- lockstep ---------------------------------------------------------------------------
    def on_command(self, data: bytes) -> None:
        try:
            stamp, tau = wire.decode_torque_command(data)
        except ValueError as exc:
            self.get_logger().error(f"ignored {proto.TORQUE_CMD}: {exc}")
            return
        if not self.lockstep:
            self.latest_command = tau
            return
        expected = self.clock.stamp(self.k)
        if stamp != expected:
            self.get_logger().warning(
                f"ignored {proto.TORQUE_CMD} stamped {stamp * 1e-9:.3f} s, "
                f"expected {expected * 1e-9:.3f} s"
            )
            return
        if self.k >= self.steps:
            self.waiting(None)
            self.finish(list(self.pubs.values()))
            return
        self.unit.apply(tau[0], tau[1], self.k * self.period, self.period)
        self.k += 1
        self.publish_state()

    # -- real time --------------------------------------------------------------------------
    def realtime_tick(self) -> None:
        if self.k > self.steps:
            self.finish(list(self.pubs.values()))
            return
        if self.k > 0:
            self.unit.apply(*self.latest_command, (self.k - 1) * self.period, self.period)
        stamp = self.get_clock().now().nanoseconds
        for name, msg in proto.plant_messages(stamp, self.robot, self.unit.sample()):
            self.pubs[name].publish(msg)
        self.k += 1


def main(args: list[str] | None = None) -> None:
    """Entry point of ``plant_node``."""
    sys.exit(run_node(PlantNode, args))


__all__ = ["EXIT_BAD_INPUT", "PlantNode", "main"]


if __name__ == "__main__":
    main()
