"""plant_node: integrates one robot's dynamics and publishes what it measures.

Lockstep (docs/interfaces.md, Time): publish ground_truth, odom and joint_states for t_k,
wait for wheel_torque_cmd stamped t_k, hold it over the period, integrate to t_(k+1), repeat.
Real time: every period of the wall clock, integrate with the latest command and publish.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from .. import protocol as proto
from .. import wire
from .base import EXIT_BAD_INPUT, EXIT_DIVERGED, FormationNode, run_node


class PlantNode(FormationNode):
    """One robot's plant: the core's RobotUnit behind three publishers and one subscription."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("plant_node", **node_options)
        self.robot = self.robot_name()
        self.unit = self.settings.robot_unit(self.robot)
        self.period = self.settings.scenario.control_period
        self.covariance = proto.odom_covariance(self.settings.noise, self.settings.robot)
        qos = proto.offered_qos("")
        inputs = proto.input_qos(not self.lockstep)
        self.pubs = {
            proto.GROUND_TRUTH: self.create_publisher(Odometry, proto.GROUND_TRUTH, qos),
            proto.ODOM: self.create_publisher(Odometry, proto.ODOM, qos),
            proto.JOINT_STATES: self.create_publisher(JointState, proto.JOINT_STATES, qos),
        }
        self.create_subscription(JointState, proto.TORQUE_CMD, self.on_command, inputs, raw=True)
        self.command_topic = self.topic(proto.TORQUE_CMD)
        self.gate_on(self.pubs[proto.GROUND_TRUTH], consumers=1)  # the planner
        odom_consumers = proto.odom_consumers(  # the controller (and SBC followers' ones)
            self.settings.controller_mode, self.settings.robots, self.robot
        )
        self.gate_on(self.pubs[proto.ODOM], consumers=odom_consumers)
        self.gate_on(self.pubs[proto.JOINT_STATES], consumers=1)  # the controller
        self.latest_command = (0.0, 0.0)
        self.t = 0.0  # the plant's own sim time (s)
        self.last_tick: float | None = None
        self.command_time = -math.inf
        if self.lockstep:
            self.when_open(self.publish_state)
        else:
            # With a recorder taking part (graph.record, as launch sets it) real time starts
            # ticking once the planner, the controller and the recorder are matched, so the
            # bag holds the run from its first tick; a plant run alone starts at once.
            if self.settings.graph.record:
                self.when_open(self.start_realtime)
            else:
                self.start_realtime()

    def start_realtime(self) -> None:
        """Tick every control period of the wall clock from now on."""
        self.create_timer(self.period, self.realtime_tick)

    def publish_state(self) -> None:
        stamp = self.clock.stamp(self.k)
        for name, msg in self.messages(stamp):
            self.pubs[name].publish(msg)
        self.waiting(
            lambda: (
                f"{self.get_namespace()}/{proto.TORQUE_CMD} stamped "
                f"{self.clock.stamp(self.k) * 1e-9:.3f} s"
            )
        )

    def messages(self, stamp: int) -> list[tuple[str, bytes]]:
        """Rule 1: this robot's serialized ground_truth, odom and joint_states at ``stamp``."""
        return proto.plant_messages(stamp, self.robot, self.unit.sample(), self.covariance)

    # -- lockstep ---------------------------------------------------------------------------
    def on_command(self, data: bytes) -> None:
        """A command that cannot be used (see wire.decode_torque_command) is rejected: lockstep
        waits on for a good one of t_k; real time holds the last good one, then zero torque."""
        try:
            stamp, tau = wire.decode_torque_command(data)
        except ValueError as exc:
            self.rejects.reject(self.command_topic, str(exc))
            return
        if not self.lockstep:
            self.latest_command = tau
            self.command_time = time.monotonic()
            return
        if not self.is_current(self.command_topic, stamp):
            return
        if self.k >= self.steps:
            self.waiting(None)
            self.finish(list(self.pubs.values()))
            return
        self.unit.apply(tau[0], tau[1], self.k * self.period, self.period)
        if not self.check_finite():
            return
        self.k += 1
        self.publish_state()

    def check_finite(self) -> bool:
        """Stop with an error (never publish it) if the state is no longer finite."""
        if all(map(math.isfinite, self.unit.plant.state.as_tuple())):
            return True
        t = self.k * self.period if self.lockstep else self.t
        self.fail(
            EXIT_DIVERGED,
            f"the state of {self.robot} diverged (not finite) at t = {t:.3f} s: "
            "the controller is unstable for these gains and timing",
        )
        return False

    # -- real time --------------------------------------------------------------------------
    def realtime_tick(self) -> None:
        """Integrate over the wall time since the last tick with the latest command, publish.

        The elapsed time is measured, not assumed, so the plant's time follows the wall clock
        even when a tick comes late; stamps are the ROS clock (system time). The plant runs
        until it is stopped (SIGINT), as a real-time ROS node does.
        """
        if not self.context.ok():  # being stopped: rclpy's SIGINT handler shut it down
            return
        now = time.monotonic()
        if self.last_tick is not None:
            # Like a motor driver's watchdog, a command is held for graph.input_timeout at
            # most; after that the wheels get zero torque.
            valid_until = self.command_time + self.settings.graph.input_timeout
            held = min(now, max(self.last_tick, valid_until)) - self.last_tick
            if held > 0:
                self.unit.apply(*self.latest_command, self.t, held)
            if now - self.last_tick - held > 0:
                self.unit.apply(0.0, 0.0, self.t + held, now - self.last_tick - held)
            self.t += now - self.last_tick
            if not self.check_finite():
                return
        self.last_tick = now
        stamp = self.get_clock().now().nanoseconds
        for name, msg in self.messages(stamp):
            if not self.publish(self.pubs[name], msg):
                return  # being stopped


def main(args: list[str] | None = None) -> None:
    """Entry point of ``plant_node``."""
    sys.exit(run_node(PlantNode, args))


__all__ = ["EXIT_BAD_INPUT", "PlantNode", "main"]


if __name__ == "__main__":
    main()
