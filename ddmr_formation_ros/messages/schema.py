"""The per-step messages: each one's CDR fields declared once, and its mapping to core values.

Every encoder packs with its declaration's compiled layout (:meth:`.cdr.Message.layout`, one
``struct.Struct`` per shape); every decoder reads with the declaration (:meth:`.cdr.Message.read`)
and then maps the fields to core values. The bag reader's vectorized decoder reads the same
declarations (:mod:`.columns`). Field mapping: docs/interfaces.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from ..core.types import WHEEL_JOINTS, Pose2D, SlotReference, WheelState
from .cdr import (
    NS,
    Count,
    Doubles,
    DoubleSeq,
    Message,
    Repeat,
    Text,
    Texts,
    Time,
    WireError,
    check_values,
    numbered,
    yaw_quaternion,
)

WORLD_FRAME = "world"
"""Fixed frame of every pose, reference and marker."""

FORMATION_FRAME = "formation"
"""Child frame of the virtual structure's state."""


def base_link(robot: str) -> str:
    """Return the body frame of ``robot`` (e.g. ``'robot2/base_link'``), no leading slash."""
    return f"{robot.strip('/')}/base_link"


def _pose_leaves(prefix: str, position: str = "position", orientation: str = "orientation"
                 ) -> tuple[str, ...]:
    """x, y, z of a position then x, y, z, w of a quaternion (a Pose or a Transform)."""
    return (*(f"{prefix}{position}.{c}" for c in "xyz"),
            *(f"{prefix}{orientation}.{c}" for c in "xyzw"))


def _twist_leaves(prefix: str) -> tuple[str, ...]:
    return (*(f"{prefix}linear.{c}" for c in "xyz"), *(f"{prefix}angular.{c}" for c in "xyz"))


def _planar(leaves: tuple[str, ...], *which: int) -> tuple[str, ...]:
    return tuple(leaves[i] for i in which)


HEADER = (Time("header.stamp"), Text("header.frame_id"))

# -------------------------------------------------------------------------------- Odometry
_POSE = _pose_leaves("pose.")
_TWIST = _twist_leaves("twist.")
ODOMETRY = Message("nav_msgs/msg/Odometry", "Odometry", (
    *HEADER,
    Text("child_frame_id"),
    Doubles("pose.pose", _POSE, _planar(_POSE, 0, 1, 3, 4, 5, 6), ("pose.orientation", 3)),
    Doubles("pose.covariance", numbered("pose.covariance", 36)),
    Doubles("twist.twist", _TWIST, _planar(_TWIST, 0, 5)),
    Doubles("twist.covariance", numbered("twist.covariance", 36)),
))
"""nav_msgs/Odometry: pose of A in the header frame (z = 0, yaw as quaternion about z), twist
in the child frame: linear.x = v (m/s), angular.z = omega (rad/s); covariances as given."""

Covariance = tuple[float, ...]
"""A row-major 6x6 covariance (36 values) over (x, y, z, rotation about x, y, z)."""

ZERO_COVARIANCE: Covariance = (0.0,) * 36


def diagonal_covariance(diagonal: tuple[float, float, float, float, float, float]) -> Covariance:
    """The 36 values of the 6x6 covariance with this diagonal, zero elsewhere."""
    out = [0.0] * 36
    for i, value in enumerate(diagonal):
        out[7 * i] = float(value)
    return tuple(out)


def encode_odometry(
    stamp: int,
    child_frame: str,
    pose: Pose2D,
    frame: str = WORLD_FRAME,
    pose_covariance: Covariance = ZERO_COVARIANCE,
    twist_covariance: Covariance = ZERO_COVARIANCE,
) -> bytes:
    """nav_msgs/Odometry (:data:`ODOMETRY`) of ``pose`` at ``stamp`` (ns) in ``frame``; the
    covariances as given (36 values each, m^2, rad^2, (m/s)^2, (rad/s)^2; zero by default)."""
    sec, nsec = divmod(stamp, NS)
    qz, qw = yaw_quaternion(pose.yaw)
    return ODOMETRY.layout((frame, child_frame)).pack(
        sec, nsec, pose.x, pose.y, 0.0, 0.0, 0.0, qz, qw, *pose_covariance,
        pose.v, 0.0, 0.0, 0.0, 0.0, pose.omega, *twist_covariance,
    )


def decode_odometry(data: bytes) -> tuple[int, Pose2D]:
    """(stamp ns, Pose2D) of a serialized nav_msgs/Odometry; WireError naming a bad field."""
    rec = ODOMETRY.read(data)
    pose, twist = rec.doubles["pose.pose"], rec.doubles["twist.twist"]
    yaw = rec.yaws["pose.orientation"]
    return rec.times["header.stamp"], Pose2D(pose[0], pose[1], yaw, twist[0], twist[5])


