"""Round trips and validation of ddmr_formation_ros.conversions (rclpy messages, no DDS)."""

from __future__ import annotations

import math
from array import array

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ddmr_formation_ros import conversions as conv
from ddmr_formation_ros.core.types import WHEEL_JOINTS, Pose2D, SlotReference, WheelState

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
stamps = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)


def wrapped(a: float) -> float:
    """Angle a wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def same_angle(a: float, b: float) -> bool:
    """True when a and b are the same direction within 1e-9 rad."""
    return abs(wrapped(a - b)) < 1e-9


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
    msg = conv.odometry(ns, "robot2", Pose2D(x, y, yaw, v, omega))
    msg = deserialize_message(serialize_message(msg), type(msg))
    assert msg.header.frame_id == "world"
    assert msg.child_frame_id == "robot2/base_link"
    assert conv.stamp_ns(msg.header.stamp) == ns
    assert msg.pose.pose.position.z == 0.0
    assert msg.twist.twist.linear.y == 0.0
    pose = conv.pose_from_odometry(msg)
    assert (pose.x, pose.y, pose.v, pose.omega) == (x, y, v, omega)
    assert same_angle(pose.yaw, yaw)


@settings(max_examples=200)
@given(stamps, st.lists(finite, min_size=6, max_size=6))
def test_joint_state_round_trip(ns: int, values: list[float]) -> None:
    wheels = WheelState(*values)
    msg = conv.joint_state(ns, wheels)
    msg = deserialize_message(serialize_message(msg), JointState)
    assert list(msg.name) == list(WHEEL_JOINTS)
    assert conv.wheels_from_joint_state(msg) == wheels


def test_joint_state_maps_by_name() -> None:
    msg = conv.joint_state(0, WheelState(1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    msg.name = ["left_wheel_joint", "right_wheel_joint"]
    msg.position = array("d", [2.0, 1.0])
    msg.velocity = array("d", [4.0, 3.0])
    msg.effort = array("d", [6.0, 5.0])
    assert conv.wheels_from_joint_state(msg) == WheelState(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


@given(stamps, finite, finite)
def test_torque_command_round_trip(ns: int, tau_r: float, tau_l: float) -> None:
    msg = conv.torque_command(ns, tau_r, tau_l)
    msg = deserialize_message(serialize_message(msg), JointState)
    assert len(msg.position) == 0 and len(msg.velocity) == 0
    assert conv.torques_from_command(msg) == (tau_r, tau_l)
    msg.name = list(reversed(WHEEL_JOINTS))
    assert conv.torques_from_command(msg) == (tau_l, tau_r)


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
        conv.wheels_from_joint_state(msg)
    assert "\n" not in str(err.value)
    cmd = conv.torque_command(0, 0.0, 0.0)
    cmd.name = names
    with pytest.raises(ValueError, match=f"field '{field}'"):
        conv.torques_from_command(cmd)


@pytest.mark.parametrize("field", ["position", "velocity", "effort"])
def test_wrong_lengths_are_rejected(field: str) -> None:
    msg = conv.joint_state(0, WheelState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    setattr(msg, field, array("d", [1.0]))
    with pytest.raises(ValueError, match=f"field '{field}' must have 2 values"):
        conv.wheels_from_joint_state(msg)


@pytest.mark.parametrize("field", ["position", "velocity", "effort"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_wheel_values_are_rejected(field: str, bad: float) -> None:
    msg = conv.joint_state(0, WheelState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    setattr(msg, field, array("d", [0.0, bad]))
    with pytest.raises(ValueError, match=f"field '{field}' is not finite"):
        conv.wheels_from_joint_state(msg)


def test_torque_command_rejects_nan_and_wrong_length() -> None:
    msg = conv.torque_command(0, 1.0, math.nan)
    with pytest.raises(ValueError, match="field 'effort' is not finite"):
        conv.torques_from_command(msg)
    msg.effort = array("d", [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="field 'effort' must have 2 values"):
        conv.torques_from_command(msg)


def test_odometry_rejects_nan() -> None:
    msg = conv.odometry(0, "robot1", Pose2D(math.nan, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"field 'pose\.position\.x' is not finite"):
        conv.pose_from_odometry(msg)


slots = st.builds(
    SlotReference, finite, finite, angles, finite, finite, finite, finite, finite, finite
)


@settings(max_examples=200)
@given(stamps, slots)
def test_reference_round_trip(ns: int, ref: SlotReference) -> None:
    msg = conv.reference(ns, "robot3", ref)
    msg = deserialize_message(serialize_message(msg), MultiDOFJointTrajectory)
    assert msg.header.frame_id == "world"
    assert list(msg.joint_names) == ["robot3/base_link"]
    assert len(msg.points) == 1
    point = msg.points[0]
    assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 0
    assert point.transforms[0].translation.z == 0.0
    assert point.velocities[0].linear.z == 0.0
    assert point.accelerations[0].linear.z == 0.0
    back = conv.slot_from_reference(msg, robot="robot3")
    assert same_angle(back.theta, ref.theta)
    fields = ("x", "y", "vx", "vy", "omega", "ax", "ay", "alpha")
    assert all(getattr(back, f) == getattr(ref, f) for f in fields)


def test_reference_rejections_name_the_field() -> None:
    ref = SlotReference(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="field 'joint_names'"):
        conv.slot_from_reference(conv.reference(0, "robot1", ref), robot="robot2")
    msg = conv.reference(0, "robot1", ref)
    msg.points[0].velocities[0].angular.z = math.nan
    with pytest.raises(ValueError, match=r"field 'points\[0\].velocities\[0\].angular.z'"):
        conv.slot_from_reference(msg)
    msg = conv.reference(0, "robot1", ref)
    msg.points[0].accelerations = []
    with pytest.raises(ValueError, match=r"field 'points\[0\].accelerations' is empty"):
        conv.slot_from_reference(msg)
    msg.points = []
    with pytest.raises(ValueError, match="field 'points' is empty"):
        conv.slot_from_reference(msg)


def test_formation_state_twist_is_in_the_structure_frame() -> None:
    psi = 0.7
    msg = conv.formation_state(5, 1.0, 2.0, psi, 0.3 * math.cos(psi), 0.3 * math.sin(psi), 0.1)
    assert msg.header.frame_id == "world" and msg.child_frame_id == "formation"
    assert msg.twist.twist.linear.x == pytest.approx(0.3)
    assert msg.twist.twist.linear.y == pytest.approx(0.0, abs=1e-15)
    assert msg.twist.twist.angular.z == 0.1
    assert conv.pose_from_odometry(msg).yaw == pytest.approx(psi)


def test_clock() -> None:
    assert conv.stamp_ns(conv.clock(1_500_000_001).clock) == 1_500_000_001
