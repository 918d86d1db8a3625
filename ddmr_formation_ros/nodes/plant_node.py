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

from .. import messages
from .. import protocol as proto
from .base import EXIT_BAD_INPUT, EXIT_DIVERGED, FormationNode, run_node
from .lockstep import LockstepInput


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
        self.gate.add(self.pubs[proto.GROUND_TRUTH], consumers=1)  # the planner
        odom_consumers = proto.odom_consumers(  # the controller (and SBC followers' ones)
            self.settings.controller_mode, self.settings.robots, self.robot
        )
        self.gate.add(self.pubs[proto.ODOM], consumers=odom_consumers)
        self.gate.add(self.pubs[proto.JOINT_STATES], consumers=1)  # the controller
        command_topic = self.topic(proto.TORQUE_CMD)
        if self.lockstep:
            self.command = LockstepInput(self, command_topic, messages.decode_torque_command,
                                         self.apply_command)
            receive = self.command.receive
        else:
            self.command_topic = command_topic
            receive = self.hold_command
        self.create_subscription(JointState, proto.TORQUE_CMD, receive, inputs, raw=True)
        self.latest_command = (0.0, 0.0)
        self.t = 0.0  # the plant's own sim time (s)
        self.last_tick: float | None = None
        self.command_time = -math.inf
        if self.lockstep:
            self.gate.when_open(self.publish_state)
        else:
            # With a recorder taking part (graph.record, as launch sets it) real time starts
            # ticking once the planner, the controller and the recorder are matched, so the
            # bag holds the run from its first tick; a plant run alone starts at once.
            if self.settings.graph.record:
                self.gate.when_open(self.start_realtime)
            else:
                self.start_realtime()

    def start_realtime(self) -> None:
        """Tick every control period of the wall clock from now on."""
        self.create_timer(self.period, self.realtime_tick)

    def messages(self, stamp: int) -> list[tuple[str, bytes]]:
        """Rule 1: this robot's serialized ground_truth, odom and joint_states at ``stamp``."""
        return proto.plant_messages(stamp, self.robot, self.unit.sample(), self.covariance)

    # -- lockstep ---------------------------------------------------------------------------
    def publish_state(self) -> None:
        """Step k's ground_truth, odom and joint_states; then wait for its command."""
        for name, msg in self.messages(self.clock.stamp(self.k)):
            self.pubs[name].publish(msg)
        self.wait.expect()

    def apply_command(self, stamp: int, tau: tuple[float, float]) -> None:
        """The command of step k (stamped t_k): hold it over the period, integrate to
        t_(k+1) and publish that step (the last step's command ends the run)."""
        if self.k >= self.steps:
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
    def hold_command(self, data: bytes) -> None:
        """The latest good command, applied until graph.input_timeout after it came; one
        that cannot be used (see messages.decode_torque_command) is rejected."""
        try:
            _, self.latest_command = messages.decode_torque_command(data)
        except ValueError as exc:
            self.rejects.reject(self.command_topic, str(exc))
            return
        self.command_time = time.monotonic()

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