# ------------------------------------------------------------------------------ JointState
def _wheel_names(names: list[str], what: str) -> None:
    if len(names) != 2 or set(names) != set(WHEEL_JOINTS):
        raise WireError(
            f"{what}: field 'name' must be exactly {list(WHEEL_JOINTS)} (any order), got {names}"
        )


JOINT_STATE = Message("sensor_msgs/msg/JointState", "JointState", (
    *HEADER,
    Texts("name", check=_wheel_names),
    DoubleSeq("position"),
    DoubleSeq("velocity"),
    DoubleSeq("effort"),
))
"""sensor_msgs/JointState of the wheels WHEEL_JOINTS (any order, mapped by name): joint_states
(angle rad, speed rad/s, applied effort N m) and wheel_torque_cmd (effort = torques N m;
velocity = the controller's wheel-speed reference eta_d rad/s, or empty; no position)."""

TORQUE_COMMAND = "wheel torque command"
"""What errors call a wheel_torque_cmd (a JointState)."""


def wheel_order(names: Sequence[str]) -> tuple[int, int]:
    """Indexes of the right and left wheel in checked joint names."""
    return (0, 1) if names[0] == WHEEL_JOINTS[0] else (1, 0)


def encode_joint_state(stamp: int, wheels: WheelState) -> bytes:
    """joint_states: angle (rad), speed (rad/s), applied effort (N m) of [right, left]; empty
    frame."""
    sec, nsec = divmod(stamp, NS)
    return JOINT_STATE.layout(("", WHEEL_JOINTS, 2, 2, 2)).pack(
        sec, nsec, wheels.angle_r, wheels.angle_l, wheels.speed_r, wheels.speed_l,
        wheels.effort_r, wheels.effort_l,
    )


def encode_torque_command(
    stamp: int, tau_r: float, tau_l: float, speed_ref: tuple[float, float] | None = None
) -> bytes:
    """wheel_torque_cmd: effort = [tau_r, tau_l] (N m); velocity = ``speed_ref``, the
    controller's wheel-speed reference eta_d = [right, left] (rad/s), when given (empty
    otherwise); no position. The plant reads only the effort."""
    sec, nsec = divmod(stamp, NS)
    if speed_ref is None:
        return JOINT_STATE.layout(("", WHEEL_JOINTS, 0, 0, 2)).pack(sec, nsec, tau_r, tau_l)
    return JOINT_STATE.layout(("", WHEEL_JOINTS, 0, 2, 2)).pack(
        sec, nsec, *speed_ref, tau_r, tau_l
    )


def pair(what: str, field: str, values: tuple[float, ...], order: tuple[int, int]
         ) -> tuple[float, float]:
    """``values`` as (right, left) after checking there are 2 and they are finite."""
    if len(values) != 2:
        raise WireError(f"{what}: field '{field}' must have 2 values (one per wheel), "
                        f"got {len(values)}")
    a, b = values[order[0]], values[order[1]]
    if not (math.isfinite(a) and math.isfinite(b)):
        raise WireError(f"{what}: field '{field}' is not finite: [{a}, {b}] (right, left)")
    return a, b


def decode_joint_state(data: bytes) -> tuple[int, WheelState]:
    """(stamp ns, WheelState) of a serialized joint_states message, mapped by joint name."""
    what = JOINT_STATE.what
    rec = JOINT_STATE.read(data)
    order, d = wheel_order(rec.shape[1]), rec.doubles
    ar, al = pair(what, "position", d["position"], order)
    sr, sl = pair(what, "velocity", d["velocity"], order)
    er, el = pair(what, "effort", d["effort"], order)
    return rec.times["header.stamp"], WheelState(ar, al, sr, sl, er, el)


def decode_torque_command(data: bytes) -> tuple[int, tuple[float, float]]:
    """(stamp ns, (tau_r, tau_l) N m) of a serialized wheel_torque_cmd, mapped by joint name."""
    rec = JOINT_STATE.read(data, TORQUE_COMMAND)
    order = wheel_order(rec.shape[1])
    return rec.times["header.stamp"], pair(TORQUE_COMMAND, "effort", rec.doubles["effort"], order)


def decode_speed_reference(data: bytes) -> tuple[int, tuple[float, float] | None]:
    """(stamp ns, eta_d = (right, left) rad/s) of a serialized wheel_torque_cmd: the
    controller's wheel-speed reference in its velocity, mapped by joint name; None when the
    velocity is empty (a controller that does not publish it). WireError: bad joint names, or a
    velocity that is not two finite values."""
    rec = JOINT_STATE.read(data, TORQUE_COMMAND)
    vel = rec.doubles["velocity"]
    eta = pair(TORQUE_COMMAND, "velocity", vel, wheel_order(rec.shape[1])) if vel else None
    return rec.times["header.stamp"], eta


