"""The per-step messages against rclpy's and rosbags' own deserialization (no DDS): what the
schema's encoders write is the message rclpy and rosbags read, and the decoders read back the
values; the rclpy builders of ddmr_formation_ros.conversions are those messages."""

from __future__ import annotations

import math
from array import array

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ddmr_formation_ros import conversions as conv
from ddmr_formation_ros import messages
from ddmr_formation_ros.core.types import WHEEL_JOINTS, Pose2D, SlotReference, WheelState

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)
STORE = get_typestore(Stores.ROS2_JAZZY)


def wrapped(a: float) -> float:
    """Angle a wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def same_angle(a: float, b: float) -> bool:
    """True when a and b are the same direction within 1e-9 rad."""
    return abs(wrapped(a - b)) < 1e-9


def rosbags(data: bytes, msgtype: str):
    """The message rosbags reads from ``data`` (strict: no byte left over but padding)."""
    msgdef = STORE.get_msgdef(msgtype)
    value, end = msgdef.deserialize_cdr_le(data[4:], 0, msgdef.cls, STORE)
    assert len(data) - 4 - end < 4
    return value


def rclpy_bytes(msg) -> bytes:
    """rclpy's own serialization of an rclpy message (what another node would send)."""
    return serialize_message(msg)


@given(stamps)
def test_time_round_trip_is_exact(ns: int) -> None:
    msg = conv.time_msg(ns)
    assert 0 <= msg.nanosec < 1_000_000_000
    assert conv.stamp_ns(msg) == ns


@settings(max_examples=200)
@given(stamps, finite, finite, angles, finite, finite)
def test_odometry_round_trip(
    ns: int, x: float, y: float, yaw: float, v: float, omega: float
) -> None:
    data = messages.encode_odometry(ns, "robot2/base_link", Pose2D(x, y, yaw, v, omega))
    stamp, pose = messages.decode_odometry(data)
    assert stamp == ns
    assert (pose.x, pose.y, pose.v, pose.omega) == (x, y, v, omega)
    assert same_angle(pose.yaw, yaw)
    msg = deserialize_message(data, Odometry)
    assert msg == conv.odometry(ns, "robot2", Pose2D(x, y, yaw, v, omega))
    bag = rosbags(data, "nav_msgs/msg/Odometry")
    for m in (msg, bag):
        assert m.header.frame_id == "world"
        assert m.child_frame_id == "robot2/base_link"
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == ns
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == (pose.x, pose.y)
        assert m.pose.pose.position.z == 0.0
        assert m.twist.twist.linear.y == 0.0
        q = m.pose.pose.orientation
        assert math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y**2 + q.z**2)) == pose.yaw
        assert (m.twist.twist.linear.x, m.twist.twist.angular.z) == (v, omega)
    assert messages.decode_odometry(rclpy_bytes(msg)) == (stamp, pose)


@settings(max_examples=200)
@given(stamps, st.lists(finite, min_size=6, max_size=6))
def test_joint_state_round_trip(ns: int, values: list[float]) -> None:
    wheels = WheelState(*values)
    data = messages.encode_joint_state(ns, wheels)
    assert messages.decode_joint_state(data) == (ns, wheels)
    msg = deserialize_message(data, JointState)
    bag = rosbags(data, "sensor_msgs/msg/JointState")
    for m in (msg, bag):
        assert list(m.name) == list(WHEEL_JOINTS)
        assert list(m.position) == [wheels.angle_r, wheels.angle_l]
        assert list(m.velocity) == [wheels.speed_r, wheels.speed_l]
        assert list(m.effort) == [wheels.effort_r, wheels.effort_l]
    assert messages.decode_joint_state(rclpy_bytes(msg)) == (ns, wheels)


