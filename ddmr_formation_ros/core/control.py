"""One robot's controller: kinematic outer loop + computed torque (docs/model.md section 3).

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

Leader-follower mode (``controller.mode: leader_follower``, the paper's separation-bearing foil,
docs/model.md section 3): a follower's LeaderFollowerController computes its slot from the leader's
measured odometry (:func:`sbc_slot`) and tracks it with the same CtcController.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..params import check, default
from .errors import ParameterError, check_number
from .estimator import EstimatorSettings, PoseEstimator
from .robot import RobotParams
from .types import Pose2D, SlotReference, WheelState, wrap_angle


@dataclass(frozen=True, slots=True)
class ControllerGains:
    """Gains of one robot's controller.

    The defaults are the lockstep set, tuned for the 0.01 s control period with no delay
    (docs/tuning.md): K = 30, kp = 2500, kd = 120. One wheel mode of the sampled
    loop (inner and outer together) then has the poles z = 0.764 +- 0.026j and -0.333
    (spectral radius 0.765); the team stays stable with the controller's mass and inertia off
    by -20 % to +25 %. They have no margin for delay: with every command one period late the
    radius is 1.40. Real-time mode, where a command may act up to a period late, therefore
    uses its own delay-tolerant set (``controller.realtime.*``: K = 20, kp = 900, kd = 30),
    stable with a sustained one-period delay and +-20 % model error, as are its neighbours
    in the tuning grid. No set does both: every delay-tolerant set of the grid leaves the
    undisturbed start from rest at 9e-9 m^2 or more, 20x the lockstep target (``tuning``).

    Attributes:
        control_point: l, distance of P ahead of A (m), > 0.
        outer_gain: K = diag(kx, ky) of the outer loop (1/s), > 0.
        kp: K_p on wheel angles (1/s^2), >= 0.
        kd: K_d on wheel speeds (1/s), >= 0.
        spring: k_S of the virtual-structure spring on P (N/m), >= 0.
        damper: k_D of the virtual-structure damper on P (N s/m), >= 0.
    """

    control_point: float = default("controller.control_point")
    outer_gain: tuple[float, float] = default("controller.outer_gain")
    kp: float = default("controller.kp")
    kd: float = default("controller.kd")
    spring: float = default("controller.spring")
    damper: float = default("controller.damper")

    def __post_init__(self) -> None:
        gain = self.outer_gain
        if not (isinstance(gain, (tuple, list)) and len(gain) == 2):
            raise ParameterError("controller.outer_gain", f"must be two numbers, got {gain!r}")
        for value in gain:  # each > 0: a bound the schema gives scalars only
            check_number("controller.outer_gain", value, 0.0, strict=True)
        for name in ("control_point", "kp", "kd", "spring", "damper"):
            check(f"controller.{name}", getattr(self, name))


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
        max_torque: the motors' limit per wheel (N m); 0 for none.
        estimator: the pose estimate it controls on (None: the measured pose as it is).
    """

    def __init__(
        self, params: RobotParams, gains: ControllerGains, period: float, max_torque: float = 0.0,
        estimator: PoseEstimator | None = None,
    ) -> None:
        check("robot.max_wheel_torque", max_torque)
        self.params = params
        self.gains = gains
        self.period = period
        self.max_torque = max_torque
        self._m11, self._m12 = params.mass_entries
        self._vc = params.coriolis_coefficient
        self.estimator = estimator
        self._qd: tuple[float, float] | None = None

    def retune(self, gains: ControllerGains, estimator: EstimatorSettings | None) -> None:
        """Use new gains (and the estimator's new noise settings) from the next step on.

        The state is kept: the integrated wheel-angle reference and the pose estimate carry
        on, so a change of gain changes the torque law, not where the robot is meant to be.
        """
        self.gains = gains
        if self.estimator is not None and estimator is not None:
            self.estimator.retune(estimator)

    def reset(self) -> None:
        """Forget the integrated wheel-angle reference (it restarts from the measured angles)
        and the pose estimate (it restarts from the next measurement)."""
        self._qd = None
        if self.estimator is not None:
            self.estimator.reset()

    def compute(self, ref: SlotReference, pose: Pose2D, wheels: WheelState) -> ControlOutput:
        """Torques for this step from the slot reference and the measured pose and wheels
        (the pose goes through the estimator first, when there is one)."""
        if self.estimator is not None:
            pose = self.estimator.update(pose, wheels)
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
        lim = self.max_torque
        if lim > 0.0 and (abs(tau_r) > lim or abs(tau_l) > lim):
            # Saturated: command the limit and stop integrating the reference ahead of the
            # wheels (anti-windup by conditional integration: q_d moves with the measured
            # wheels, so the wheel-angle error does not grow while the motors cannot act).
            tau_r, tau_l = max(-lim, min(lim, tau_r)), max(-lim, min(lim, tau_l))
            self._qd = (qdr + h * wr, qdl + h * wl)
        else:
            self._qd = (qdr + h * edr + 0.5 * h * h * aedr, qdl + h * edl + 0.5 * h * h * aedl)
        return ControlOutput(tau_r, tau_l, edr, edl)