# -------------------------------------------------------------------- MultiDOFJointTrajectory
_TRANSFORM = _pose_leaves("transforms[0].", "translation", "rotation")
_VELOCITY = _twist_leaves("velocities[0].")
_ACCELERATION = _twist_leaves("accelerations[0].")
TRAJECTORY = Message("trajectory_msgs/msg/MultiDOFJointTrajectory", "reference", (
    *HEADER,
    Texts("joint_names", limit=2**32, exactly=1, item="joint"),
    Count("points"),
    Count("points[0].transforms"),
    Doubles("points[0].transforms[0]", _TRANSFORM, _planar(_TRANSFORM, 0, 1, 3, 4, 5, 6),
            ("transforms[0].rotation", 3)),
    Count("points[0].velocities"),
    Doubles("points[0].velocities[0]", _VELOCITY, _planar(_VELOCITY, 0, 1, 5)),
    Count("points[0].accelerations"),
    Doubles("points[0].accelerations[0]", _ACCELERATION, _planar(_ACCELERATION, 0, 1, 5)),
    Time("points[0].time_from_start"),
))
"""trajectory_msgs/MultiDOFJointTrajectory ``reference``: one joint and one point, frame world:
transforms[0] = slot position (m) and yaw theta; velocities[0] = (vx, vy) m/s, angular.z =
omega; accelerations[0] = (ax, ay) m/s^2, angular.z = alpha; time_from_start 0."""


def encode_reference(stamp: int, joint: str, ref: SlotReference) -> bytes:
    """The ``reference`` (:data:`TRAJECTORY`) of ``joint`` at ``stamp`` (ns)."""
    sec, nsec = divmod(stamp, NS)
    qz, qw = yaw_quaternion(ref.theta)
    return TRAJECTORY.layout((WORLD_FRAME, (joint,))).pack(
        sec, nsec, ref.x, ref.y, 0.0, 0.0, 0.0, qz, qw,
        ref.vx, ref.vy, 0.0, 0.0, 0.0, ref.omega,
        ref.ax, ref.ay, 0.0, 0.0, 0.0, ref.alpha, 0, 0,
    )


def decode_reference(data: bytes, joint: str | None = None) -> tuple[int, SlotReference]:
    """(stamp ns, SlotReference) of a serialized reference; ``joint``: the joint it must name."""
    checks = None
    if joint is not None:
        def expect(names: list[str], what: str) -> None:
            if names[0] != joint:
                raise WireError(f"{what}: field 'joint_names' is {names}, expected ['{joint}']")

        checks = {"joint_names": expect}
    rec = TRAJECTORY.read(data, checks=checks)
    d = rec.doubles
    tf, vel = d["points[0].transforms[0]"], d["points[0].velocities[0]"]
    acc = d["points[0].accelerations[0]"]
    theta = rec.yaws["transforms[0].rotation"]
    return rec.times["header.stamp"], SlotReference(tf[0], tf[1], theta, vel[0], vel[1], vel[5],
                                                    acc[0], acc[1], acc[5])


# ------------------------------------------------------------- Clock, TimeReference, Vector3
CLOCK = Message("rosgraph_msgs/msg/Clock", "Clock", (Time("clock"),))
"""rosgraph_msgs/Clock = stamp (ns)."""

TIME_REFERENCE = Message("sensor_msgs/msg/TimeReference", "TimeReference",
                         (*HEADER, Time("time_ref"), Text("source")))
"""sensor_msgs/TimeReference: header.stamp, time_ref (both ns), source; empty frame."""

_VECTOR = tuple(f"vector.{c}" for c in "xyz")
VECTOR3_STAMPED = Message("geometry_msgs/msg/Vector3Stamped", "Vector3Stamped",
                          (*HEADER, Doubles("vector", _VECTOR, _VECTOR)))
"""geometry_msgs/Vector3Stamped: header and vector (x, y, z), in the units of what it carries
(tracking_error: e_x, e_y in m, heading error in rad; frame world)."""


def encode_clock(stamp: int) -> bytes:
    """/clock at ``stamp`` (ns)."""
    return CLOCK.layout(()).pack(*divmod(stamp, NS))


def encode_time_reference(stamp: int, time_ref: int, source: str) -> bytes:
    """sensor_msgs/TimeReference: header.stamp = stamp, time_ref (both ns), source."""
    return TIME_REFERENCE.layout(("", source)).pack(*divmod(stamp, NS), *divmod(time_ref, NS))


