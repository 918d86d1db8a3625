"""The plant: one robot's dynamics integrated under a zero-order-hold torque.

``Plant.advance(tau_r, tau_l, t, dt)`` holds the commanded wheel torques (N m) over [t, t + dt]
(s) and integrates the dynamics and kinematics of docs/model.md section 1 with fixed-step
classical RK4 substeps (ceil(dt / substep) equal ones). Friction tau_d = c_cu sgn(eta) + c_v eta
(N m) is handled so that the discontinuity of sgn at eta = 0 never makes a wheel chatter and
never adds kinetic energy:

* Modes. Over an RK4 step the friction "mode" of each wheel is frozen: sliding forward (friction
  sign +1), sliding backward (-1), or stuck (held at rest by static friction; its acceleration
  is 0 and its constraint torque absorbs the coupling Mbar_12, so the other wheel accelerates
  with Mbar_11 alone). A moving wheel slides in the direction it moves.
* At rest. The modes of the wheels at rest are chosen at the start of each step by solving the
  two-wheel complementarity problem exactly: with F = tau - c_v eta - Vbar eta, a wheel is stuck
  if the torque that holds it (given the other wheel's motion) is within +-c_cu, and slides with
  sign s only if its acceleration from the coupled Mbar a = F - c_cu s has that sign. When both
  wheels are at rest the combinations are tried in turn (both stuck; one sliding, the one most
  over the threshold first, the other stuck; both sliding, four sign pairs); since Mbar is
  positive definite exactly one is consistent. A wheel needing less than c_cu stays exactly at
  rest, so a robot at rest with no torque (or torques within +-c_cu) stays exactly at rest.
* Stop events. If a moving wheel's speed reaches zero within a substep, the substep is split at
  the event: the crossing time is found on the RK4 step by regula falsi (Illinois), the state is
  integrated to it, the wheel is brought exactly to rest by a friction impulse on that wheel
  alone (the other wheel's speed changes by Mbar_12 / Mbar_11 times the tiny residual speed;
  this never adds kinetic energy), the modes are re-solved at rest (stuck, or breaking free the
  other way) and the rest of the substep is integrated with them. So friction never acts past
  the stop and a stopping wheel never runs backwards.
* Cost. Without Coulomb friction, or while both wheels keep their signs, a substep is one plain
  RK4 step plus two sign comparisons; event handling runs only in the substep where a wheel
  stops (about 4 derivative evaluations per regula-falsi iteration, a few iterations).

Nothing is ever NaN for finite input. The only approximation beyond RK4 is that a mode is frozen
over a step: a wheel that breaks free from rest and would reverse within the same substep is
stopped at its end (also by the energy-safe impulse).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..params import check, default
from .robot import RobotParams, body_velocity
from .types import Pose2D, WheelState

RK4_STABLE = 2.5
"""A substep h stays below RK4_STABLE / rate of the fastest viscous decay: classical RK4 is
stable on the negative real axis down to h rate = 2.785, so this keeps a margin."""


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
    """Wheel friction of docs/model.md eq. 15, per wheel.

    Attributes:
        coulomb: c_cu (N m), >= 0.
        viscous: c_v (N m s/rad), >= 0.
    """

    coulomb: float = default("disturbance.coulomb_friction")
    viscous: float = default("disturbance.viscous_friction")

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous"):
            check(f"disturbance.{name}_friction", getattr(self, name))


@dataclass(frozen=True, slots=True)
class Push:
    """An external torque on the wheels over a time window (a shove), N m, [right, left].

    Active for start <= t < start + duration. ``duration = 0`` disables it.
    """

    start: float = default("push.start")
    duration: float = default("push.duration")
    torque_r: float = default("push.torque")[0]
    torque_l: float = default("push.torque")[1]

    def __post_init__(self) -> None:
        check("push.start", self.start)
        check("push.duration", self.duration)
        check("push.torque", [self.torque_r, self.torque_l])

    def torque(self, t: float) -> tuple[float, float]:
        """Push torque (N m) at time t (s)."""
        if self.duration > 0.0 and self.start <= t < self.start + self.duration:
            return self.torque_r, self.torque_l
        return 0.0, 0.0


_FREE, _STUCK = 0, 1
_STATE = range(7)  # indices of (x, y, theta, angle_r, angle_l, speed_r, speed_l)


def _sign(x: float) -> float:
    """+1.0 for x > 0, else -1.0 (a friction sign; callers decide what x == 0 means)."""
    return 1.0 if x > 0 else -1.0


class Plant:
    """One robot's rigid-body dynamics with friction, saturation and push disturbances.

    Args:
        params: the robot's physical parameters.
        state: initial state (default: at rest at the origin, heading east).
        friction: wheel friction (default none).
        max_torque: wheel torque limit (N m); 0 means no limit.
        substep: RK4 substep (s), > 0; a control period is split into ceil(dt/substep) equal
            substeps, or more when viscous friction is stiff for RK4 (light wheels, strong
            friction: see :data:`RK4_STABLE`); never for the paper's robot (its bound is 42 ms).
        push: an optional external torque window.
    """

    def __init__(
        self,
        params: RobotParams,
        state: PlantState | None = None,
        friction: Friction | None = None,
        max_torque: float = default("robot.max_wheel_torque"),
        substep: float = default("scenario.integration_step"),
        push: Push | None = None,
    ) -> None:
        check("robot.max_wheel_torque", max_torque)
        check("scenario.integration_step", substep)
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
        # Viscous friction decays the wheel speeds at rates up to c_v / (Mbar_11 - |Mbar_12|)
        # (1/s, the largest eigenvalue of Mbar^-1 c_v): RK4 diverges past RK4_STABLE of it.
        cv = self.friction.viscous
        self._h_max = RK4_STABLE * (m11 - abs(m12)) / cv if cv > 0.0 else math.inf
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
        n = max(1, math.ceil(dt / min(self.substep, self._h_max) - 1e-9))
        h = dt / n
        push = self.push
        pushing = push.duration > 0.0  # else push.torque is (0.0, 0.0) throughout
        tr, tl = tau_r + 0.0, tau_l + 0.0
        s = self._s
        for i in range(n):
            if pushing:
                pr, pl = push.torque(t + i * h)
                tr, tl = tau_r + pr, tau_l + pl
            s = self._substep(s, tr, tl, h)
        self._s = s

    # -- integration ----------------------------------------------------------------------
    def _modes(self, s: list[float], tr: float, tl: float) -> tuple[float, float, int, int]:
        """Friction signs (-1, 0, +1) and stuck flags of the two wheels for the next segment.

        A moving wheel keeps the sign of its speed. The wheels at rest are a tiny
        complementarity problem: each is either stuck (zero acceleration, and the friction
        torque that holds it is within +-c_cu) or slides with friction sign s_i and an
        acceleration of that same sign, a_i s_i > 0, where the accelerations solve the coupled
        Mbar a = F - c_cu s with the stuck wheels held. Mbar is positive definite, so exactly
        one combination is consistent; it is found by enumeration, the stuck ones first.
        """
        c = self.friction.coulomb
        wr, wl = s[5], s[6]
        sr = 1.0 if wr > 0 else (-1.0 if wr < 0 else 0.0)
        sl = 1.0 if wl > 0 else (-1.0 if wl < 0 else 0.0)
        if c <= 0.0 or (wr != 0.0 and wl != 0.0):
            return sr, sl, _FREE, _FREE
        m11, m12 = self._m11, self._m12
        # Generalized forces other than Coulomb friction, F = tau - c_v eta - Vbar eta (N m).
        fr, fl = self._forces(s, tr, tl)
        if wl != 0.0:  # only the right wheel at rest: hold it, the left one accelerates
            need = fr - m12 * (fl - c * sl) / m11
            return (0.0, sl, _STUCK, _FREE) if abs(need) <= c else (_sign(need), sl, _FREE, _FREE)
        if wr != 0.0:  # only the left wheel at rest
            need = fl - m12 * (fr - c * sr) / m11
            return (sr, 0.0, _FREE, _STUCK) if abs(need) <= c else (sr, _sign(need), _FREE, _FREE)
        # Both at rest: both held, then one sliding (the one most over the threshold first)
        # with the other held, then both sliding.
        if abs(fr) <= c and abs(fl) <= c:
            return 0.0, 0.0, _STUCK, _STUCK
        right_first = abs(fr) >= abs(fl)
        for right in (right_first, not right_first):
            f_slide, f_held = (fr, fl) if right else (fl, fr)
            if abs(f_slide) <= c:
                continue
            sign = _sign(f_slide)
            if abs(f_held - m12 * (f_slide - c * sign) / m11) <= c:
                return (sign, 0.0, _FREE, _STUCK) if right else (0.0, sign, _STUCK, _FREE)
        pr, pl = _sign(fr), _sign(fl)  # the likely signs first: each wheel's own push
        for sr, sl in ((pr, pl), (pr, -pl), (-pr, pl), (-pr, -pl)):
            gr, gl = fr - c * sr, fl - c * sl
            ar = self._i11 * gr + self._i12 * gl
            al = self._i12 * gr + self._i11 * gl
            if ar * sr > 0.0 and al * sl > 0.0:
                return sr, sl, _FREE, _FREE
        return 0.0, 0.0, _STUCK, _STUCK  # unreachable in exact arithmetic; holding is safe

    def _forces(self, s: list[float], tr: float, tl: float) -> tuple[float, float]:
        """Wheel forces other than Coulomb friction, tau - c_v eta - Vbar eta (N m)."""
        wr, wl = s[5], s[6]
        om = 0.5 * self._r * (wr - wl) / self._b
        cv = self.friction.viscous
        k = self._vc * om
        return tr - cv * wr - k * wl, tl - cv * wl + k * wr

    def _deriv(
        self, s: list[float], tr: float, tl: float, modes: tuple[float, float, int, int]
    ) -> tuple[float, ...]:
        """State derivative under frozen friction modes (SI units of the state per second)."""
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
            # A held wheel's constraint torque absorbs the coupling: the other sees Mbar_11.
            ar = 0.0 if stuck_r else fr / self._m11
            al = 0.0 if stuck_l else fl / self._m11
        else:
            ar = self._i11 * fr + self._i12 * fl
            al = self._i12 * fr + self._i11 * fl
        return (v * math.cos(th), v * math.sin(th), om, wr, wl, ar, al)

    def _rk4(
        self, s: list[float], tr: float, tl: float, h: float,
        modes: tuple[float, float, int, int],
    ) -> list[float]:
        """One classical RK4 step of length h (s) from s under frozen friction modes.

        Two free wheels (the common case) take the hand-inlined ``_rk4_free``; a held wheel
        takes the plain textbook form over ``_deriv``.
        """
        if not (modes[2] or modes[3]):
            return self._rk4_free(s, tr, tl, h, modes[0], modes[1])
        hh = 0.5 * h
        k1 = self._deriv(s, tr, tl, modes)
        k2 = self._deriv([s[i] + hh * k1[i] for i in _STATE], tr, tl, modes)
        k3 = self._deriv([s[i] + hh * k2[i] for i in _STATE], tr, tl, modes)
        k4 = self._deriv([s[i] + h * k3[i] for i in _STATE], tr, tl, modes)
        h6 = h / 6.0
        return [s[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in _STATE]

    def _rk4_free(
        self, s: list[float], tr: float, tl: float, h: float, sr: float, sl: float
    ) -> list[float]:
        """``_rk4`` with both wheels free (friction signs sr, sl), written out for speed.

        This is the hot loop (4 derivative evaluations per 1 ms substep per robot), so the
        stages are inlined with local variables. ``_deriv`` depends on theta and the wheel
        speeds only, so the stages carry just those three; every other operation is the one
        ``_deriv`` and the textbook combination do, on the same operands in the same order
        (e.g. 0.5 * r * w is (0.5 * r) * w), so the result is bit-identical to the plain form.
        Keep the two in step.
        """
        half_r, b, vc = 0.5 * self._r, self._b, self._vc
        i11, i12 = self._i11, self._i12
        cu, cv = self.friction.coulomb, self.friction.viscous
        gr, gl = tr - cu * sr, tl - cu * sl  # the torques' first terms, the same at all stages
        x, y, th, qr, ql, wr, wl = s
        hh = 0.5 * h
        cos, sin = math.cos, math.sin
        # Stage 1, at s. Each stage: body speeds v, om (m/s, rad/s), wheel forces f (N m),
        # wheel accelerations a (rad/s^2), then the pose rates v cos th, v sin th.
        v = half_r * (wr + wl)
        om1 = half_r * (wr - wl) / b
        k = vc * om1
        fr, fl = gr - cv * wr - k * wl, gl - cv * wl + k * wr
        ar1, al1 = i11 * fr + i12 * fl, i12 * fr + i11 * fl
        dx1, dy1 = v * cos(th), v * sin(th)
        # Stage 2, at s + h/2 k1.
        th2, wr2, wl2 = th + hh * om1, wr + hh * ar1, wl + hh * al1
        v = half_r * (wr2 + wl2)
        om2 = half_r * (wr2 - wl2) / b
        k = vc * om2
        fr, fl = gr - cv * wr2 - k * wl2, gl - cv * wl2 + k * wr2
        ar2, al2 = i11 * fr + i12 * fl, i12 * fr + i11 * fl
        dx2, dy2 = v * cos(th2), v * sin(th2)
        # Stage 3, at s + h/2 k2.
        th3, wr3, wl3 = th + hh * om2, wr + hh * ar2, wl + hh * al2
        v = half_r * (wr3 + wl3)
        om3 = half_r * (wr3 - wl3) / b
        k = vc * om3
        fr, fl = gr - cv * wr3 - k * wl3, gl - cv * wl3 + k * wr3
        ar3, al3 = i11 * fr + i12 * fl, i12 * fr + i11 * fl
        dx3, dy3 = v * cos(th3), v * sin(th3)
        # Stage 4, at s + h k3.
        th4, wr4, wl4 = th + h * om3, wr + h * ar3, wl + h * al3
        v = half_r * (wr4 + wl4)
        om4 = half_r * (wr4 - wl4) / b
        k = vc * om4
        fr, fl = gr - cv * wr4 - k * wl4, gl - cv * wl4 + k * wr4
        ar4, al4 = i11 * fr + i12 * fl, i12 * fr + i11 * fl
        dx4, dy4 = v * cos(th4), v * sin(th4)
        # s + h/6 (k1 + 2 k2 + 2 k3 + k4); the wheel angles' rates are the stage speeds.
        h6 = h / 6.0
        return [
            x + h6 * (dx1 + 2.0 * dx2 + 2.0 * dx3 + dx4),
            y + h6 * (dy1 + 2.0 * dy2 + 2.0 * dy3 + dy4),
            th + h6 * (om1 + 2.0 * om2 + 2.0 * om3 + om4),
            qr + h6 * (wr + 2.0 * wr2 + 2.0 * wr3 + wr4),
            ql + h6 * (wl + 2.0 * wl2 + 2.0 * wl3 + wl4),
            wr + h6 * (ar1 + 2.0 * ar2 + 2.0 * ar3 + ar4),
            wl + h6 * (al1 + 2.0 * al2 + 2.0 * al3 + al4),
        ]

    def _substep(self, s: list[float], tr: float, tl: float, h: float) -> list[float]:
        """The state s advanced by one substep h (s) under the wheel torques tr, tl (N m)."""
        wr, wl = s[5], s[6]
        if self.friction.coulomb <= 0.0 or (wr != 0.0 and wl != 0.0):
            # The common case, inlined for speed: no wheel needs a mode decision, _modes
            # would return the speed signs and two free wheels.
            sr = 1.0 if wr > 0 else (-1.0 if wr < 0 else 0.0)
            sl = 1.0 if wl > 0 else (-1.0 if wl < 0 else 0.0)
            modes = (sr, sl, _FREE, _FREE)
            new = self._rk4_free(s, tr, tl, h, sr, sl)
        else:
            modes = self._modes(s, tr, tl)
            new = self._rk4(s, tr, tl, h, modes)
        if self.friction.coulomb > 0.0:
            sr, sl = modes[0], modes[1]
            # The common case (signs kept) costs these two comparisons and nothing more.
            if (sr != 0.0 and new[5] * sr <= 0.0) or (sl != 0.0 and new[6] * sl <= 0.0):
                new = self._resolve_stops(s, tr, tl, h, modes, new)
        return new

    def _resolve_stops(
        self, s: list[float], tr: float, tl: float, h: float,
        modes: tuple[float, float, int, int], new: list[float],
    ) -> list[float]:
        """Split a substep of h (s) at the stop events of wheels that reach rest within it.

        ``new`` is the RK4 step over the whole substep, in which a moving wheel's speed
        crossed zero. Repeatedly: find the earliest crossing time, integrate to it, stop that
        wheel by a friction impulse (which never adds kinetic energy), re-solve the modes at
        rest and integrate the rest of the substep with them.
        """
        cur, left, end = s, h, new
        for _ in range(4):  # each event stops a moving wheel: two suffice but for round-off
            first = None
            for i, sign in ((5, modes[0]), (6, modes[1])):
                if cur[i] != 0.0 and end[i] * sign <= 0.0:
                    tau, at = self._stop_time(cur, tr, tl, left, modes, i, end)
                    if first is None or tau < first[0]:
                        first = (tau, at, i)
            if first is None:
                break
            tau, at, i = first
            cur = self._stop_wheel(at, i, modes)
            left -= tau
            modes = self._modes(cur, tr, tl)
            if left <= 0.0:
                return cur
            end = self._rk4(cur, tr, tl, left, modes)
        # A wheel that broke free from rest and came back past zero within the same segment
        # (its mode was inconsistent over the segment; rare): stop it at the end.
        bad_r = modes[0] != 0.0 and end[5] * modes[0] <= 0.0
        bad_l = modes[1] != 0.0 and end[6] * modes[1] <= 0.0
        if bad_r and bad_l:
            end[5] = end[6] = 0.0
        elif bad_r or bad_l:
            end = self._stop_wheel(end, 5 if bad_r else 6, modes)
        return end

    def _stop_time(
        self, s: list[float], tr: float, tl: float, h: float,
        modes: tuple[float, float, int, int], i: int, end: list[float],
    ) -> tuple[float, list[float]]:
        """Time tau (s) within (0, h] at which wheel i (state index 5 or 6) reaches rest.

        The RK4 step of length tau from s is a smooth function of tau; its zero in wheel i's
        speed is bracketed by 0 and h and found by the Illinois variant of regula falsi.
        Returns tau and the state there, on the near side (speed of the original sign or 0).
        """
        sign = modes[i - 5]
        lo, g_lo, s_lo = 0.0, s[i] * sign, s
        hi, g_hi = h, end[i] * sign
        if g_hi == 0.0:
            return h, end
        side = 0
        for _ in range(60):
            tau = lo + g_lo * (hi - lo) / (g_lo - g_hi)
            if not lo < tau < hi:
                tau = 0.5 * (lo + hi)
            at = self._rk4(s, tr, tl, tau, modes)
            g = at[i] * sign
            if g == 0.0:
                return tau, at
            if g > 0.0:
                lo, g_lo, s_lo = tau, g, at
                if side == 1:
                    g_hi *= 0.5
                side = 1
            else:
                hi, g_hi = tau, g
                if side == -1:
                    g_lo *= 0.5
                side = -1
            if hi - lo <= 1e-15 * h or abs(s_lo[i]) <= 1e-12 * abs(s[i]):
                break
        return lo, s_lo

    def _stop_wheel(
        self, s: list[float], i: int, modes: tuple[float, float, int, int]
    ) -> list[float]:
        """State with wheel i (index 5 or 6) brought to rest by a friction impulse on it.

        An impulse p on wheel i alone changes the speeds by Mbar^-1 [p, 0]: the other wheel by
        (Mbar_12 / Mbar_11) times the residual speed (rad/s) of wheel i, unless that wheel is
        held. The kinetic energy changes by -w_i^2 / (2 (Mbar^-1)_ii) <= 0: never a gain.
        """
        out = list(s)
        j = 11 - i
        if not modes[j - 3]:  # the other wheel is not held
            out[j] += self._m12 / self._m11 * out[i]
        out[i] = 0.0
        return out
