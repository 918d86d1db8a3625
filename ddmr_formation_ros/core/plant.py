"""The plant: one robot's dynamics integrated under a zero-order-hold torque.

``Plant.advance(tau_r, tau_l, t, dt)`` holds the commanded wheel torques over [t, t + dt] and
integrates the dynamics and kinematics of shared/MODEL.md section 1 with fixed-step RK4
substeps. Friction tau_d = c_cu sgn(eta) + c_v eta is handled so that the discontinuity of sgn
at eta = 0 never makes a wheel chatter:

* over one substep the friction "mode" of each wheel is frozen: moving forward, moving
  backward, or stuck (held at rest by static friction);
* a wheel at rest stays stuck while the torque it would need to stay at rest is within
  +-c_cu (the stuck wheel's constraint force is solved with the other wheel's motion);
  otherwise it breaks free in the direction it is pushed;
* a wheel whose speed changes sign during a substep while Coulomb friction acts is stopped
  exactly at rest at the end of that substep (the stop event is resolved to one substep).

A robot at rest with friction and no torque therefore stays exactly at rest, and nothing
is ever NaN for finite input. Without Coulomb friction the model is smooth and plain RK4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError
from .robot import RobotParams, body_velocity
from .types import Pose2D, WheelState


@dataclass(frozen=True, slots=True)
class PlantState:
    """Full state: pose of A (m, m, rad), wheel angles (rad), wheel speeds (rad/s)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    angle_r: float = 0.0
    angle_l: float = 0.0
    speed_r: float = 0.0
    speed_l: float = 0.0

    def as_tuple(self) -> tuple[float, ...]:
        """(x, y, theta, angle_r, angle_l, speed_r, speed_l)."""
        return (self.x, self.y, self.theta, self.angle_r, self.angle_l, self.speed_r, self.speed_l)


@dataclass(frozen=True, slots=True)
class Friction:
    """Wheel friction of shared/MODEL.md eq. 15, per wheel.

    Attributes:
        coulomb: c_cu (N m), >= 0.
        viscous: c_v (N m s/rad), >= 0.
    """

    coulomb: float = 0.0
    viscous: float = 0.0

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous"):
            _check_nonnegative(f"disturbance.{name}_friction", getattr(self, name))


@dataclass(frozen=True, slots=True)
class Push:
    """An external torque on the wheels over a time window (a shove), N m, [right, left].

    Active for start <= t < start + duration. ``duration = 0`` disables it.
    """

    start: float = 0.0
    duration: float = 0.0
    torque_r: float = 0.0
    torque_l: float = 0.0

    def __post_init__(self) -> None:
        _check_nonnegative("push.start", self.start)
        _check_nonnegative("push.duration", self.duration)
        for name, value in (("push.torque", self.torque_r), ("push.torque", self.torque_l)):
            if not math.isfinite(value):
                raise ParameterError(name, f"must be finite, got {value!r}")

    def torque(self, t: float) -> tuple[float, float]:
        """Push torque (N m) at time t (s)."""
        if self.duration > 0.0 and self.start <= t < self.start + self.duration:
            return self.torque_r, self.torque_l
        return 0.0, 0.0


