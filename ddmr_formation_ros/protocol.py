"""The graph's wire protocol: topic names, types, QoS, and what each role publishes per step.

Nodes and the offline simulation both build their messages here, so ``simulate`` writes the
same topics, types, stamps and payloads as the lockstep graph (shared/INTERFACES.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import conversions as conv
from .core.control import ControlOutput
from .core.formation import StructureState
from .core.stepper import RobotSample
from .core.types import SlotReference

ODOMETRY = "nav_msgs/msg/Odometry"
JOINT_STATE = "sensor_msgs/msg/JointState"
TRAJECTORY = "trajectory_msgs/msg/MultiDOFJointTrajectory"
CLOCK = "rosgraph_msgs/msg/Clock"
TIME_REFERENCE = "sensor_msgs/msg/TimeReference"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"

# Per-robot topics (relative names, resolved in the robot's namespace) and their types.
GROUND_TRUTH, ODOM, JOINT_STATES, TORQUE_CMD, REFERENCE = (
    "ground_truth",
    "odom",
    "joint_states",
    "wheel_torque_cmd",
    "reference",
)
ROBOT_TOPICS: dict[str, str] = {
    GROUND_TRUTH: ODOMETRY,
    ODOM: ODOMETRY,
    JOINT_STATES: JOINT_STATE,
    REFERENCE: TRAJECTORY,
    TORQUE_CMD: JOINT_STATE,
}
CLOCK_TOPIC = "/clock"
FORMATION_STATE = "/formation/state"
FORMATION_PROGRESS = "/formation/progress"
FORMATION_MARKERS = "/formation/markers"
GRAPH_TOPICS: dict[str, str] = {
    CLOCK_TOPIC: CLOCK,
    FORMATION_STATE: ODOMETRY,
    FORMATION_PROGRESS: TIME_REFERENCE,
    FORMATION_MARKERS: MARKER_ARRAY,
}


def robot_topic(robot: str, name: str) -> str:
    """Absolute name of a per-robot topic, e.g. /robot2/odom."""
    return f"/{robot}/{name}"


def all_topics(robots: Sequence[str]) -> list[tuple[str, str]]:
    """Every (topic, type) of a graph with these robots, in a fixed order."""
    out = [(robot_topic(r, n), t) for r in robots for n, t in ROBOT_TOPICS.items()]
    return out + list(GRAPH_TOPICS.items())


@dataclass(frozen=True, slots=True)
class StepClock:
    """Stamps of the lockstep: t_k = k * period_ns (int ns), markers every marker_every steps."""

    period_ns: int
    marker_every: int

    @classmethod
    def from_periods(cls, control_period: float, marker_period: float) -> StepClock:
        """From the control period and the marker period (s); marker_period 0 = every step."""
        period_ns = round(control_period * 1e9)
        every = max(1, round(marker_period / control_period)) if marker_period > 0 else 1
        return cls(period_ns, every)

    def stamp(self, k: int) -> int:
        """t_k in ns."""
        return k * self.period_ns

    def markers_due(self, k: int) -> bool:
        """Whether step k publishes the formation markers."""
        return k % self.marker_every == 0


def plant_messages(stamp: int, robot: str, sample: RobotSample) -> list[tuple[str, object]]:
    """Rule 1: ground_truth, odom and joint_states of one robot for t_k (relative names)."""
    return [
        (GROUND_TRUTH, conv.odometry(stamp, robot, sample.ground_truth)),
        (ODOM, conv.odometry(stamp, robot, sample.odom)),
        (JOINT_STATES, conv.joint_state(stamp, sample.wheels)),
    ]


def planner_messages(
    stamp: int,
    robots: Sequence[str],
    structure: StructureState,
    refs: Sequence[SlotReference],
    actual: Sequence[tuple[float, float]],
    markers: bool,
) -> list[tuple[str, object]]:
    """Rule 2: /clock, every robot's reference and the /formation/ topics for t_k."""
    out: list[tuple[str, object]] = [(CLOCK_TOPIC, conv.clock(stamp))]
    out += [
        (robot_topic(r, REFERENCE), conv.reference(stamp, r, ref)) for r, ref in zip(robots, refs)
    ]
    st = structure
    out.append(
        (FORMATION_STATE, conv.formation_state(stamp, st.x, st.y, st.psi, st.vx, st.vy, st.psi_dot))
    )
    out.append((FORMATION_PROGRESS, conv.formation_progress(stamp, st.s)))
    if markers:
        out.append(
            (FORMATION_MARKERS, conv.formation_markers(stamp, [(r.x, r.y) for r in refs], actual))
        )
    return out


def controller_message(stamp: int, cmd: ControlOutput) -> tuple[str, object]:
    """Rule 3: one robot's wheel_torque_cmd for t_k (relative name)."""
    return TORQUE_CMD, conv.torque_command(stamp, cmd.tau_r, cmd.tau_l)


LOCKSTEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Every topic of the graph: reliable, volatile, keep last 10. In lockstep at most one message
per topic is in flight (each step waits for the previous one), so depth 10 never drops and
reliable delivery never loses a step; volatile because a late joiner must not get old steps."""

RECORDER_DEPTH = 1000
"""The recorder's subscription depth: lockstep never waits for the recorder, so its queue must
absorb bursts while it writes (a depth of 10 was measured to drop messages)."""


def offered_qos(topic: str) -> QoSProfile:
    """The QoS the graph's publisher of ``topic`` offers."""
    return LOCKSTEP_QOS
