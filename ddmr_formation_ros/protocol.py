"""The graph's wire protocol: topic names, types, QoS, and what each role publishes per step.

Nodes and the offline simulation both build their messages here, so ``simulate`` writes the
same topics, types, stamps and payloads as the lockstep graph (docs/interfaces.md).

ROS-free: the QoS of each topic is a plain :class:`QosSpec` (the package's one form of a QoS
profile, defined beside its rosbag2 YAML in :mod:`ddmr_formation_ros.bag.qos`, which must
not import this module's numerics); the rclpy profiles the nodes use
(``LOCKSTEP_QOS``, ``REALTIME_INPUT_QOS``, ``TF_STATIC_QOS``, :func:`offered_qos`,
:func:`input_qos`) are built from them when first asked for, so that only a process that runs
a node imports rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

from . import messages
from .bag.qos import QosSpec
from .core.control import ControlOutput
from .core.formation import StructureState
from .core.noise import NoiseSettings
from .core.robot import RobotParams
from .core.stepper import RobotSample
from .core.types import Pose2D, SlotReference, wrap_angle
from .markers import FormationView
from .messages import Covariance, FrameTransform
from .messages.topics import (  # noqa: F401  (the graph's topics: protocol.X for every user)
    CLOCK,
    CLOCK_TOPIC,
    FORMATION_MARKERS,
    FORMATION_PROGRESS,
    FORMATION_STATE,
    GRAPH_TOPICS,
    GROUND_TRUTH,
    JOINT_STATE,
    JOINT_STATES,
    LEADER_ODOM,
    MARKER_ARRAY,
    ODOM,
    ODOMETRY,
    PLANNER_ROBOT_TOPICS,
    REFERENCE,
    ROBOT_TOPICS,
    TF_AVAILABLE,
    TF_MESSAGE,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TIME_REFERENCE,
    TORQUE_CMD,
    TRACKING_ERROR,
    TRAJECTORY,
    VECTOR3_STAMPED,
    robot_topic,
)

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

    from .settings import ScenarioSettings, Settings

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


def all_topics(robots: Sequence[str], lockstep: bool = True) -> list[tuple[str, str]]:
    """Every (topic, type) of a graph with these robots, in a fixed order (a real-time graph
    runs on the system clock: it has no /clock)."""
    per_robot = {**ROBOT_TOPICS, **PLANNER_ROBOT_TOPICS}
    out = [(robot_topic(r, n), t) for r in robots for n, t in per_robot.items()]
    return out + [(t, m) for t, m in GRAPH_TOPICS.items() if lockstep or t != CLOCK_TOPIC]


@dataclass(frozen=True, slots=True)
class StepClock:
    """Stamps of the lockstep: t_k = k * period_ns (int ns), markers every marker_every steps,
    /tf every tf_every steps."""

    period_ns: int
    marker_every: int
    tf_every: int = 1

    @classmethod
    def from_periods(cls, control_period: float, marker_period: float,
                     tf_period: float = 0.0) -> StepClock:
        """From the control, marker and tf periods (s); a period of 0 = every step."""
        def every(period: float) -> int:
            return max(1, round(period / control_period)) if period > 0 else 1

        return cls(round(control_period * 1e9), every(marker_period), every(tf_period))

    @classmethod
    def of(cls, scenario: ScenarioSettings) -> StepClock:
        """The step clock of a scenario."""
        return cls.from_periods(scenario.control_period, scenario.marker_period,
                                scenario.tf_period)

    def stamp(self, k: int) -> int:
        """t_k in ns."""
        return k * self.period_ns

    def markers_due(self, k: int) -> bool:
        """Whether step k publishes the formation markers."""
        return k % self.marker_every == 0

    def tf_due(self, k: int) -> bool:
        """Whether step k publishes /tf."""
        return k % self.tf_every == 0


def topic_counts(robots: Sequence[str], clock: StepClock, steps: int) -> dict[str, int]:
    """Messages per topic of a complete lockstep run of ``steps`` control periods (steps + 1
    stamps): one per stamp (every robot's tracking_error too), the markers and /tf when due,
    /tf_static once."""
    samples = steps + 1
    due = {FORMATION_MARKERS: clock.markers_due, TF_TOPIC: clock.tf_due}
    out = {}
    for topic, _ in all_topics(robots):
        if topic == TF_STATIC_TOPIC:
            out[topic] = 1
        elif topic in due:
            out[topic] = sum(1 for k in range(samples) if due[topic](k))
        else:
            out[topic] = samples
    return out


UNMEASURED_VARIANCE = 1e6
"""Variance given to what the odometry does not measure (z, roll, pitch; lateral, vertical and
roll/pitch rates), the ROS convention for "ignore this"."""


def odom_covariance(noise: NoiseSettings, params: RobotParams) -> tuple[Covariance, Covariance]:
    """The pose and twist covariances of a robot's odom, from the measurement noise.

    Pose: position_stddev^2 (m^2) on x and y, heading_stddev^2 (rad^2) on yaw. Twist: the
    independent wheel-speed noise sigma_w (rad/s) through v = r (w_r + w_l) / 2 and
    omega = r (w_r - w_l) / (2 b): var v = r^2 sigma_w^2 / 2, var omega = r^2 sigma_w^2 /
    (2 b^2), no cross term. The other dimensions get UNMEASURED_VARIANCE.
    """
    big = UNMEASURED_VARIANCE
    pos, yaw = noise.position_stddev**2, noise.heading_stddev**2
    r, b, w = params.wheel_radius, params.half_axle, noise.wheel_speed_stddev**2
    pose = messages.diagonal_covariance((pos, pos, big, big, big, yaw))
    twist = messages.diagonal_covariance((0.5 * r * r * w, big, big, big, big,
                                      0.5 * r * r * w / (b * b)))
    return pose, twist


def plant_messages(
    stamp: int,
    robot: str,
    sample: RobotSample,
    covariance: tuple[Covariance, Covariance] = (messages.ZERO_COVARIANCE,
                                                 messages.ZERO_COVARIANCE),
) -> list[tuple[str, bytes]]:
    """Rule 1: serialized ground_truth, odom and joint_states of one robot for t_k.

    ``covariance``: the odom's pose and twist covariances (:func:`odom_covariance`); the ground
    truth is exact (zero covariances)."""
    child = messages.base_link(robot)
    return [
        (GROUND_TRUTH, messages.encode_odometry(stamp, child, sample.ground_truth)),
        (ODOM, messages.encode_odometry(stamp, child, sample.odom, messages.WORLD_FRAME,
                                        *covariance)),
        (JOINT_STATES, messages.encode_joint_state(stamp, sample.wheels)),
    ]


def reference_messages(stamp: int, robots: Sequence[str], refs: Sequence[SlotReference]
                       ) -> list[tuple[str, bytes]]:
    """Every robot's serialized reference for ``stamp`` (ns)."""
    return [
        (robot_topic(r, REFERENCE), messages.encode_reference(stamp, messages.base_link(r), ref))
        for r, ref in zip(robots, refs, strict=True)
    ]


def tracking_error(ref: SlotReference, pose: Pose2D) -> tuple[float, float, float]:
    """(e_x, e_y, e_theta) of a robot against its slot, as core.metrics defines them: e_x =
    x_d - x, e_y = y_d - y of the axle midpoint A (m, world frame), e_theta = wrap(theta_d -
    theta) in [-pi, pi) (rad)."""
    return ref.x - pose.x, ref.y - pose.y, wrap_angle(ref.theta - pose.yaw)


def tracking_error_messages(stamp: int, robots: Sequence[str], refs: Sequence[SlotReference],
                            truth: Sequence[tuple[int, Pose2D]]) -> list[tuple[str, bytes]]:
    """Every robot's serialized /<robot>/tracking_error for ``stamp`` (ns): a Vector3Stamped in
    frame world, x = e_x (m), y = e_y (m), z = heading error (rad), from its slot reference and
    its ground truth (:func:`tracking_error`)."""
    return [
        (robot_topic(r, TRACKING_ERROR),
         messages.encode_vector3_stamped(stamp, *tracking_error(ref, pose)))
        for r, ref, (_, pose) in zip(robots, refs, truth, strict=True)
    ]


def wheel_frame(robot: str, side: str) -> str:
    """The frame of one wheel's hub, e.g. 'robot2/left_wheel' (side 'left' or 'right')."""
    return f"{robot.strip('/')}/{side}_wheel"


def static_transforms(stamp: int, robots: Sequence[str], params: RobotParams
                      ) -> list[FrameTransform]:
    """/tf_static: each robot's wheel hubs in its base_link (at A, on the ground: x forward,
    y left, z up): right wheel at (0, -b, r), left at (0, b, r), not rotating (the wheel
    angles are in joint_states)."""
    r, b = params.wheel_radius, params.half_axle
    return [
        FrameTransform(stamp, messages.base_link(robot), wheel_frame(robot, side), 0.0, y, r, 0.0)
        for robot in robots
        for side, y in (("right", -b), ("left", b))
    ]


def dynamic_transforms(stamp: int, robots: Sequence[str], structure: StructureState,
                       truth: Sequence[tuple[int, Pose2D]]) -> list[FrameTransform]:
    """/tf: world -> robotN/base_link for every robot from its ground truth (each with the
    stamp of its ground truth) and world -> formation, the virtual structure's centre and
    heading psi, stamped ``stamp`` (int ns)."""
    out = [
        FrameTransform(t, messages.WORLD_FRAME, messages.base_link(r), p.x, p.y, 0.0, p.yaw)
        for r, (t, p) in zip(robots, truth, strict=True)
    ]
    st = structure
    out.append(FrameTransform(stamp, messages.WORLD_FRAME, messages.FORMATION_FRAME, st.x, st.y,
                              0.0, st.psi))
    return out


class PlannerMessages:
    """Rule 2: what the planner publishes, built the same way by the node and ``simulate``.

    Pure but for the marker trails, which it keeps between marker steps.
    """

    def __init__(self, settings: Settings) -> None:
        self.robots = settings.robots
        self.params = settings.robot
        self.clock = StepClock.of(settings.scenario)
        self.lockstep = settings.scenario.time_mode == "lockstep"
        self.view = FormationView(self.robots, settings.robot, settings.formation)

    def static(self, stamp: int) -> list[tuple[str, bytes]]:
        """The messages published once, at the start: /tf_static (when tf2_msgs is there)."""
        if not TF_AVAILABLE:
            return []
        return [(TF_STATIC_TOPIC, messages.encode_tf(static_transforms(stamp, self.robots,
                                                                   self.params)))]

    def step(
        self,
        k: int,
        stamp: int,
        structure: StructureState,
        refs: Sequence[SlotReference],
        truth: Sequence[tuple[int, Pose2D]],
    ) -> list[tuple[str, bytes]]:
        """Serialized /clock (lockstep only: real time runs on the system clock), every robot's
        reference and tracking error, the /formation/ topics and /tf of step k at ``stamp``
        (int ns), from the robots' ground truths (each with its own stamp, as decoded)."""
        out = [(CLOCK_TOPIC, messages.encode_clock(stamp))] if self.lockstep else []
        out += reference_messages(stamp, self.robots, refs)
        out += tracking_error_messages(stamp, self.robots, refs, truth)
        st = structure
        speed = math.hypot(st.vx, st.vy)
        pose = Pose2D(st.x, st.y, st.psi, speed, st.psi_dot)
        out.append((FORMATION_STATE,
                    messages.encode_odometry(stamp, messages.FORMATION_FRAME, pose)))
        s_ns = round(st.s * 1e9)
        out.append((FORMATION_PROGRESS,
                    messages.encode_time_reference(stamp, s_ns, "virtual_structure")))
        if TF_AVAILABLE and self.clock.tf_due(k):
            out.append((TF_TOPIC, messages.encode_tf(dynamic_transforms(stamp, self.robots, st,
                                                                    truth))))
        if self.clock.markers_due(k):
            slots = [(r.x, r.y) for r in refs]
            out.append((FORMATION_MARKERS,
                        self.view.markers(stamp, st, slots, [p for _, p in truth])))
        return out


def controller_message(stamp: int, cmd: ControlOutput) -> tuple[str, bytes]:
    """Rule 3: one robot's serialized wheel_torque_cmd for t_k (relative name): the torques
    (effort) and the wheel-speed reference eta_d they track (velocity)."""
    return TORQUE_CMD, messages.encode_torque_command(
        stamp, cmd.tau_r, cmd.tau_l, (cmd.eta_d_r, cmd.eta_d_l)
    )


def stop_message(stamp: int) -> tuple[str, bytes]:
    """A real-time controller's safe stop: zero torque and an empty velocity (it tracks no
    wheel-speed reference), which tells the planner it is not yet, or no longer, tracking."""
    return TORQUE_CMD, messages.encode_torque_command(stamp, 0.0, 0.0)


LOCKSTEP = QosSpec(depth=10000)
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


REALTIME_INPUT = QosSpec(depth=1, reliability="best_effort")
"""What a node subscribes its inputs with in real time: best effort, keep last 1.

Real time acts on the latest value: a lost sample is not worth waiting for. A reliable reader
would hold every later sample back until the lost one is sent again (measured with 5 % packet
loss: inputs 0.4–0.8 s late at the median, robots 0.6 m off their slots); a best-effort reader
of the same reliable publisher gets the next sample as soon as it arrives. The publishers stay
reliable, so the recorder (a reliable reader) still records every message."""


TF_STATIC = QosSpec(depth=1, durability="transient_local")
"""/tf_static, as tf2's static broadcaster offers it: reliable, transient local, keep last 1:
published once, every late joiner (RViz, the recorder) still gets it."""


def offered_qos_spec(topic: str) -> QosSpec:
    """The QoS the graph's publisher of ``topic`` offers."""
    return TF_STATIC if topic == TF_STATIC_TOPIC else LOCKSTEP


def input_qos_spec(realtime: bool) -> QosSpec:
    """The QoS a node of the graph subscribes its inputs with (lockstep: as offered)."""
    return REALTIME_INPUT if realtime else LOCKSTEP


@cache
def ros_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy ``QoSProfile`` of ``spec`` (imports rclpy: for the nodes only)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy[spec.history.upper()],
        depth=spec.depth,
        reliability=ReliabilityPolicy[spec.reliability.upper()],
        durability=DurabilityPolicy[spec.durability.upper()],
    )


def offered_qos(topic: str) -> QoSProfile:
    """The rclpy QoS the graph's publisher of ``topic`` offers (:func:`offered_qos_spec`)."""
    return ros_profile(offered_qos_spec(topic))


def input_qos(realtime: bool) -> QoSProfile:
    """The rclpy QoS a node subscribes its inputs with (:func:`input_qos_spec`)."""
    return ros_profile(input_qos_spec(realtime))


_ROS_PROFILES = {
    "LOCKSTEP_QOS": LOCKSTEP,
    "REALTIME_INPUT_QOS": REALTIME_INPUT,
    "TF_STATIC_QOS": TF_STATIC,
}
"""The rclpy profiles this module offers as attributes, built on first access."""


def __getattr__(name: str) -> Any:
    """``LOCKSTEP_QOS``, ``REALTIME_INPUT_QOS``, ``TF_STATIC_QOS``: the rclpy profiles of
    :data:`LOCKSTEP`, :data:`REALTIME_INPUT` and :data:`TF_STATIC`, imported lazily."""
    if name in _ROS_PROFILES:
        return ros_profile(_ROS_PROFILES[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