def _check_nonnegative(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(name, f"must be finite, got {value!r}")
    if value < 0:
        raise ParameterError(name, f"must be >= 0, got {value!r}")


_FREE, _STUCK = 0, 1


class Plant:
    """One robot's rigid-body dynamics with friction, saturation and push disturbances.

    Args:
        params: the robot's physical parameters.
        state: initial state (default: at rest at the origin, heading east).
        friction: wheel friction (default none).
        max_torque: wheel torque limit (N m); 0 means no limit.
        substep: RK4 substep (s), > 0; a control period is split into ceil(dt/substep) equal
            substeps.
        push: an optional external torque window.
    """

    def __init__(
        self,
        params: RobotParams,
        state: PlantState | None = None,
        friction: Friction | None = None,
        max_torque: float = 0.0,
        substep: float = 1e-3,
        push: Push | None = None,
    ) -> None:
        _check_nonnegative("robot.max_wheel_torque", max_torque)
        _check_nonnegative("scenario.integration_step", substep)
        if substep <= 0:
            raise ParameterError("scenario.integration_step", f"must be > 0, got {substep!r}")
        self.params = params
        self.friction = friction or Friction()
        self.max_torque = float(max_torque)
        self.substep = float(substep)
        self.push = push or Push()
        self._s = list((state or PlantState()).as_tuple())
        self._applied = (0.0, 0.0)
        m11, m12 = params.mass_entries
        det = m11 * m11 - m12 * m12
        self._m11, self._m12 = m11, m12
        self._i11, self._i12 = m11 / det, -m12 / det
        self._vc = params.coriolis_coefficient
        self._r = params.wheel_radius
        self._b = params.half_axle

    # -- public ---------------------------------------------------------------------------
    @property
    def state(self) -> PlantState:
        """The current state."""
        return PlantState(*self._s)

    @property
    def applied_torque(self) -> tuple[float, float]:
        """Motor torques (N m) applied over the last step: the command after saturation."""
        return self._applied

    def ground_truth(self) -> Pose2D:
        """Exact pose of A and body twist."""
        x, y, th, _, _, wr, wl = self._s
        v, om = body_velocity(self.params, wr, wl)
        return Pose2D(x, y, th, v, om)

    def wheels(self) -> WheelState:
        """Exact encoder angles, wheel speeds and the applied motor torques."""
        s = self._s
        return WheelState(s[3], s[4], s[5], s[6], self._applied[0], self._applied[1])

    def saturate(self, tau_r: float, tau_l: float) -> tuple[float, float]:
        """Clip commanded torques to +-max_torque (no limit when max_torque is 0)."""
        lim = self.max_torque
        if lim > 0.0:
            tau_r = min(lim, max(-lim, tau_r))
            tau_l = min(lim, max(-lim, tau_l))
        return tau_r, tau_l

    def advance(self, tau_r: float, tau_l: float, t: float, dt: float) -> None:
        """Hold the commanded torques (N m) over [t, t + dt] (s) and integrate the state."""
        if not (math.isfinite(tau_r) and math.isfinite(tau_l)):
            raise ValueError(f"wheel torque command must be finite, got ({tau_r}, {tau_l})")
        tau_r, tau_l = self.saturate(float(tau_r), float(tau_l))
        self._applied = (tau_r, tau_l)
        n = max(1, math.ceil(dt / self.substep - 1e-9))
        h = dt / n
        for i in range(n):
            pr, pl = self.push.torque(t + i * h)
            self._substep(tau_r + pr, tau_l + pl, h)

    # -- integration ----------------------------------------------------------------------
    def _modes(self, s: list[float], tr: float, tl: float) -> tuple[float, float, int, int]:
        """Friction signs and stuck flags of the two wheels for the next substep."""
        c = self.friction.coulomb
        wr, wl = s[5], s[6]
        sr = 1.0 if wr > 0 else (-1.0 if wr < 0 else 0.0)
        sl = 1.0 if wl > 0 else (-1.0 if wl < 0 else 0.0)
        if c <= 0.0 or (wr != 0.0 and wl != 0.0):
            return sr, sl, _FREE, _FREE
        stuck_r, stuck_l = wr == 0.0, wl == 0.0
        # Generalized forces other than Coulomb friction, R = tau - c_v eta - Vbar eta.
        rr, rl = self._forces(s, tr, tl)
        for _ in range(2):
            # Accelerations of the free wheels with the stuck ones held at zero speed, and the
            # friction each stuck wheel then needs to stay at rest.
            if stuck_r and stuck_l:
                need_r, need_l = rr, rl
            elif stuck_r:
                al = (rl - c * sl) / self._m11
                need_r, need_l = rr - self._m12 * al, 0.0
            elif stuck_l:
                ar = (rr - c * sr) / self._m11
                need_r, need_l = 0.0, rl - self._m12 * ar
            else:
                break
            changed = False
            if stuck_r and abs(need_r) > c:
                stuck_r, sr, changed = False, math.copysign(1.0, need_r), True
            if stuck_l and abs(need_l) > c:
                stuck_l, sl, changed = False, math.copysign(1.0, need_l), True
            if not changed:
                break
        return sr, sl, int(stuck_r), int(stuck_l)

    def _forces(self, s: list[float], tr: float, tl: float) -> tuple[float, float]:
        wr, wl = s[5], s[6]
        om = 0.5 * self._r * (wr - wl) / self._b
        cv = self.friction.viscous
        k = self._vc * om
        return tr - cv * wr - k * wl, tl - cv * wl + k * wr

    def _deriv(
        self, s: list[float], tr: float, tl: float, modes: tuple[float, float, int, int]
    ) -> tuple[float, ...]:
        sr, sl, stuck_r, stuck_l = modes
        th, wr, wl = s[2], s[5], s[6]
        r = self._r
        v = 0.5 * r * (wr + wl)
        om = 0.5 * r * (wr - wl) / self._b
        c = self.friction.coulomb
        cv = self.friction.viscous
        k = self._vc * om
        fr = tr - c * sr - cv * wr - k * wl
        fl = tl - c * sl - cv * wl + k * wr
        if stuck_r or stuck_l:
            ar = 0.0 if stuck_r else fr / self._m11
            al = 0.0 if stuck_l else fl / self._m11
            if stuck_r and stuck_l:
                ar = al = 0.0
        else:
            ar = self._i11 * fr + self._i12 * fl
            al = self._i12 * fr + self._i11 * fl
        return (v * math.cos(th), v * math.sin(th), om, wr, wl, ar, al)

    def _substep(self, tr: float, tl: float, h: float) -> None:
        s = self._s
        modes = self._modes(s, tr, tl)
        k1 = self._deriv(s, tr, tl, modes)
        s2 = [a + 0.5 * h * d for a, d in zip(s, k1)]
        k2 = self._deriv(s2, tr, tl, modes)
        s3 = [a + 0.5 * h * d for a, d in zip(s, k2)]
        k3 = self._deriv(s3, tr, tl, modes)
        s4 = [a + h * d for a, d in zip(s, k3)]
        k4 = self._deriv(s4, tr, tl, modes)
        h6 = h / 6.0
        new = [
            a + h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            for a, d1, d2, d3, d4 in zip(s, k1, k2, k3, k4)
        ]
        if self.friction.coulomb > 0.0:
            sr, sl, stuck_r, stuck_l = modes
            # Stop a wheel whose speed crossed zero under Coulomb friction, and keep a stuck
            # wheel exactly at rest.
            if stuck_r or (sr != 0.0 and new[5] * sr <= 0.0):
                new[5] = 0.0
            if stuck_l or (sl != 0.0 and new[6] * sl <= 0.0):
                new[6] = 0.0
        self._s = new
