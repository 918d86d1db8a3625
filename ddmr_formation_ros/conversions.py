"""The per-step messages as rclpy message objects, for tools and tests.

Each builder deserializes the bytes of its :mod:`ddmr_formation_ros.messages` encoder, where
every field is mapped (docs/interfaces.md, Topics); reading goes through the decoders there.

Conventions:

* stamps are integer nanoseconds (``stamp_ns``); ``builtin_interfaces/Time`` carries them as
  ``sec`` + ``nanosec`` without any float rounding;
* lengths in m, angles in rad, speeds in m/s and rad/s, torques in N m, frame ``world``;
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ddmr_formation_ros import messages
from ddmr_formation_ros.core.types import Pose2D, SlotReference, WheelState
from ddmr_formation_ros.messages import FORMATION_FRAME, base_link

_NS_PER_S = 1_000_000_000

__all__ = [
    "base_link",
    "clock",
    "formation_progress",
    "formation_state",
    "joint_state",
    "odometry",
    "reference",
    "serialize",
    "stamp_ns",
    "time_msg",
    "torque_command",
]


# ---------------------------------------------------------------------------- serialization


def serialize(msg: Any) -> bytes:
    """Serialize an rclpy message to canonical CDR: deterministic, as a recorder receives it.

    ``rclpy.serialization.serialize_message`` leaves whatever was in its buffer in padding
    bytes and may append stray bytes (after a JointState with empty sequences), so two equal
    messages may serialize differently. Here the bytes are rewritten by rosbags' serializer
    (padding zero) and padded to a multiple of 4 with zeros, as the DDS payload is. Used off
    the hot path (markers); the per-step messages come from :mod:`ddmr_formation_ros.messages`.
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
    (The field mapping lives in :mod:`ddmr_formation_ros.messages.schema`.)
    """
    return deserialize_message(messages.encode_odometry(stamp_ns, base_link(robot), pose), Odometry)


# ---------------------------------------------------------------------------------- wheels


def joint_state(stamp_ns: int, wheels: WheelState) -> JointState:
    """Build ``joint_states`` at ``stamp_ns`` (int ns): joints WHEEL_JOINTS = [right, left].

    position = wheel angles (rad), velocity = wheel speeds (rad/s), effort = applied torques
    (N m). The header frame is empty, as for any JointState.
    """
    return deserialize_message(messages.encode_joint_state(stamp_ns, wheels), JointState)


def torque_command(stamp_ns: int, tau_r: float, tau_l: float) -> JointState:
    """Build ``wheel_torque_cmd`` at ``stamp_ns`` (int ns): effort = [tau_r, tau_l] (N m).

    Joint names WHEEL_JOINTS; position and velocity stay empty.
    """
    return deserialize_message(messages.encode_torque_command(stamp_ns, tau_r, tau_l), JointState)


# ------------------------------------------------------------------------------- references


def reference(stamp_ns: int, robot: str, ref: SlotReference) -> MultiDOFJointTrajectory:
    """Build ``reference`` for ``robot`` at ``stamp_ns`` (int ns) from its slot's desired motion.

    One joint ``<robot>/base_link`` and one point with time_from_start 0, frame ``world``:
    transforms[0] = (x, y, 0) m and yaw theta (rad); velocities[0] = (vx, vy, 0) m/s and
    angular.z = omega (rad/s); accelerations[0] = (ax, ay, 0) m/s^2 and angular.z = alpha
    (rad/s^2).
    """
    data = messages.encode_reference(stamp_ns, base_link(robot), ref)
    return deserialize_message(data, MultiDOFJointTrajectory)


# ------------------------------------------------------------------------------- graph-wide


def clock(stamp_ns: int) -> Clock:
    """Build ``/clock`` at ``stamp_ns`` (int ns)."""
    return deserialize_message(messages.encode_clock(stamp_ns), Clock)


def formation_state(
    stamp_ns: int, x: float, y: float, psi: float, vx: float, vy: float, psi_dot: float
) -> Odometry:
    """Build the virtual structure's state at ``stamp_ns`` (int ns).

    Frame ``world``, child ``formation``: pose (x, y) m and heading psi (rad); twist in the
    structure's own frame, which points along its velocity: ``linear.x`` = speed (m/s),
    ``angular.z`` = psi_dot (rad/s).
    """
    pose = Pose2D(x, y, psi, math.hypot(vx, vy), psi_dot)
    return deserialize_message(messages.encode_odometry(stamp_ns, FORMATION_FRAME, pose), Odometry)


def formation_progress(stamp_ns: int, s: float) -> TimeReference:
    """Build the structure's own time s (s) at sim time ``stamp_ns`` as ``TimeReference``.

    header.stamp = t_k, time_ref = s (to the nanosecond), source ``virtual_structure``.
    Without formation feedback s = t; with it s falls behind t while the formation waits.
    """
    data = messages.encode_time_reference(stamp_ns, round(s * _NS_PER_S), "virtual_structure")
    return deserialize_message(data, TimeReference)
