"""The virtual structure: formation shapes, robot slots and formation feedback.

A virtual rigid body moves along a trajectory c(s); its heading is psi = atan2(c'(s)). Robot i
owns the slot p_i,d = c(s) + Rot(psi) o_i(s), with o_i in the structure's frame (x forward,
y left, m). Without formation feedback s = t; with it, ds/dt = 1 / (1 + K_F E) where
E = sum_i |p_i - p_i,d| (m), so the structure waits for a lagging robot (docs/model.md section 2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from ..params import SHAPES, check, default
from . import jet as J
from .errors import ParameterError, check_number
from .jet import Jet
from .trajectory import Trajectory
from .types import SlotReference

Offsets = list[tuple[float, float]]


def shape_offsets(shape: str, n: int, size: float) -> Offsets:
    """Slot offsets (m, structure frame) of n robots in a named shape of the given size.

    robot 1 (the leader) is always at (0, 0) except in ``polygon``, where the n robots sit on
    the vertices of a regular n-gon of circumradius ``size`` around the structure's origin,
    robot 1 at the front vertex.

    * ``triangle``: the paper's shape for 3 robots, followers at (-size, +-size); for n > 3 the
      further robots continue the two arms of the V (same as ``wedge``).
    * ``line``: a column behind the leader, spacing size.
    * ``wedge``: a V opening backwards, followers alternating left and right, spacing size.
    * ``diamond``: leader in front, two robots at (-size, +-size), one at (-2 size, 0); more
      robots continue as further diamonds behind, each block of 4 shifted back by 3 size (the
      next front is one size behind the previous tail, so all slots are distinct).
    """
    if n < 1:
        raise ParameterError("formation.robots", "needs at least one robot")
    size = check_number("formation.size", size, 0.0, strict=True)
    if shape in ("triangle", "wedge"):
        out = [(0.0, 0.0)]
        for i in range(1, n):
            rank = (i + 1) // 2
            side = 1.0 if i % 2 == 1 else -1.0
            out.append((-size * rank, side * size * rank))
        return out
    if shape == "line":
        return [(-size * i, 0.0) for i in range(n)]
    if shape == "diamond":
        pattern = [(0.0, 0.0), (-1.0, 1.0), (-1.0, -1.0), (-2.0, 0.0)]
        out = []
        for i in range(n):
            block, j = divmod(i, 4)
            px, py = pattern[j]
            out.append((size * (px - 3.0 * block), size * py))
        return out
    if shape == "polygon":
        return [
            (size * math.cos(2 * math.pi * i / n), size * math.sin(2 * math.pi * i / n))
            for i in range(n)
        ]
    raise ParameterError(
        "formation.shape", f"unknown shape {shape!r}; choose one of {', '.join(SHAPES)}"
    )


def _smoothstep(u: Jet) -> Jet:
    """Quintic 10u^3 - 15u^4 + 6u^5 on [0, 1], clamped outside (zero slope at both ends)."""
    if u.c[0] <= 0.0:
        return Jet.constant(0.0, u.order)
    if u.c[0] >= 1.0:
        return Jet.constant(1.0, u.order)
    u3 = u * u * u
    return u3 * (10.0 - 15.0 * u + 6.0 * (u * u))


@dataclass(frozen=True, slots=True)
class Formation:
    """Robot names and their slot offsets, optionally morphing to another set over s.

    Attributes:
        robots: robot names, e.g. ("robot1", "robot2", "robot3"); robot 1 is the leader.
        offsets: (x, y) per robot in the structure frame (m).
        target: offsets after the morph (same length), or None for a fixed shape.
        morph_start: structure time s at which the morph starts (s).
        morph_duration: how long the morph takes (s), > 0 when target is set.
    """

    robots: tuple[str, ...]
    offsets: tuple[tuple[float, float], ...]
    target: tuple[tuple[float, float], ...] | None = None
    morph_start: float = default("formation.morph_start")
    morph_duration: float = default("formation.morph_duration")

    def __post_init__(self) -> None:
        if not self.robots:
            raise ParameterError("formation.robots", "needs at least one robot")
        if len(set(self.robots)) != len(self.robots):
            raise ParameterError("formation.robots", f"names must be unique, got {self.robots}")
        for name in self.robots:
            if not name.isidentifier():
                raise ParameterError("formation.robots", f"{name!r} is not a valid ROS name")
        for label, offs in (("formation.offsets", self.offsets), ("formation.morph", self.target)):
            if offs is None:
                continue
            if len(offs) != len(self.robots):
                raise ParameterError(
                    label, f"needs {len(self.robots)} offsets (one per robot), got {len(offs)}"
                )
            for ox, oy in offs:
                check_number(label, ox)
                check_number(label, oy)
        if self.target is not None and not self.morph_duration > 0:
            raise ParameterError("formation.morph_duration", "must be > 0 when morphing")

    def offset_jets(self, s: Jet) -> list[tuple[Jet, Jet]]:
        """Each robot's offset (m) as jets of the structure time."""
        if self.target is None:
            return [
                (Jet.constant(ox, s.order), Jet.constant(oy, s.order)) for ox, oy in self.offsets
            ]
        w = _smoothstep((s - self.morph_start) / self.morph_duration)
        return [
            (ax + (bx - ax) * w, ay + (by - ay) * w)
            for (ax, ay), (bx, by) in zip(self.offsets, self.target, strict=True)
        ]

    def desired_distances(self, s: float) -> list[tuple[int, int, float]]:
        """(i, j, |o_i - o_j|) for every pair i < j at structure time s (m)."""
        offs = [(ox.c[0], oy.c[0]) for ox, oy in self.offset_jets(Jet.constant(s, 0))]
        return [
            (i, j, math.dist(offs[i], offs[j]))
            for i in range(len(offs))
            for j in range(i + 1, len(offs))
        ]