# ------------------------------------------------------------------ leader-follower (SBC)
SBC_HEADING_SPEED = 0.01
"""Slot speed (m/s) from which an SBC slot's heading is its direction of motion.

Below it the heading blends (smoothstep in speed / SBC_HEADING_SPEED) into the leader's measured
heading, which it equals at rest: a slot at rest has no direction of motion, and the direction
of a near-zero (or noisy) velocity is meaningless. Above it the blend is exactly 1, so the
steady state is the plain separation-bearing slot."""


def sbc_slot(leader: Pose2D, offset: tuple[float, float]) -> SlotReference:
    """A follower's separation-bearing slot from the leader's measured pose and twist.

    Position: p_d = p_L + Rot(theta_L) o, with o = (ox, oy) the follower's offset from the
    leader in the leader's body frame (m; x forward, y left). In separation-bearing terms,
    l = |o| (m) and psi = atan2(oy, ox) (rad, from the leader's heading, counter-clockwise), so
    p_d = p_L + l (cos(theta_L + psi), sin(theta_L + psi)).

    Motion: the leader's measured twist (v m/s, omega rad/s, from its odometry) is assumed
    constant over the step (its acceleration is not measured), so the leader and the slot move
    as one rigid body turning at omega about the leader's instantaneous centre of rotation:

        p_d'  = v (cos theta_L, sin theta_L) + omega J Rot(theta_L) o,   J = [[0, -1], [1, 0]]
        p_d'' = omega J p_d'    (the slot moves on a circle at constant speed)

    The slot's heading is its direction of motion atan2(p_d') (as for a virtual-structure slot)
    with heading rate omega and heading acceleration 0; below SBC_HEADING_SPEED it blends into
    the leader's heading theta_L (see there).
    """
    th, v, om = leader.yaw, leader.v, leader.omega
    c, s = math.cos(th), math.sin(th)
    ox, oy = offset
    rx, ry = c * ox - s * oy, s * ox + c * oy
    vx, vy = v * c - om * ry, v * s + om * rx
    speed = math.hypot(vx, vy)
    if speed >= SBC_HEADING_SPEED:
        theta = math.atan2(vy, vx)
    elif speed > 0.0:
        u = speed / SBC_HEADING_SPEED
        w = u * u * (3.0 - 2.0 * u)
        gap = math.atan2(vy, vx) - th
        gap = wrap_angle(gap)
        theta = th + w * gap
    else:
        theta = th
    return SlotReference(leader.x + rx, leader.y + ry, theta, vx, vy, om, -om * vy, om * vx, 0.0)


class LeaderFollowerController:
    """A leader-follower (separation-bearing, SBC) follower: CTC tracking a leader-relative slot.

    Each step the follower's slot is computed from the leader's measured odometry by
    :func:`sbc_slot` instead of taken from the virtual structure; then the same outer loop and
    computed torque control as the virtual-structure mode (the wrapped CtcController, same
    gains) track it. The virtual-structure reference the planner still sends is ignored (in the
    graph it only tells which step it is). The leader itself runs a plain CtcController on its
    virtual-structure slot.

    Args:
        inner: the follower's CtcController (its model, gains and period).
        offset: the follower's offset from the leader in the leader's frame (m), the formation
            offsets minus the leader's: o_i - o_leader.
        leader_index: position of the leader in the formation (0: robot1).
    """

    def __init__(
        self, inner: CtcController, offset: tuple[float, float], leader_index: int = 0
    ) -> None:
        ox, oy = offset
        check_number("formation.offsets", ox)
        check_number("formation.offsets", oy)
        self.inner = inner
        self.offset = (float(ox), float(oy))
        self.leader_index = leader_index

    @property
    def separation(self) -> float:
        """l, the desired distance from the leader (m)."""
        return math.hypot(*self.offset)

    @property
    def bearing(self) -> float:
        """psi, the desired bearing from the leader's heading (rad, counter-clockwise)."""
        return math.atan2(self.offset[1], self.offset[0])

    def retune(self, gains: ControllerGains, estimator: EstimatorSettings | None) -> None:
        """New gains from the next step on (see CtcController.retune)."""
        self.inner.retune(gains, estimator)

    def reset(self) -> None:
        """Forget the integrated wheel-angle reference (see CtcController.reset)."""
        self.inner.reset()

    def slot(self, leader: Pose2D) -> SlotReference:
        """This follower's slot for the leader's measured pose and twist."""
        return sbc_slot(leader, self.offset)

    def compute(
        self, ref: SlotReference, pose: Pose2D, wheels: WheelState, leader: Pose2D
    ) -> ControlOutput:
        """Torques for this step: ``ref`` (the virtual-structure slot) is ignored; the slot is
        :meth:`slot` of the leader's measured ``leader`` pose (odometry, as received)."""
        return self.inner.compute(self.slot(leader), pose, wheels)


Controller = CtcController | LeaderFollowerController
"""Either kind of robot controller (what Settings.controller returns)."""