def encode_vector3_stamped(stamp: int, x: float, y: float, z: float,
                           frame: str = WORLD_FRAME) -> bytes:
    """geometry_msgs/Vector3Stamped at ``stamp`` (ns) in ``frame``."""
    return VECTOR3_STAMPED.layout((frame,)).pack(*divmod(stamp, NS), x, y, z)


def decode_vector3_stamped(data: bytes) -> tuple[int, str, tuple[float, float, float]]:
    """(stamp ns, frame, (x, y, z)) of a serialized Vector3Stamped; WireError naming a field."""
    rec = VECTOR3_STAMPED.read(data)
    x, y, z = rec.doubles["vector"]
    return rec.times["header.stamp"], rec.shape[0], (x, y, z)


# ------------------------------------------------------------------------------- TFMessage
class FrameTransform(NamedTuple):
    """One geometry_msgs/TransformStamped: where frame ``child`` is in frame ``parent`` at
    ``stamp`` (int ns): translation (x, y, z) in m, rotation by ``yaw`` (rad) about z."""

    stamp: int
    parent: str
    child: str
    x: float
    y: float
    z: float
    yaw: float


_TF = _pose_leaves("transform.", "translation", "rotation")
TF_MESSAGE = Message("tf2_msgs/msg/TFMessage", "TFMessage", (
    Repeat("transforms", (
        *HEADER, Text("child_frame_id"),
        Doubles("transform", _TF, _TF, ("transform.rotation", 3)),
    )),
))
"""tf2_msgs/TFMessage: transforms, each with its own stamp, rotations about z only."""


def encode_tf(transforms: Sequence[FrameTransform]) -> bytes:
    """tf2_msgs/TFMessage of these transforms, in this order."""
    lay = TF_MESSAGE.layout((tuple((t.parent, t.child) for t in transforms),))
    values: list = []
    for t in transforms:
        values += (*divmod(t.stamp, NS), t.x, t.y, t.z, 0.0, 0.0, *yaw_quaternion(t.yaw))
    return lay.pack(*values)


def decode_tf(data: bytes) -> list[FrameTransform]:
    """The transforms of a serialized tf2_msgs/TFMessage (the yaw of each rotation)."""
    rec = TF_MESSAGE.read(data)
    out = []
    for i, (parent, child) in enumerate(rec.shape[0]):
        at = f"transforms[{i}]."
        x, y, z = rec.doubles[at + "transform"][:3]
        out.append(FrameTransform(rec.times[at + "header.stamp"], parent, child, x, y, z,
                                  rec.yaws[at + "transform.rotation"]))
    return out


# ------------------------------------------------------------------------------ round trip
class WireLink:
    """The round trip of a value through its message: what a subscriber decodes.

    ``simulate`` passes it to the TeamStepper so that the controllers see exactly the numbers
    they see in the graph (a yaw carried as a quaternion comes back rounded in its last bits).

    Only the yaw changes on the way: every other value travels as a double, unchanged. So the
    link computes just that, with the encoders' quaternion and the declarations' value checks,
    in the decoders' order: the same numbers (and the same WireError for a non-finite value)
    as encode_odometry then decode_odometry (likewise for references), without building and
    parsing the bytes, which cost more than the controller (simulate's hot path).
    """

    def pose(self, pose: Pose2D) -> Pose2D:
        """An odometry pose after encode_odometry then decode_odometry."""
        qz, qw = yaw_quaternion(pose.yaw)
        x, y, v, om = float(pose.x), float(pose.y), float(pose.v), float(pose.omega)
        yaws = check_values(ODOMETRY.what, ODOMETRY.fields, {
            "pose.pose": (x, y, 0.0, 0.0, 0.0, qz, qw),
            "twist.twist": (v, 0.0, 0.0, 0.0, 0.0, om),
        })
        return Pose2D(x, y, yaws["pose.orientation"], v, om)

    def reference(self, ref: SlotReference) -> SlotReference:
        """A slot reference after encode_reference then decode_reference."""
        qz, qw = yaw_quaternion(ref.theta)
        x, y, vx, vy = float(ref.x), float(ref.y), float(ref.vx), float(ref.vy)
        om, ax, ay, al = float(ref.omega), float(ref.ax), float(ref.ay), float(ref.alpha)
        yaws = check_values(TRAJECTORY.what, TRAJECTORY.fields, {
            "points[0].transforms[0]": (x, y, 0.0, 0.0, 0.0, qz, qw),
            "points[0].velocities[0]": (vx, vy, 0.0, 0.0, 0.0, om),
            "points[0].accelerations[0]": (ax, ay, 0.0, 0.0, 0.0, al),
        })
        return SlotReference(x, y, yaws["transforms[0].rotation"], vx, vy, om, ax, ay, al)