def _fixed_slot(
    cx: list[float], cy: list[float], sp: list[float], cp: list[float], ox: float, oy: float
) -> tuple[list[float], list[float]]:
    """Taylor coefficients of the slot c + Rot(psi) o (m) for a fixed offset o = (ox, oy).

    cx, cy, sp, cp: coefficients of c and of sin psi, cos psi. The same numbers, bit for bit,
    as the jet expressions px = cx + cp * ox - sp * oy, py = cy + sp * ox + cp * oy with ox, oy
    as constant jets [o, 0.0, 0.0, ...], at a fraction of the cost: coefficient k of cp * ox is
    0.0 + cp_0 * 0.0 + ... + cp_(k-1) * 0.0 + cp_k * ox, whose terms but the last are +-0.0
    when cp is finite (the caller checks), so it is exactly 0.0 + cp_k * ox. The "0.0 +" is
    kept: it turns a -0.0 product into 0.0, as the full sum does.
    """
    px = [x + (0.0 + c * ox) - (0.0 + s * oy) for x, s, c in zip(cx, sp, cp, strict=True)]
    py = [y + (0.0 + s * ox) + (0.0 + c * oy) for y, s, c in zip(cy, sp, cp, strict=True)]
    return px, py


def _slot_reference(px: list[float], py: list[float]) -> SlotReference:
    """A slot's reference from the Taylor coefficients (order 3) of its position (m).

    Its heading is the direction of motion, atan2 of the velocity (order 2).
    """
    th = J.atan2_coeffs(
        [k * py[k] for k in range(1, len(py))], [k * px[k] for k in range(1, len(px))]
    )
    return SlotReference(
        px[0], py[0], th[0],
        px[1], py[1], th[1],
        2.0 * px[2], 2.0 * py[2], 2.0 * th[2],
    )


@dataclass(frozen=True, slots=True)
class StructureState:
    """The virtual structure at one instant: s (s), ds/dt, pose (m, rad) and velocity."""

    s: float
    rate: float
    x: float
    y: float
    psi: float
    vx: float
    vy: float
    psi_dot: float