def test_joint_state_maps_by_name() -> None:
    msg = conv.joint_state(0, WheelState(1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    msg.name = ["left_wheel_joint", "right_wheel_joint"]
    msg.position = array("d", [2.0, 1.0])
    msg.velocity = array("d", [4.0, 3.0])
    msg.effort = array("d", [6.0, 5.0])
    assert messages.decode_joint_state(rclpy_bytes(msg))[1] == WheelState(1.0, 2.0, 3.0, 4.0, 5.0,
                                                                      6.0)


@given(stamps, finite, finite)
def test_torque_command_round_trip(ns: int, tau_r: float, tau_l: float) -> None:
    data = messages.encode_torque_command(ns, tau_r, tau_l)
    assert messages.decode_torque_command(data) == (ns, (tau_r, tau_l))
    assert messages.decode_speed_reference(data) == (ns, None)
    msg = deserialize_message(data, JointState)
    bag = rosbags(data, "sensor_msgs/msg/JointState")
    for m in (msg, bag):
        assert len(m.position) == 0 and len(m.velocity) == 0
        assert list(m.effort) == [tau_r, tau_l]
    msg.name = list(reversed(WHEEL_JOINTS))
    assert messages.decode_torque_command(rclpy_bytes(msg))[1] == (tau_l, tau_r)
    with_ref = messages.encode_torque_command(ns, tau_r, tau_l, (tau_l, tau_r))
    assert list(deserialize_message(with_ref, JointState).velocity) == [tau_l, tau_r]
    assert messages.decode_speed_reference(with_ref) == (ns, (tau_l, tau_r))


@pytest.mark.parametrize(
    ("names", "field"),
    [
        (["right_wheel_joint"], "name"),
        (["right_wheel_joint", "right_wheel_joint"], "name"),
        (["right_wheel_joint", "left_wheel_joint", "caster"], "name"),
        (["a", "b"], "name"),
    ],
)
def test_wrong_joint_names_are_rejected(names: list[str], field: str) -> None:
    msg = conv.joint_state(0, WheelState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    msg.name = names
    with pytest.raises(ValueError, match=f"field '{field}'") as err:
        messages.decode_joint_state(rclpy_bytes(msg))
    assert "\n" not in str(err.value)
    cmd = conv.torque_command(0, 0.0, 0.0)
    cmd.name = names
    with pytest.raises(ValueError, match=f"field '{field}'"):
        messages.decode_torque_command(rclpy_bytes(cmd))


@pytest.mark.parametrize("field", ["position", "velocity", "effort"])
def test_wrong_lengths_are_rejected(field: str) -> None:
    msg = conv.joint_state(0, WheelState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    setattr(msg, field, array("d", [1.0]))
    with pytest.raises(ValueError, match=f"field '{field}' must have 2 values"):
        messages.decode_joint_state(rclpy_bytes(msg))


@pytest.mark.parametrize("field", ["position", "velocity", "effort"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_wheel_values_are_rejected(field: str, bad: float) -> None:
    msg = conv.joint_state(0, WheelState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    setattr(msg, field, array("d", [0.0, bad]))
    with pytest.raises(ValueError, match=f"field '{field}' is not finite"):
        messages.decode_joint_state(rclpy_bytes(msg))


def test_torque_command_rejects_nan_and_wrong_length() -> None:
    with pytest.raises(ValueError, match="field 'effort' is not finite"):
        messages.decode_torque_command(messages.encode_torque_command(0, 1.0, math.nan))
    msg = conv.torque_command(0, 1.0, 2.0)
    msg.effort = array("d", [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="field 'effort' must have 2 values"):
        messages.decode_torque_command(rclpy_bytes(msg))


def test_odometry_rejects_nan() -> None:
    data = messages.encode_odometry(0, "robot1/base_link", Pose2D(math.nan, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"field 'pose\.position\.x' is not finite"):
        messages.decode_odometry(data)


slots = st.builds(
    SlotReference, finite, finite, angles, finite, finite, finite, finite, finite, finite
)


@settings(max_examples=200)
@given(stamps, slots)
def test_reference_round_trip(ns: int, ref: SlotReference) -> None:
    data = messages.encode_reference(ns, "robot3/base_link", ref)
    stamp, back = messages.decode_reference(data, "robot3/base_link")
    assert stamp == ns
    assert same_angle(back.theta, ref.theta)
    fields = ("x", "y", "vx", "vy", "omega", "ax", "ay", "alpha")
    assert all(getattr(back, f) == getattr(ref, f) for f in fields)
    msg = deserialize_message(data, MultiDOFJointTrajectory)
    bag = rosbags(data, "trajectory_msgs/msg/MultiDOFJointTrajectory")
    for m in (msg, bag):
        assert m.header.frame_id == "world"
        assert list(m.joint_names) == ["robot3/base_link"]
        assert len(m.points) == 1
        point = m.points[0]
        assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 0
        t = point.transforms[0].translation
        assert (t.x, t.y, t.z) == (ref.x, ref.y, 0.0)
        v, a = point.velocities[0], point.accelerations[0]
        assert (v.linear.x, v.linear.y, v.linear.z, v.angular.z) == (ref.vx, ref.vy, 0.0,
                                                                     ref.omega)
        assert (a.linear.x, a.linear.y, a.linear.z, a.angular.z) == (ref.ax, ref.ay, 0.0,
                                                                     ref.alpha)
    assert messages.decode_reference(rclpy_bytes(msg)) == (stamp, back)


def test_reference_rejections_name_the_field() -> None:
    ref = SlotReference(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="field 'joint_names'"):
        messages.decode_reference(messages.encode_reference(0, "robot1/base_link", ref),
                              "robot2/base_link")
    msg = conv.reference(0, "robot1", ref)
    msg.points[0].velocities[0].angular.z = math.nan
    with pytest.raises(ValueError, match=r"field 'velocities\[0\].angular.z'"):
        messages.decode_reference(rclpy_bytes(msg))
    msg = conv.reference(0, "robot1", ref)
    msg.points[0].accelerations = []
    with pytest.raises(ValueError, match=r"field 'points\[0\].accelerations' must hold exactly"):
        messages.decode_reference(rclpy_bytes(msg))
    msg.points = []
    with pytest.raises(ValueError, match="field 'points' must hold exactly 1 element, got 0"):
        messages.decode_reference(rclpy_bytes(msg))


def test_vector3_stamped_round_trip() -> None:
    data = messages.encode_vector3_stamped(7, 0.5, -0.25, 0.125)
    assert messages.decode_vector3_stamped(data) == (7, "world", (0.5, -0.25, 0.125))
    v = rosbags(data, "geometry_msgs/msg/Vector3Stamped").vector
    assert (v.x, v.y, v.z) == (0.5, -0.25, 0.125)


def test_formation_state_twist_is_in_the_structure_frame() -> None:
    psi = 0.7
    msg = conv.formation_state(5, 1.0, 2.0, psi, 0.3 * math.cos(psi), 0.3 * math.sin(psi), 0.1)
    assert msg.header.frame_id == "world" and msg.child_frame_id == "formation"
    assert msg.twist.twist.linear.x == pytest.approx(0.3)
    assert msg.twist.twist.linear.y == pytest.approx(0.0, abs=1e-15)
    assert msg.twist.twist.angular.z == 0.1
    assert messages.decode_odometry(rclpy_bytes(msg))[1].yaw == pytest.approx(psi)


def test_clock() -> None:
    assert conv.stamp_ns(conv.clock(1_500_000_001).clock) == 1_500_000_001
