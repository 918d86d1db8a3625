"""/formation/markers: what RViz shows of a run (visualization_msgs/MarkerArray, frame world).

Per robot (namespace = the robot's name) at its true pose: the body (id 0, a disc between the
wheels), its heading (id 1, an arrow of length 2 b), the wheels (id 2 right, id 3 left,
cylinders of radius r), its name (id 4, text above the body), its slot (id 5, a green sphere)
and short trails of its actual path (id 6, orange) and of its slot's path (id 7, green), one
point per marker step, the last ``TRAIL_POINTS``.
Namespace ``formation``: the virtual structure's frame (id 0 its x axis, red; id 1 its y axis,
green; length 2 b each), the formation's edges between the robots' true positions (id 2, a
LINE_LIST, every pair i < j), each coloured by its length error |d_ij - d*_ij| from green (0)
through yellow to red (``EDGE_ERROR_RED`` and more), and the desired shape (id 3, the slots as
a closed line).

Every value comes from the step's inputs and the trails' history, so markers are as
deterministic as the other topics; they are encoded by ``messages.encode_marker_array``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from . import messages
from .core.formation import Formation, StructureState
from .core.robot import RobotParams
from .core.types import Pose2D

TRAIL_POINTS = 40
"""Points per trail: 4 s of path with the default marker period of 0.1 s."""

EDGE_ERROR_RED = 0.05
"""Edge length error (m) drawn fully red; 0 is green, half of it yellow."""

Rgba = tuple[float, float, float, float]
BODY: Rgba = (0.25, 0.45, 0.85, 0.9)
WHEEL: Rgba = (0.1, 0.1, 0.1, 1.0)
HEADING: Rgba = (1.0, 0.85, 0.1, 1.0)
TEXT: Rgba = (1.0, 1.0, 1.0, 1.0)
SLOT: Rgba = (0.1, 0.8, 0.2, 0.6)
ACTUAL: Rgba = (1.0, 0.5, 0.0, 1.0)
DESIRED: Rgba = (0.1, 0.8, 0.2, 0.9)
X_AXIS: Rgba = (0.9, 0.1, 0.1, 1.0)
Y_AXIS: Rgba = (0.1, 0.9, 0.1, 1.0)
_SQRT_HALF = math.sqrt(0.5)


class Marker:
    """visualization_msgs/Marker's type constants used here."""

    ARROW, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, TEXT_VIEW_FACING = 0, 2, 3, 4, 5, 9


def error_colour(error: float) -> Rgba:
    """Green at 0 m, yellow at EDGE_ERROR_RED / 2, red from EDGE_ERROR_RED (m) on."""
    u = min(1.0, max(0.0, error / EDGE_ERROR_RED))
    return (min(1.0, 2.0 * u), min(1.0, 2.0 * (1.0 - u)), 0.0, 1.0)


