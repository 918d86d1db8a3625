"""The graph's wire protocol: topic names, types, QoS, and what each role publishes per step.

Nodes and the offline simulation both build their messages here, so ``simulate`` writes the
same topics, types, stamps and payloads as the lockstep graph (shared/INTERFACES.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import conversions as conv
from . import wire
from .core.control import ControlOutput
from .core.formation import StructureState
from .core.stepper import RobotSample
from .core.types import Pose2D, SlotReference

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
LEADER_ODOM = "leader_odom"
"""A leader-follower follower's extra lockstep input: the leader's odom (/robot1/odom) of t_k."""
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


def sbc_leader(mode: str, robots: Sequence[str], robot: str) -> str | None:
    """The robot whose odom ``robot``'s controller also takes in, or None.

    In ``leader_follower`` mode every follower's controller subscribes to the leader's (the
    first robot's) odom and, in lockstep, waits for it as a fourth input of step k.
    """
    if mode == "leader_follower" and robots and robot != robots[0]:
        return robots[0]
    return None


def odom_consumers(mode: str, robots: Sequence[str], robot: str) -> int:
    """Subscribers of ``robot``'s odom in the graph (without the recorder): its own controller,
    plus every follower's controller when it is the leader in leader_follower mode."""
    return 1 + sum(1 for r in robots if sbc_leader(mode, robots, r) == robot)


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


def plant_messages(stamp: int, robot: str, sample: RobotSample) -> list[tuple[str, bytes]]:
    """Rule 1: serialized ground_truth, odom and joint_states of one robot for t_k."""
    child = conv.base_link(robot)
    return [
        (GROUND_TRUTH, wire.encode_odometry(stamp, child, sample.ground_truth)),
        (ODOM, wire.encode_odometry(stamp, child, sample.odom)),
        (JOINT_STATES, wire.encode_joint_state(stamp, sample.wheels)),
    ]


def reference_messages(stamp: int, robots: Sequence[str], refs: Sequence[SlotReference]
                       ) -> list[tuple[str, bytes]]:
    """Every robot's serialized reference for ``stamp`` (ns)."""
    return [
        (robot_topic(r, REFERENCE), wire.encode_reference(stamp, conv.base_link(r), ref))
        for r, ref in zip(robots, refs, strict=True)
    ]


def planner_messages(
    stamp: int,
    robots: Sequence[str],
    structure: StructureState,
    refs: Sequence[SlotReference],
    actual: Sequence[tuple[float, float]],
    markers: bool,
) -> list[tuple[str, bytes]]:
    """Rule 2: serialized /clock, every robot's reference and the /formation/ topics for t_k."""
    out = [(CLOCK_TOPIC, wire.encode_clock(stamp))]
    out += reference_messages(stamp, robots, refs)
    st = structure
    speed = math.hypot(st.vx, st.vy)
    pose = Pose2D(st.x, st.y, st.psi, speed, st.psi_dot)
    out.append((FORMATION_STATE, wire.encode_odometry(stamp, conv.FORMATION_FRAME, pose)))
    s_ns = round(st.s * 1e9)
    out.append((FORMATION_PROGRESS, wire.encode_time_reference(stamp, s_ns, "virtual_structure")))
    if markers:
        slots = [(r.x, r.y) for r in refs]
        msg = conv.formation_markers(stamp, slots, actual)
        out.append((FORMATION_MARKERS, conv.serialize(msg)))
    return out


def controller_message(stamp: int, cmd: ControlOutput) -> tuple[str, bytes]:
    """Rule 3: one robot's serialized wheel_torque_cmd for t_k (relative name): the torques
    (effort) and the wheel-speed reference eta_d they track (velocity)."""
    return TORQUE_CMD, wire.encode_torque_command(
        stamp, cmd.tau_r, cmd.tau_l, (cmd.eta_d_r, cmd.eta_d_l)
    )


def stop_message(stamp: int) -> tuple[str, bytes]:
    """A real-time controller's safe stop: zero torque and an empty velocity (it tracks no
    wheel-speed reference), which tells the planner it is not yet, or no longer, tracking."""
    return TORQUE_CMD, wire.encode_torque_command(stamp, 0.0, 0.0)


LOCKSTEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Every topic of the graph: reliable, volatile, keep last 10000.

Reliable, so no step is ever lost; volatile, so a late joiner never gets old steps. For the
lockstep peers one message per topic is in flight at a time, but the recorder is never waited
for: a publisher keeps its last 10000 samples (about 100 s of sim time, some 7 MB per topic) so
that a recorder starved of CPU can still get any it has not acknowledged. Measured: depth 10
lost messages even on an idle machine, depth 1000 lost some when other work loaded the 2 cores,
depth 10000 lost none with two CPU hogs running beside a composed graph."""

RECORDER_DEPTH = 10000
"""The recorder's subscription depth: lockstep never waits for the recorder, so its queue must
absorb the bursts it takes while it writes (same depth as the publishers keep)."""


REALTIME_INPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""What a node subscribes its inputs with in real time: best effort, keep last 1.

Real time acts on the latest value: a lost sample is not worth waiting for. A reliable reader
would hold every later sample back until the lost one is sent again (measured with 5 % packet
loss: inputs 0.4–0.8 s late at the median, robots 0.6 m off their slots); a best-effort reader
of the same reliable publisher gets the next sample as soon as it arrives. The publishers stay
reliable, so the recorder (a reliable reader) still records every message."""


def offered_qos(topic: str) -> QoSProfile:
    """The QoS the graph's publisher of ``topic`` offers."""
    return LOCKSTEP_QOS


def input_qos(realtime: bool) -> QoSProfile:
    """The QoS a node of the graph subscribes its inputs with (lockstep: as offered)."""
    return REALTIME_INPUT_QOS if realtime else LOCKSTEP_QOS
