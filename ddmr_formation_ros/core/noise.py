"""Seeded measurement noise: what a robot's sensors add to the truth (docs/model.md section 1).

Zero-mean Gaussian, independent at every control step, from one generator per robot seeded by
(seed, robot index), so a run is reproducible and robots are independent. Ground truth is never
noisy. Wheel angles (encoders) are exact; wheel speeds, position and heading are noisy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import check, default
from .robot import RobotParams, body_velocity
from .types import Pose2D, WheelState


@dataclass(frozen=True, slots=True)
class NoiseSettings:
    """Standard deviations: position (m, on x and y), heading (rad), wheel speed (rad/s)."""

    position_stddev: float = default("noise.position_stddev")
    heading_stddev: float = default("noise.heading_stddev")
    wheel_speed_stddev: float = default("noise.wheel_speed_stddev")
    seed: int = default("noise.seed")

    def __post_init__(self) -> None:
        for name in ("position_stddev", "heading_stddev", "wheel_speed_stddev", "seed"):
            check(f"noise.{name}", getattr(self, name))

    @property
    def enabled(self) -> bool:
        """True when any standard deviation is positive."""
        return self.position_stddev > 0 or self.heading_stddev > 0 or self.wheel_speed_stddev > 0


class MeasurementNoise:
    """Turns one robot's true pose and wheel state into what it measures.

    Args:
        settings: the standard deviations and the base seed.
        robot_index: 0 for robot1, 1 for robot2, ...: selects the robot's own stream.
        params: robot parameters (to recompute the measured body twist from noisy wheels).
    """

    def __init__(self, settings: NoiseSettings, robot_index: int, params: RobotParams) -> None:
        self.settings = settings
        self.params = params
        self._rng = np.random.default_rng([settings.seed, robot_index])

    def measure(self, pose: Pose2D, wheels: WheelState) -> tuple[Pose2D, WheelState]:
        """Noisy odometry pose/twist and joint state. Draws 5 normals per call when enabled."""
        st = self.settings
        if not st.enabled:
            return pose, wheels
        n = self._rng.standard_normal(5).tolist()
        wr = wheels.speed_r + st.wheel_speed_stddev * n[3]
        wl = wheels.speed_l + st.wheel_speed_stddev * n[4]
        v, om = body_velocity(self.params, wr, wl)
        yaw = pose.yaw + st.heading_stddev * n[2]
        noisy_pose = Pose2D(
            pose.x + st.position_stddev * n[0], pose.y + st.position_stddev * n[1], yaw, v, om
        )
        noisy_wheels = WheelState(
            wheels.angle_r, wheels.angle_l, wr, wl, wheels.effort_r, wheels.effort_l
        )
        return noisy_pose, noisy_wheels
