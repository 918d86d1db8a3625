"""One lockstep step of the whole team, without ROS transport.

This is what ``ddmr-formation simulate`` runs and what the node graph reproduces number for
number (docs/interfaces.md, Time). Step k at t_k = k D:

1. every plant reports ground truth, odometry and joint state for t_k;
2. the planner, from every robot's ground truth, gives every robot's reference for t_k;
3. every controller, from its odometry, joint state and reference, gives its torques (a
   leader-follower follower also from the leader's odometry of step k, which it receives as
   its extra input: the same message round trip, ``Link.pose``, as its own odometry);
4. every plant holds those torques over [t_k, t_(k+1)].

The last step k = N (t_N = duration) reports states, references and commands but integrates
no further, exactly like the graph, so a run has N + 1 samples of everything.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

from .control import Controller, ControlOutput, LeaderFollowerController
from .formation import StructureState, VirtualStructure
from .noise import MeasurementNoise
from .plant import Plant
from .types import Pose2D, SlotReference, WheelState


@dataclass(frozen=True, slots=True)
class RobotSample:
    """What one plant reports at t_k: truth, measured odometry and measured joint state."""

    ground_truth: Pose2D
    odom: Pose2D
    wheels: WheelState


class RobotUnit:
    """A plant with its sensors: the core of ``plant_node``."""

    def __init__(self, plant: Plant, noise: MeasurementNoise) -> None:
        self.plant = plant
        self.noise = noise

    def sample(self) -> RobotSample:
        """Report the state at the current time (draws this step's noise)."""
        gt = self.plant.ground_truth()
        odom, wheels = self.noise.measure(gt, self.plant.wheels())
        return RobotSample(gt, odom, wheels)

    def apply(self, tau_r: float, tau_l: float, t: float, dt: float) -> None:
        """Hold the commanded torques (N m) over [t, t + dt] (s)."""
        self.plant.advance(tau_r, tau_l, t, dt)


@dataclass(frozen=True, slots=True)
class TeamStep:
    """Everything the graph publishes at step k."""

    k: int
    t: float
    robots: tuple[RobotSample, ...]
    structure: StructureState
    references: tuple[SlotReference, ...]
    commands: tuple[ControlOutput, ...]


class Link(Protocol):
    """What carrying a value in a message does to it (the graph's encode then decode).

    Orientations travel as quaternions, so a yaw comes back rounded in its last bits; a
    simulation that must equal the graph number for number passes values through the same
    round trip before the controller sees them.
    """

    def pose(self, pose: Pose2D) -> Pose2D:
        """An odometry pose as the receiver decodes it."""
        ...

    def reference(self, ref: SlotReference) -> SlotReference:
        """A slot reference as the receiver decodes it."""
        ...


class TeamStepper:
    """Runs robots, planner and controllers in the lockstep order.

    Args:
        units: one RobotUnit per robot, in formation order.
        planner: the virtual structure.
        controllers: one controller per robot, same order; a LeaderFollowerController gets
            the odometry of the robot at its ``leader_index`` too.
        period: control period D (s).
        steps: N; the run has steps k = 0..N.
        link: optional message round trip applied to what the controllers receive.
    """

    def __init__(
        self,
        units: Sequence[RobotUnit],
        planner: VirtualStructure,
        controllers: Sequence[Controller],
        period: float,
        steps: int,
        link: Link | None = None,
    ) -> None:
        if not (len(units) == len(controllers) == len(planner.formation.robots)):
            raise ValueError("need one unit and one controller per robot of the formation")
        for i, c in enumerate(controllers):
            if isinstance(c, LeaderFollowerController) and not (
                0 <= c.leader_index < len(units) and c.leader_index != i
            ):
                raise ValueError(f"controller {i}: leader_index {c.leader_index} is not another "
                                 "robot of the formation")
        self.units = list(units)
        self.planner = planner
        self.controllers = list(controllers)
        self.period = period
        self.steps = steps
        self.link = link
        self.k = 0

    def step(self) -> TeamStep:
        """Run step k and return what was published; raises StopIteration after step N."""
        k = self.k
        if k > self.steps:
            raise StopIteration
        t = k * self.period
        samples = tuple(u.sample() for u in self.units)
        structure, refs = self.planner.step(
            [(s.ground_truth.x, s.ground_truth.y) for s in samples]
        )
        link = self.link
        if link is not None:
            refs_in = [link.reference(ref) for ref in refs]
            odoms = [link.pose(s.odom) for s in samples]
        else:
            refs_in = refs
            odoms = [s.odom for s in samples]
        cmds = tuple(
            c.compute(ref, odom, s.wheels, odoms[c.leader_index])
            if isinstance(c, LeaderFollowerController)
            else c.compute(ref, odom, s.wheels)
            for c, ref, odom, s in zip(self.controllers, refs_in, odoms, samples, strict=True)
        )
        if k < self.steps:
            for u, cmd in zip(self.units, cmds, strict=True):
                u.apply(cmd.tau_r, cmd.tau_l, t, self.period)
        self.k = k + 1
        return TeamStep(k, t, samples, structure, tuple(refs), cmds)

    def __iter__(self) -> Iterator[TeamStep]:
        while self.k <= self.steps:
            yield self.step()
