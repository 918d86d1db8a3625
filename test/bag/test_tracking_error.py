"""/<robot>/tracking_error: the Vector3Stamped encoder against rclpy's and rosbags' decoders,
and what the planner publishes from each robot's slot and ground truth."""

from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore

from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.core.metrics import wrap_angle as wrap_array
from ddmr_formation_ros.core.types import Pose2D, SlotReference, wrap_angle
from ddmr_formation_ros.settings import load_settings

STORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.mark.parametrize(("stamp", "frame", "xyz"), [
    (0, "world", (0.0, 0.0, 0.0)),
    (12_345_678_901, "world", (0.012, -0.5, 3.1)),
    (10**7, "a_much_longer_frame_name", (-1e-9, 1e300, -math.pi)),  # other padding
])
def test_vector3_stamped_decodes_in_rclpy_and_rosbags(stamp: int, frame: str,
                                                      xyz: tuple[float, float, float]) -> None:
    data = messages.encode_vector3_stamped(stamp, *xyz, frame=frame)
    assert len(data) % 4 == 0
    msg = deserialize_message(data, Vector3Stamped)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
    assert msg.header.frame_id == frame
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == xyz
    # rclpy's own serialization of it: the same length, up to the DDS padding to 4 bytes.
    theirs = serialize_message(msg)
    assert len(theirs) + (-len(theirs) % 4) == len(data)
    got = STORE.deserialize_cdr(data, protocol.VECTOR3_STAMPED)
    assert (got.vector.x, got.vector.y, got.vector.z) == xyz
    back = bytes(STORE.serialize_cdr(got, protocol.VECTOR3_STAMPED))
    assert back + b"\0" * (-len(back) % 4) == data


@pytest.mark.parametrize("angle", [0.0, 3.5, -3.5, math.pi, -math.pi, 7 * math.pi + 0.1, 1e3])
def test_the_scalar_wrap_is_the_metrics_wrap(angle: float) -> None:
    assert wrap_angle(angle) == float(wrap_array(angle))
    assert -math.pi <= wrap_angle(angle) < math.pi


def test_the_planner_publishes_each_robots_error_against_its_slot() -> None:
    settings, _ = load_settings("circle", None, {"scenario.duration": 1.0})
    structure = settings.virtual_structure()
    slots = structure.initial_slots()
    state, refs = structure.step([(r.x, r.y) for r in slots])
    # robot2 1 cm behind in x and 2 cm off in y, its heading 0.1 rad past the slot's (wrapped).
    truth = [(0, Pose2D(r.x, r.y, r.theta, 0.0, 0.0)) for r in refs]
    r2 = refs[1]
    truth[1] = (0, Pose2D(r2.x - 0.01, r2.y + 0.02, r2.theta + 0.1 + 2 * math.pi, 0.0, 0.0))
    out = dict(protocol.PlannerMessages(settings).step(0, 0, state, refs, truth))
    errors = {}
    for robot in settings.robots:
        msg = deserialize_message(out[protocol.robot_topic(robot, protocol.TRACKING_ERROR)],
                                  Vector3Stamped)
        assert msg.header.frame_id == "world"
        errors[robot] = (msg.vector.x, msg.vector.y, msg.vector.z)
    assert errors["robot1"] == (0.0, 0.0, 0.0)
    assert errors["robot2"] == pytest.approx((0.01, -0.02, -0.1), abs=1e-12)


def test_every_robot_has_a_tracking_error_topic_counted_every_step() -> None:
    robots = ("robot1", "robot2", "robot3")
    topics = dict(protocol.all_topics(robots))
    clock = protocol.StepClock.from_periods(0.01, 0.1)
    counts = protocol.topic_counts(robots, clock, 10)
    for r in robots:
        topic = protocol.robot_topic(r, protocol.TRACKING_ERROR)
        assert topics[topic] == protocol.VECTOR3_STAMPED
        assert counts[topic] == 11
    assert protocol.robot_topic("robot1", protocol.TRACKING_ERROR) in dict(
        protocol.all_topics(robots, lockstep=False))


def test_the_error_is_what_the_metrics_define() -> None:
    ref = SlotReference(1.0, 2.0, 3.0, 0, 0, 0, 0, 0, 0)
    pose = Pose2D(0.5, 2.5, -3.0, 0.0, 0.0)
    ex, ey, eh = protocol.tracking_error(ref, pose)
    assert (ex, ey) == (0.5, -0.5)
    assert eh == pytest.approx(6.0 - 2 * math.pi)
