"""The one mapping between core values and ROS 2 messages.

Nodes, the offline simulation and the bag tools all build and read messages through this
module (the markers: :mod:`ddmr_formation_ros.markers`), so that every field is mapped
exactly once (docs/interfaces.md, Topics).

Conventions:

* stamps are integer nanoseconds (``stamp_ns``); ``builtin_interfaces/Time`` carries them as
  ``sec`` + ``nanosec`` without any float rounding;
* lengths in m, angles in rad, speeds in m/s and rad/s, torques in N m, frame ``world``;
* builders run every control step for every robot, so they construct each message once and
  set leaf fields on the default-constructed children (an rclpy constructor builds every child
  eagerly, so passing children as keyword arguments would build them twice);
* readers validate what they return and raise :class:`ValueError` with a one-line message that
  names the offending field.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ddmr_formation_ros import wire
from ddmr_formation_ros.core.types import WHEEL_JOINTS, Pose2D, SlotReference, WheelState
from ddmr_formation_ros.wire import FORMATION_FRAME, WORLD_FRAME, base_link

_NS_PER_S = 1_000_000_000
_WHEEL_NAMES = list(WHEEL_JOINTS)
_isfinite = math.isfinite
_U32 = struct.Struct("<I")

__all__ = [
    "FORMATION_FRAME",
    "WORLD_FRAME",
    "base_link",
    "clock",
    "formation_progress",
    "formation_state",
    "joint_state",
    "odometry",
    "pose_from_odometry",
    "reference",
    "serialize",
    "slot_from_reference",
    "stamp_ns",
    "time_msg",
    "torque_command",
    "torques_from_command",
    "wheels_from_joint_state",
    "yaw_from_quaternion",
]


# ---------------------------------------------------------------------------- serialization


def serialize(msg: Any) -> bytes:
    """Serialize an rclpy message to canonical CDR: deterministic, as a recorder receives it.

    ``rclpy.serialization.serialize_message`` leaves whatever was in its buffer in padding
    bytes and may append stray bytes (after a JointState with empty sequences), so two equal
    messages may serialize differently. Here the bytes are rewritten by rosbags' serializer
    (padding zero) and padded to a multiple of 4 with zeros, as the DDS payload is. Used off
    the hot path (markers); the per-step messages come from :mod:`ddmr_formation_ros.wire`.
    """
    name = _type_name(type(msg))
    store = _rosbags_typestore()
    raw = serialize_message(msg)
    msgdef = store.get_msgdef(name)
    # Parse without rosbags' size check: rclpy's stray trailing bytes are dropped here.
    value = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, store)[0]
    data = bytes(store.serialize_cdr(value, name))
    return data + b"\x00" * (-len(data) % 4)


def _type_name(cls: type) -> str:
    """'visualization_msgs/msg/MarkerArray' of an rclpy message class."""
    package = cls.__module__.split(".")[0]
    return f"{package}/msg/{cls.__name__}"


_TYPESTORE: Any = None


def _rosbags_typestore() -> Any:
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def time_msg(stamp_ns: int) -> Time:
    """Return ``builtin_interfaces/Time`` for ``stamp_ns`` (int ns); exact, no float rounding."""
    msg = Time()
    msg.sec, msg.nanosec = divmod(stamp_ns, _NS_PER_S)
    return msg


def stamp_ns(msg_time: Time) -> int:
    """Return the integer nanoseconds carried by a ``builtin_interfaces/Time``."""
    return msg_time.sec * _NS_PER_S + msg_time.nanosec


def _set_stamp(header_stamp: Time, ns: int) -> None:
    """Write ``ns`` (int ns) into an existing Time message in place."""
    header_stamp.sec, header_stamp.nanosec = divmod(ns, _NS_PER_S)


# ------------------------------------------------------------------------------ state and odom


def odometry(stamp_ns: int, robot: str, pose: Pose2D) -> Odometry:
    """Build the ``ground_truth`` / ``odom`` message of ``robot`` at ``stamp_ns`` (int ns).

    Pose of the axle midpoint in frame ``world`` (z = 0, orientation = yaw about z); twist in
    the child frame ``<robot>/base_link``: ``linear.x`` = v (m/s), ``angular.z`` = omega (rad/s).
    Covariances zero, as the ground truth has them (the odom's: ``protocol.odom_covariance``).
    (The field mapping lives in :mod:`ddmr_formation_ros.wire`.)
    """
    return deserialize_message(wire.encode_odometry(stamp_ns, base_link(robot), pose), Odometry)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rad, in [-pi, pi]) of a quaternion (any norm)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def pose_from_odometry(msg: Odometry) -> Pose2D:
    """Read x, y (m), yaw (rad, from the quaternion), v (m/s), omega (rad/s) from Odometry.

    Raises:
        ValueError: a field is not finite or the orientation is a zero quaternion.
    """
    p = msg.pose.pose
    q = p.orientation
    twist = msg.twist.twist
    values = (p.position.x, p.position.y, q.x, q.y, q.z, q.w, twist.linear.x, twist.angular.z)
    if not all(map(_isfinite, values)):
        names = (
            "pose.position.x",
            "pose.position.y",
            "pose.orientation.x",
            "pose.orientation.y",
            "pose.orientation.z",
            "pose.orientation.w",
            "twist.linear.x",
            "twist.angular.z",
        )
        bad = next(n for n, v in zip(names, values, strict=True) if not _isfinite(v))
        raise ValueError(f"Odometry: field '{bad}' is not finite")
    if q.x == 0.0 and q.y == 0.0 and q.z == 0.0 and q.w == 0.0:
        raise ValueError("Odometry: field 'pose.orientation' is a zero quaternion")
    return Pose2D(
        x=p.position.x,
        y=p.position.y,
        yaw=yaw_from_quaternion(q.x, q.y, q.z, q.w),
        v=twist.linear.x,
        omega=twist.angular.z,
    )


# ---------------------------------------------------------------------------------- wheels


def joint_state(stamp_ns: int, wheels: WheelState) -> JointState:
    """Build ``joint_states`` at ``stamp_ns`` (int ns): joints WHEEL_JOINTS = [right, left].

    position = wheel angles (rad), velocity = wheel speeds (rad/s), effort = applied torques
    (N m). The header frame is empty, as for any JointState.
    """
    return deserialize_message(wire.encode_joint_state(stamp_ns, wheels), JointState)


def _wheel_order(what: str, names: Sequence[str]) -> tuple[int, int]:
    """Return the indices of the right and left wheel in ``names`` or raise ValueError."""
    if len(names) != 2 or set(names) != set(WHEEL_JOINTS):
        raise ValueError(
            f"{what}: field 'name' must be exactly {list(WHEEL_JOINTS)} (any order), "
            f"got {list(names)}"
        )
    return (0, 1) if names[0] == WHEEL_JOINTS[0] else (1, 0)


def _pair(
    what: str, field: str, values: Sequence[float], order: tuple[int, int]
) -> tuple[float, float]:
    """Return ``values`` as (right, left) after checking length 2 and finiteness."""
    if len(values) != 2:
        raise ValueError(
            f"{what}: field '{field}' must have 2 values (one per wheel), got {len(values)}"
        )
    right, left = float(values[order[0]]), float(values[order[1]])
    if not (_isfinite(right) and _isfinite(left)):
        raise ValueError(f"{what}: field '{field}' is not finite: [{right}, {left}] (right, left)")
    return right, left


def wheels_from_joint_state(msg: JointState) -> WheelState:
    """Read a ``joint_states`` message into a WheelState (rad, rad/s, N m), mapped by name.

    Raises:
        ValueError: wrong joint names, a field without exactly one value per wheel, or a value
            that is not finite; the message names the field.
    """
    order = _wheel_order("JointState", msg.name)
    angle_r, angle_l = _pair("JointState", "position", msg.position, order)
    speed_r, speed_l = _pair("JointState", "velocity", msg.velocity, order)
    effort_r, effort_l = _pair("JointState", "effort", msg.effort, order)
    return WheelState(angle_r, angle_l, speed_r, speed_l, effort_r, effort_l)


def torque_command(stamp_ns: int, tau_r: float, tau_l: float) -> JointState:
    """Build ``wheel_torque_cmd`` at ``stamp_ns`` (int ns): effort = [tau_r, tau_l] (N m).

    Joint names WHEEL_JOINTS; position and velocity stay empty.
    """
    return deserialize_message(wire.encode_torque_command(stamp_ns, tau_r, tau_l), JointState)


def torques_from_command(msg: JointState) -> tuple[float, float]:
    """Read (tau_r, tau_l) in N m from a ``wheel_torque_cmd`` message, mapped by joint name.

    Position and velocity are ignored (they are normally empty).

    Raises:
        ValueError: wrong joint names, effort without two values, or a non-finite torque.
    """
    order = _wheel_order("wheel torque command", msg.name)
    return _pair("wheel torque command", "effort", msg.effort, order)


# ------------------------------------------------------------------------------- references


def reference(stamp_ns: int, robot: str, ref: SlotReference) -> MultiDOFJointTrajectory:
    """Build ``reference`` for ``robot`` at ``stamp_ns`` (int ns) from its slot's desired motion.

    One joint ``<robot>/base_link`` and one point with time_from_start 0, frame ``world``:
    transforms[0] = (x, y, 0) m and yaw theta (rad); velocities[0] = (vx, vy, 0) m/s and
    angular.z = omega (rad/s); accelerations[0] = (ax, ay, 0) m/s^2 and angular.z = alpha
    (rad/s^2).
    """
    data = wire.encode_reference(stamp_ns, base_link(robot), ref)
    return deserialize_message(data, MultiDOFJointTrajectory)


def slot_from_reference(msg: MultiDOFJointTrajectory, robot: str | None = None) -> SlotReference:
    """Read the SlotReference carried by a ``reference`` message (first point, first joint).

    Args:
        msg: the message.
        robot: when given, joint_names[0] must be ``<robot>/base_link``.

    Raises:
        ValueError: missing joint, point, transform, velocity or acceleration, a wrong joint
            name, a zero rotation quaternion or a non-finite value; the message names the field.
    """
    what = "reference"
    if len(msg.joint_names) != 1:
        raise ValueError(
            f"{what}: field 'joint_names' must hold one joint, got {list(msg.joint_names)}"
        )
    if robot is not None and msg.joint_names[0] != base_link(robot):
        raise ValueError(
            f"{what}: field 'joint_names' is {list(msg.joint_names)}, "
            f"expected ['{base_link(robot)}']"
        )
    if len(msg.points) < 1:
        raise ValueError(f"{what}: field 'points' is empty")
    point = msg.points[0]
    for field in ("transforms", "velocities", "accelerations"):
        if len(getattr(point, field)) < 1:
            raise ValueError(f"{what}: field 'points[0].{field}' is empty")
    transform = point.transforms[0]
    velocity = point.velocities[0]
    acceleration = point.accelerations[0]
    t, q = transform.translation, transform.rotation
    values = {
        "points[0].transforms[0].translation.x": t.x,
        "points[0].transforms[0].translation.y": t.y,
        "points[0].transforms[0].rotation.x": q.x,
        "points[0].transforms[0].rotation.y": q.y,
        "points[0].transforms[0].rotation.z": q.z,
        "points[0].transforms[0].rotation.w": q.w,
        "points[0].velocities[0].linear.x": velocity.linear.x,
        "points[0].velocities[0].linear.y": velocity.linear.y,
        "points[0].velocities[0].angular.z": velocity.angular.z,
        "points[0].accelerations[0].linear.x": acceleration.linear.x,
        "points[0].accelerations[0].linear.y": acceleration.linear.y,
        "points[0].accelerations[0].angular.z": acceleration.angular.z,
    }
    for field, value in values.items():
        if not _isfinite(value):
            raise ValueError(f"{what}: field '{field}' is not finite")
    if q.x == 0.0 and q.y == 0.0 and q.z == 0.0 and q.w == 0.0:
        raise ValueError(f"{what}: field 'points[0].transforms[0].rotation' is a zero quaternion")
    return SlotReference(
        x=t.x,
        y=t.y,
        theta=yaw_from_quaternion(q.x, q.y, q.z, q.w),
        vx=velocity.linear.x,
        vy=velocity.linear.y,
        omega=velocity.angular.z,
        ax=acceleration.linear.x,
        ay=acceleration.linear.y,
        alpha=acceleration.angular.z,
    )


# ------------------------------------------------------------------------------- graph-wide


def clock(stamp_ns: int) -> Clock:
    """Build ``/clock`` at ``stamp_ns`` (int ns)."""
    return deserialize_message(wire.encode_clock(stamp_ns), Clock)


def formation_state(
    stamp_ns: int, x: float, y: float, psi: float, vx: float, vy: float, psi_dot: float
) -> Odometry:
    """Build the virtual structure's state at ``stamp_ns`` (int ns).

    Frame ``world``, child ``formation``: pose (x, y) m and heading psi (rad); twist in the
    structure's own frame, which points along its velocity: ``linear.x`` = speed (m/s),
    ``angular.z`` = psi_dot (rad/s).
    """
    pose = Pose2D(x, y, psi, math.hypot(vx, vy), psi_dot)
    return deserialize_message(wire.encode_odometry(stamp_ns, FORMATION_FRAME, pose), Odometry)


def formation_progress(stamp_ns: int, s: float) -> TimeReference:
    """Build the structure's own time s (s) at sim time ``stamp_ns`` as ``TimeReference``.

    header.stamp = t_k, time_ref = s (to the nanosecond), source ``virtual_structure``.
    Without formation feedback s = t; with it s falls behind t while the formation waits.
    """
    data = wire.encode_time_reference(stamp_ns, round(s * _NS_PER_S), "virtual_structure")
    return deserialize_message(data, TimeReference)
