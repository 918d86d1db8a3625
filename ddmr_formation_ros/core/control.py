"""The controller of one robot: kinematic outer loop + computed torque control (shared/MODEL.md 3).

Outer loop ("linear algebra approach"): a control point P at distance l ahead of the axle
midpoint A must move with u = p'_P,d + K (p_P,d - p_P); since p'_P = A(theta) [v, omega] with
det A = l, the wanted body speeds are [v, omega] = A(theta)^-1 u, and the wheel-speed reference
is eta_d = [(v + b omega)/r, (v - b omega)/r]. Its derivative eta_d_dot is analytic: it uses the
slot's acceleration and the heading's second derivative from the reference, and the robot's
measured velocity.

Inner loop, computed torque on the wheel angles q with the virtual-structure spring-damper:

    tau = Mbar (eta_d_dot + K_d (eta_d - eta) + K_p (q_d - q)) + Vbar eta + tau_f
    tau_f = S^T (k_S (p_P,d - p_P) + k_D (p'_P,d - p'_P)),   S = A(theta) W,  p'_P = S eta

q_d integrates eta_d (second order over each period). The controller never sees the friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError, check_number
from .robot import RobotParams
from .types import Pose2D, SlotReference, WheelState


@dataclass(frozen=True, slots=True)
class ControllerGains:
    """Gains of one robot's controller.

    Attributes:
        control_point: l, distance of P ahead of A (m), > 0.
        outer_gain: K = diag(kx, ky) of the outer loop (1/s), > 0.
        kp: K_p on wheel angles (1/s^2), >= 0.
        kd: K_d on wheel speeds (1/s), >= 0.
        spring: k_S of the virtual-structure spring on P (N/m), >= 0.
        damper: k_D of the virtual-structure damper on P (N s/m), >= 0.
    """

    control_point: float = 0.05
    outer_gain: tuple[float, float] = (10.0, 10.0)
    kp: float = 900.0
    kd: float = 60.0
    spring: float = 0.0
    damper: float = 0.0

    def __post_init__(self) -> None:
        check_number("controller.control_point", self.control_point, 0.0, strict=True)
        gain = self.outer_gain
        if not (isinstance(gain, (tuple, list)) and len(gain) == 2):
            raise ParameterError("controller.outer_gain", f"must be two numbers, got {gain!r}")
        for value in gain:
            check_number("controller.outer_gain", value, 0.0, strict=True)
        for name in ("kp", "kd", "spring", "damper"):
            check_number(f"controller.{name}", getattr(self, name), 0.0)


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One step's result: wheel torques (N m) and the wheel-speed reference (rad/s)."""

    tau_r: float
    tau_l: float
    eta_d_r: float
    eta_d_l: float


class CtcController:
    """Outer loop + CTC + virtual-structure torque for one robot, at a fixed period.

    Args:
        params: the model the controller believes in (normally the robot's true parameters).
        gains: controller gains.
        period: control period D (s); the torque is held over it.
    """

    def __init__(self, params: RobotParams, gains: ControllerGains, period: float) -> None:
        self.params = params
        self.gains = gains
        self.period = period
        self._m11, self._m12 = params.mass_entries
        self._vc = params.coriolis_coefficient
        self._qd: tuple[float, float] | None = None

    def reset(self) -> None:
        """Forget the integrated wheel-angle reference (it restarts from the measured angles)."""
        self._qd = None

    def compute(self, ref: SlotReference, pose: Pose2D, wheels: WheelState) -> ControlOutput:
        """Torques for this step from the slot reference and the measured pose and wheels."""
        g = self.gains
        r, b, l = self.params.wheel_radius, self.params.half_axle, g.control_point
        kx, ky = g.outer_gain
        th = pose.yaw
        c, s = math.cos(th), math.sin(th)
        wr, wl = wheels.speed_r, wheels.speed_l
        v = 0.5 * r * (wr + wl)
        om = 0.5 * r * (wr - wl) / b
        # Control point P: actual and desired position and velocity (m, m/s).
        px, py = pose.x + l * c, pose.y + l * s
        vpx, vpy = v * c - l * om * s, v * s + l * om * c
        cd, sd = math.cos(ref.theta), math.sin(ref.theta)
        pdx, pdy = ref.x + l * cd, ref.y + l * sd
        vdx, vdy = ref.vx - l * ref.omega * sd, ref.vy + l * ref.omega * cd
        w2 = ref.omega * ref.omega
        adx = ref.ax - l * (ref.alpha * sd + w2 * cd)
        ady = ref.ay + l * (ref.alpha * cd - w2 * sd)
        ex, ey = pdx - px, pdy - py
        evx, evy = vdx - vpx, vdy - vpy
        # Outer loop: u and its derivative, then [v, omega] = A^-1 u and its derivative.
        ux, uy = vdx + kx * ex, vdy + ky * ey
        dux, duy = adx + kx * evx, ady + ky * evy
        vc = c * ux + s * uy
        oc = (-s * ux + c * uy) / l
        # d/dt (A [v, omega]) = u'  =>  [v', omega'] = A^-1 (u' - dA/dtheta om [v, omega]).
        rx = dux - om * (-s * vc - l * c * oc)
        ry = duy - om * (c * vc - l * s * oc)
        dvc = c * rx + s * ry
        doc = (-s * rx + c * ry) / l
        edr, edl = (vc + b * oc) / r, (vc - b * oc) / r
        aedr, aedl = (dvc + b * doc) / r, (dvc - b * doc) / r
        # Integrated wheel-angle reference.
        if self._qd is None:
            self._qd = (wheels.angle_r, wheels.angle_l)
        qdr, qdl = self._qd
        ar = aedr + g.kd * (edr - wr) + g.kp * (qdr - wheels.angle_r)
        al = aedl + g.kd * (edl - wl) + g.kp * (qdl - wheels.angle_l)
        k = self._vc * om
        tau_r = self._m11 * ar + self._m12 * al + k * wl
        tau_l = self._m12 * ar + self._m11 * al - k * wr
        # Virtual-structure spring-damper on P, mapped by S^T = W^T A^T.
        if g.spring or g.damper:
            fx, fy = g.spring * ex + g.damper * evx, g.spring * ey + g.damper * evy
            fv = c * fx + s * fy
            fo = l * (-s * fx + c * fy)
            tau_r += 0.5 * r * fv + 0.5 * r / b * fo
            tau_l += 0.5 * r * fv - 0.5 * r / b * fo
        h = self.period
        self._qd = (qdr + h * edr + 0.5 * h * h * aedr, qdl + h * edl + 0.5 * h * h * aedl)
        return ControlOutput(tau_r, tau_l, edr, edl)