class VirtualStructure:
    """Moves the structure along its trajectory, one control period at a time.

    Args:
        trajectory: the path c(s).
        formation: robot names and offsets.
        period: control period D (s).
        feedback_gain: K_F (1/m); 0 turns formation feedback off, so s = t exactly.
    """

    def __init__(
        self,
        trajectory: Trajectory,
        formation: Formation,
        period: float,
        feedback_gain: float = 0.0,
    ) -> None:
        self.trajectory = trajectory
        self.formation = formation
        self.period = period
        self.retune(feedback_gain)
        self.step_index = 0
        self.s = 0.0
        self.rate = 1.0

    def retune(self, feedback_gain: float) -> None:
        """Use the formation feedback gain K_F (1/m, >= 0) from the next step on (the
        structure's s and rate carry on)."""
        self.feedback_gain = check("formation.feedback_gain", feedback_gain)

    def _slots(self, s: float, rate: float) -> tuple[StructureState, list[SlotReference]]:
        sj = Jet.variable(s, rate, 4)
        cx, cy = self.trajectory.position(sj)
        psi = J.atan2(cy.diff(), cx.diff())  # order 3
        sp, cp = J.sincos(psi)
        cx3, cy3 = cx.truncate(3), cy.truncate(3)
        if self.formation.target is None and all(map(math.isfinite, sp.c + cp.c)):
            # Fixed offsets (the common case, every control step): see _fixed_slot.
            slots = [
                _fixed_slot(cx3.c, cy3.c, sp.c, cp.c, float(ox), float(oy))
                for ox, oy in self.formation.offsets
            ]
        else:
            slots = []
            for ox, oy in self.formation.offset_jets(sj.truncate(3)):
                px = cx3 + cp * ox - sp * oy
                py = cy3 + sp * ox + cp * oy
                slots.append((px.c, py.c))
        refs = [_slot_reference(px, py) for px, py in slots]
        state = StructureState(s, rate, cx.c[0], cy.c[0], psi.c[0], cx.c[1], cy.c[1], psi.c[1])
        return state, refs

    def initial_slots(self) -> list[SlotReference]:
        """The slots at s = 0 (where the robots start, at rest)."""
        return self._slots(0.0, 1.0)[1]

    def hold(self) -> tuple[StructureState, list[SlotReference]]:
        """The structure at its current s, at rest (ds/dt = 0): slots with zero velocity and
        acceleration, and no step taken. Real time holds the structure so until every
        controller tracks its slot, so that the start does not run ahead of the robots."""
        state, refs = self._slots(self.s, 1.0)
        rest = [SlotReference(r.x, r.y, r.theta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) for r in refs]
        return replace(state, rate=0.0, vx=0.0, vy=0.0, psi_dot=0.0), rest

    def initial_heading(self) -> float:
        """The structure's heading psi at s = 0 (rad): every robot starts with it."""
        return self._slots(0.0, 1.0)[0].psi

    def step(
        self, positions: Sequence[tuple[float, float]], dt: float | None = None
    ) -> tuple[StructureState, list[SlotReference]]:
        """References for the current step from the robots' true positions (m), then advance.

        The formation error E is measured against the slots at the current s; ds/dt for this
        step is 1 / (1 + K_F E) and is held over the period (s' is piecewise constant, so the
        published slot accelerations leave out the tiny s'' term).

        ``dt`` (s) is the time to the next step: the control period by default (then, without
        feedback, s = k D exactly); real-time mode passes the wall time actually elapsed.
        """
        if len(positions) != len(self.formation.robots):
            raise ValueError(
                f"need {len(self.formation.robots)} robot positions, got {len(positions)}"
            )
        rate = 1.0
        if self.feedback_gain > 0.0:
            _, slots = self._slots(self.s, 1.0)
            err = sum(
                math.hypot(p[0] - r.x, p[1] - r.y) for p, r in zip(positions, slots, strict=True)
            )
            rate = 1.0 / (1.0 + self.feedback_gain * err)
        state, refs = self._slots(self.s, rate)
        self.rate = rate
        self.step_index += 1
        if dt is not None:
            self.s += dt * rate
        elif self.feedback_gain > 0.0:
            self.s += self.period * rate
        else:
            self.s = self.step_index * self.period
        return state, refs
