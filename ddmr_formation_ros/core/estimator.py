"""The controller's pose estimate: an extended Kalman filter fusing encoders and odometry.

A robot measures its wheel angles exactly (encoders) and its pose with white noise (position
sigma_p on x and y, heading sigma_theta: ``noise.*``). Controlling on the raw pose feeds that
noise through the outer loop's short control point (about K sigma_p / l of commanded turn
rate) into the torques every period. The filter below controls on an estimate instead:

Prediction (dead reckoning from the encoder increments over the last period, the unicycle
with the midpoint heading):

    ds = r (dphi_r + dphi_l) / 2,   dtheta = r (dphi_r - dphi_l) / (2 b)
    theta_m = theta + dtheta / 2
    x += ds cos theta_m,   y += ds sin theta_m,   theta += dtheta
    P = F P F^T + Q,   F = d(x, y, theta)+ / d(x, y, theta),   Q = diag(q_p^2, q_p^2, q_theta^2)

Update with the measured pose z = (x, y, theta) (H = I, the heading innovation wrapped):

    S = P + R,   K = P S^-1,   x += K (z - x),   P = P - K P,   R = diag(s_p^2, s_p^2, s_th^2)

Why a Kalman filter and not a fixed complementary filter: the gain it converges to is the
complementary filter's (about q / sigma per step for each axis), but from the first sample it
averages the measurements optimally (gain 1/k at first), so the start costs no bias, and its
innovation covariance S says what the measurements should look like, which a test checks
against the noise the plant draws. Encoder *angles*, not the published wheel speeds, drive
the prediction: they are exact, the speeds are noisy. Q is the dead reckoning's error per
period (wheel slip, radius and axle errors on a real robot; here only the midpoint rule's
O(h^3) error), a tuning parameter (``estimator.*``).

With every noise sigma zero the filter is off: the estimate is the measurement itself, bit for
bit. Pure-Python floats: the update runs in every controller step of ``simulate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..params import check, default
from .robot import RobotParams
from .types import Pose2D, WheelState, wrap_angle


@dataclass(frozen=True, slots=True)
class EstimatorSettings:
    """Noise the filter assumes: its measurement (R) and its dead reckoning (Q) per step.

    Attributes:
        position_stddev: sigma of the measured x and y (m), >= 0.
        heading_stddev: sigma of the measured heading (rad), >= 0.
        position_process_stddev: q_p, dead-reckoning position error per control period (m), > 0.
        heading_process_stddev: q_theta, dead-reckoning heading error per period (rad), > 0.
    """

    position_stddev: float = default("noise.position_stddev")
    heading_stddev: float = default("noise.heading_stddev")
    position_process_stddev: float = default("estimator.position_process_stddev")
    heading_process_stddev: float = default("estimator.heading_process_stddev")

    def __post_init__(self) -> None:
        check("noise.position_stddev", self.position_stddev)
        check("noise.heading_stddev", self.heading_stddev)
        check("estimator.position_process_stddev", self.position_process_stddev)
        check("estimator.heading_process_stddev", self.heading_process_stddev)

    @property
    def enabled(self) -> bool:
        """True when the measured pose is noisy (then the filter runs)."""
        return self.position_stddev > 0.0 or self.heading_stddev > 0.0


class PoseEstimator:
    """An EKF on one robot's pose (x, y, theta of the axle midpoint A).

    Args:
        params: the robot's wheel radius r and half axle b (m).
        settings: the noise it assumes.

    After each :meth:`update`, ``innovation`` is z - x_predicted (m, m, rad) and ``nis`` its
    normalized square nu^T S^-1 nu (chi-square with 3 degrees of freedom when the assumed
    noise is the true one); both None before the first prediction.
    """

    def __init__(self, params: RobotParams, settings: EstimatorSettings) -> None:
        self.r = params.wheel_radius
        self.b = params.half_axle
        self.retune(settings)
        self.reset()

    def retune(self, settings: EstimatorSettings) -> None:
        """Assume new noise from the next update on; the estimate and its covariance carry
        on."""
        self.settings = s = settings
        self._r = (s.position_stddev ** 2, s.position_stddev ** 2, s.heading_stddev ** 2)
        self._q = (s.position_process_stddev ** 2, s.position_process_stddev ** 2,
                   s.heading_process_stddev ** 2)

    def reset(self) -> None:
        """Forget the estimate: the next update starts again from its measurement."""
        self._x: tuple[float, float, float] | None = None
        self._p = (0.0,) * 6  # p00 p01 p02 p11 p12 p22 of the symmetric covariance
        self._angles = (0.0, 0.0)
        self.innovation: tuple[float, float, float] | None = None
        self.nis: float | None = None

    @property
    def estimate(self) -> tuple[float, float, float] | None:
        """The current estimate (x m, y m, theta rad), None before the first update."""
        return self._x

    @property
    def covariance(self) -> tuple[float, ...]:
        """The estimate's covariance as (p00, p01, p02, p11, p12, p22) (m^2, m^2, m rad, ...)."""
        return self._p

    def update(self, pose: Pose2D, wheels: WheelState) -> Pose2D:
        """The estimated pose for this step's measured ``pose`` and encoder ``wheels``.

        The twist (v, omega) is passed through from ``pose``; with the filter off (no noise)
        the result is ``pose`` itself.
        """
        if not self.settings.enabled:
            return pose
        rx, ry, rt = self._r
        ar, al = wheels.angle_r, wheels.angle_l
        if self._x is None:  # the first measurement, with its own covariance
            self._x = (pose.x, pose.y, pose.yaw)
            self._p = (rx, 0.0, 0.0, ry, 0.0, rt)
            self._angles = (ar, al)
            return pose
        # -- predict from the encoder increments
        x, y, th = self._x
        dr, dl = ar - self._angles[0], al - self._angles[1]
        self._angles = (ar, al)
        ds = 0.5 * self.r * (dr + dl)
        dth = 0.5 * self.r * (dr - dl) / self.b
        thm = th + 0.5 * dth
        c, s = math.cos(thm), math.sin(thm)
        x, y, th = x + ds * c, y + ds * s, th + dth
        a, e = -ds * s, ds * c  # F = I + a e_0 e_2^T + e e_1 e_2^T
        p00, p01, p02, p11, p12, p22 = self._p
        f0 = (p00 + a * p02, p01 + a * p12, p02 + a * p22)
        f1 = (p11 + e * p12, p12 + e * p22)
        qx, qy, qt = self._q
        p00 = f0[0] + a * f0[2] + qx
        p01 = f0[1] + e * f0[2]
        p02 = f0[2]
        p11 = f1[0] + e * f1[1] + qy
        p12 = f1[1]
        p22 = p22 + qt
        # -- update with the measured pose: S = P + R, K = P S^-1, P -= K P
        s00, s01, s02, s11, s12, s22 = p00 + rx, p01, p02, p11 + ry, p12, p22 + rt
        c00 = s11 * s22 - s12 * s12
        c01 = s02 * s12 - s01 * s22
        c02 = s01 * s12 - s02 * s11
        c11 = s00 * s22 - s02 * s02
        c12 = s01 * s02 - s00 * s12
        c22 = s00 * s11 - s01 * s01
        inv = 1.0 / (s00 * c00 + s01 * c01 + s02 * c02)
        m00, m01, m02 = c00 * inv, c01 * inv, c02 * inv
        m11, m12, m22 = c11 * inv, c12 * inv, c22 * inv
        k00 = p00 * m00 + p01 * m01 + p02 * m02
        k01 = p00 * m01 + p01 * m11 + p02 * m12
        k02 = p00 * m02 + p01 * m12 + p02 * m22
        k10 = p01 * m00 + p11 * m01 + p12 * m02
        k11 = p01 * m01 + p11 * m11 + p12 * m12
        k12 = p01 * m02 + p11 * m12 + p12 * m22
        k20 = p02 * m00 + p12 * m01 + p22 * m02
        k21 = p02 * m01 + p12 * m11 + p22 * m12
        k22 = p02 * m02 + p12 * m12 + p22 * m22
        n0, n1, n2 = pose.x - x, pose.y - y, wrap_angle(pose.yaw - th)
        self.innovation = (n0, n1, n2)
        self.nis = (n0 * (m00 * n0 + m01 * n1 + m02 * n2) + n1 * (m01 * n0 + m11 * n1 + m12 * n2)
                    + n2 * (m02 * n0 + m12 * n1 + m22 * n2))
        x += k00 * n0 + k01 * n1 + k02 * n2
        y += k10 * n0 + k11 * n1 + k12 * n2
        th = wrap_angle(th + k20 * n0 + k21 * n1 + k22 * n2)
        self._p = (
            p00 - (k00 * p00 + k01 * p01 + k02 * p02),
            p01 - (k00 * p01 + k01 * p11 + k02 * p12),
            p02 - (k00 * p02 + k01 * p12 + k02 * p22),
            p11 - (k10 * p01 + k11 * p11 + k12 * p12),
            p12 - (k10 * p02 + k11 * p12 + k12 * p22),
            p22 - (k20 * p02 + k21 * p12 + k22 * p22),
        )
        self._x = (x, y, th)
        return Pose2D(x, y, th, pose.v, pose.omega)