class FormationView:
    """Builds the marker array of each marker step and keeps the trails between them.

    Args:
        robots: robot names, in formation order.
        params: the robots' geometry: wheel radius r and half axle b (m) set the sizes.
        formation: the shape, for the desired edge lengths at structure time s.
    """

    def __init__(self, robots: Sequence[str], params: RobotParams, formation: Formation) -> None:
        self.robots = tuple(robots)
        self.params = params
        self.formation = formation
        self.actual = [deque(maxlen=TRAIL_POINTS) for _ in self.robots]
        self.desired = [deque(maxlen=TRAIL_POINTS) for _ in self.robots]

    def markers(
        self,
        stamp: int,
        structure: StructureState,
        slots: Sequence[tuple[float, float]],
        truth: Sequence[Pose2D],
    ) -> bytes:
        """The serialized MarkerArray at ``stamp`` (int ns); adds this step to the trails."""
        for trail, pose in zip(self.actual, truth, strict=True):
            trail.append((pose.x, pose.y))
        for trail, slot in zip(self.desired, slots, strict=True):
            trail.append(slot)
        make = _MarkerMaker(stamp)
        out = []
        for i, (robot, pose) in enumerate(zip(self.robots, truth, strict=True)):
            out += self._robot(make, robot, pose, slots[i], self.actual[i], self.desired[i])
        out += self._formation(make, structure, slots, truth)
        return messages.encode_marker_array(out)

    def _robot(self, make: _MarkerMaker, ns: str, pose: Pose2D, slot: tuple[float, float],
               actual: deque, desired: deque) -> list[messages.MarkerSpec]:
        r, b = self.params.wheel_radius, self.params.half_axle
        width = 0.4 * b  # wheel width drawn (m)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        qz, qw = math.sin(0.5 * pose.yaw), math.cos(0.5 * pose.yaw)
        # A cylinder's axis is its z: roll it by 90 degrees onto the axle, then yaw.
        wheel_q = (qw * _SQRT_HALF, qz * _SQRT_HALF, qz * _SQRT_HALF, qw * _SQRT_HALF)
        body_d = 2.0 * b - width
        out = [
            make(ns, 0, Marker.CYLINDER, BODY, (pose.x, pose.y, r), (0, 0, qz, qw),
                 (body_d, body_d, r)),
            make(ns, 1, Marker.ARROW, HEADING, (pose.x, pose.y, 1.6 * r), (0, 0, qz, qw),
                 (2.0 * b, 0.15 * b, 0.15 * b)),
        ]
        for marker_id, side in ((2, -1.0), (3, 1.0)):  # right wheel at -b, left at +b
            wx, wy = pose.x - side * b * s, pose.y + side * b * c
            out.append(make(ns, marker_id, Marker.CYLINDER, WHEEL, (wx, wy, r), wheel_q,
                            (2.0 * r, 2.0 * r, width)))
        out.append(make(ns, 4, Marker.TEXT_VIEW_FACING, TEXT, (pose.x, pose.y, 2.0 * b + r),
                        (0, 0, 0, 1), (0, 0, b))._replace(text=ns))
        out.append(make(ns, 5, Marker.SPHERE, SLOT, (slot[0], slot[1], r), (0, 0, 0, 1),
                        (0.5 * b, 0.5 * b, 0.5 * b)))
        out.append(make.line(ns, 6, Marker.LINE_STRIP, ACTUAL, actual, 0.1 * b))
        out.append(make.line(ns, 7, Marker.LINE_STRIP, DESIRED, desired, 0.1 * b))
        return out

    def _formation(self, make: _MarkerMaker, st: StructureState,
                   slots: Sequence[tuple[float, float]], truth: Sequence[Pose2D]
                   ) -> list[messages.MarkerSpec]:
        b = self.params.half_axle
        out = []
        for marker_id, angle, colour in ((0, st.psi, X_AXIS), (1, st.psi + 0.5 * math.pi, Y_AXIS)):
            q = (0, 0, math.sin(0.5 * angle), math.cos(0.5 * angle))
            out.append(make("formation", marker_id, Marker.ARROW, colour, (st.x, st.y, 0.0), q,
                            (2.0 * b, 0.1 * b, 0.1 * b)))
        points, colours = [], []
        for i, j, target in self.formation.desired_distances(st.s):
            a, c = truth[i], truth[j]
            colour = error_colour(abs(math.hypot(a.x - c.x, a.y - c.y) - target))
            points += [(a.x, a.y), (c.x, c.y)]
            colours += [colour, colour]
        edges = make.line("formation", 2, Marker.LINE_LIST, (1.0, 1.0, 1.0, 1.0), points,
                          0.1 * b)
        out.append(edges._replace(colours=tuple(colours)))
        out.append(make.line("formation", 3, Marker.LINE_STRIP, DESIRED,
                             [*slots, slots[0]] if slots else [], 0.05 * b))
        return out


class _MarkerMaker:
    """Markers of one stamp (int ns) in frame world."""

    def __init__(self, stamp: int) -> None:
        self.stamp = stamp

    def __call__(self, ns: str, marker_id: int, kind: int, colour: Rgba,
                 position: tuple[float, float, float], orientation: tuple[float, ...],
                 scale: tuple[float, float, float]) -> messages.MarkerSpec:
        pose = tuple(float(v) for v in (*position, *orientation))
        return messages.MarkerSpec(self.stamp, messages.WORLD_FRAME, ns, marker_id, kind, pose,
                               tuple(float(v) for v in scale), colour)

    def line(self, ns: str, marker_id: int, kind: int, colour: Rgba,
             points: Sequence[tuple[float, float]], width: float) -> messages.MarkerSpec:
        """A LINE_STRIP or LINE_LIST through ``points`` (m, z = 0) of this width (m)."""
        m = self(ns, marker_id, kind, colour, (0, 0, 0), (0, 0, 0, 1), (width, 0, 0))
        return m._replace(points=tuple((float(x), float(y), 0.0) for x, y in points))
