"""Plain data types shared by the core, the nodes and the bag tools.

Every quantity is SI (metres, seconds, radians, newton-metres) in the world frame unless a
field says otherwise. Times inside the core are float seconds; stamps on the wire and in bags
are integer nanoseconds (``t_k = k * period_ns``) so that no float rounding ever reaches a stamp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WHEEL_JOINTS: tuple[str, str] = ("right_wheel_joint", "left_wheel_joint")
"""Joint names of the two wheels, in the order of every 2-vector [right, left] in the core."""


def wrap_angle(a: float) -> float:
    """An angle (rad) wrapped into [-pi, pi) (the scalar form of core.metrics.wrap_angle)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class SlotReference:
    """What the planner tells robot i at one instant: its slot's desired motion.

    The slot is the desired position of the axle midpoint A. ``theta`` is the slot's own
    direction of motion atan2(vy, vx) (rad); ``omega`` and ``alpha`` its first and second
    time derivatives (rad/s, rad/s^2). Velocities in m/s, accelerations in m/s^2, frame world.
    """

    x: float
    y: float
    theta: float
    vx: float
    vy: float
    omega: float
    ax: float
    ay: float
    alpha: float

    def advanced(self, dt: float) -> SlotReference:
        """The slot ``dt`` seconds later, to second order (constant acceleration).

        Real-time mode uses it to bring the latest reference to the time of the latest
        measurement (dt of a few ms), so the controller does not act on a slot that lags.
        """
        h = 0.5 * dt * dt
        return SlotReference(
            self.x + self.vx * dt + self.ax * h,
            self.y + self.vy * dt + self.ay * h,
            self.theta + self.omega * dt + self.alpha * h,
            self.vx + self.ax * dt,
            self.vy + self.ay * dt,
            self.omega + self.alpha * dt,
            self.ax,
            self.ay,
            self.alpha,
        )


@dataclass(frozen=True, slots=True)
class Pose2D:
    """Pose of the axle midpoint A and body twist: x, y (m), yaw (rad), v (m/s), omega (rad/s)."""

    x: float
    y: float
    yaw: float
    v: float
    omega: float


@dataclass(frozen=True, slots=True)
class WheelState:
    """Wheel encoders: angles (rad), speeds (rad/s) and applied torques (N m), [right, left]."""

    angle_r: float
    angle_l: float
    speed_r: float
    speed_l: float
    effort_r: float
    effort_l: float
