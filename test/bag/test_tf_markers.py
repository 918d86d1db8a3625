"""/tf, /tf_static, the markers and the odom covariances: the encoders against the decoders of
rosbags (and rclpy's, where tf2_msgs is installed), and what the planner publishes."""

from __future__ import annotations

import math

import pytest
from rclpy.serialization import deserialize_message
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import MarkerArray

from ddmr_formation_ros import conversions as conv
from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.core.types import Pose2D
from ddmr_formation_ros.settings import load_settings

STORE = get_typestore(Stores.ROS2_JAZZY)
TRANSFORMS = [
    messages.FrameTransform(12_000_000_005, "world", "robot1/base_link", 1.5, -2.0, 0.0, 0.7),
    messages.FrameTransform(12_000_000_005, "world", "robot2/base_link", -0.25, 3.0, 0.0, -3.1),
    messages.FrameTransform(3, "robot1/base_link", "robot1/left_wheel", 0.0, 0.1, 0.025, 0.0),
]


def test_tf_decodes_as_written_in_rosbags_and_back() -> None:
    data = messages.encode_tf(TRANSFORMS)
    msg = STORE.deserialize_cdr(data, protocol.TF_MESSAGE)
    assert len(msg.transforms) == len(TRANSFORMS)
    for got, want in zip(msg.transforms, TRANSFORMS, strict=True):
        assert got.header.stamp.sec * 10**9 + got.header.stamp.nanosec == want.stamp
        assert (got.header.frame_id, got.child_frame_id) == (want.parent, want.child)
        t, q = got.transform.translation, got.transform.rotation
        assert (t.x, t.y, t.z) == (want.x, want.y, want.z)
        assert (q.x, q.y) == (0.0, 0.0)
        assert math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z) == pytest.approx(want.yaw, abs=1e-15)
    # The same bytes as rosbags' own serializer (padding zero, length a multiple of 4).
    back = bytes(STORE.serialize_cdr(msg, protocol.TF_MESSAGE))
    assert back + b"\0" * (-len(back) % 4) == data
    decoded = messages.decode_tf(data)
    assert [(t.stamp, t.parent, t.child, t.x, t.y, t.z) for t in decoded] == [
        (t.stamp, t.parent, t.child, t.x, t.y, t.z) for t in TRANSFORMS]
    assert [t.yaw for t in decoded] == pytest.approx([t.yaw for t in TRANSFORMS], abs=1e-15)


def test_tf_decodes_in_rclpy() -> None:
    tf2_msgs = pytest.importorskip("tf2_msgs.msg")
    msg = deserialize_message(messages.encode_tf(TRANSFORMS), tf2_msgs.TFMessage)
    assert [m.child_frame_id for m in msg.transforms] == [t.child for t in TRANSFORMS]
    decoded = messages.decode_tf(messages.encode_tf(TRANSFORMS))
    for got, want in zip(msg.transforms, decoded, strict=True):
        assert got.transform.translation.x == want.x and got.header.frame_id == want.parent


def test_decode_tf_names_a_bad_field() -> None:
    bad = messages.encode_tf([TRANSFORMS[0]._replace(x=math.nan)])
    with pytest.raises(messages.WireError, match=r"transforms\[0\]\.transform\.translation\.x"):
        messages.decode_tf(bad)
    with pytest.raises(messages.WireError, match="truncated"):
        messages.decode_tf(messages.encode_tf(TRANSFORMS)[:40])


def _circle():
    settings, _ = load_settings("circle_disturbed", None, {"scenario.duration": 1.0})
    vs = settings.virtual_structure()
    slots = vs.initial_slots()
    state, refs = vs.step([(r.x, r.y) for r in slots])
    truth = [(0, Pose2D(r.x + 0.01 * i, r.y, r.theta, 0.0, 0.0)) for i, r in enumerate(slots)]
    return settings, state, refs, truth


def test_tf_frames_follow_rep_105() -> None:
    settings, state, _, truth = _circle()
    tf = protocol.dynamic_transforms(7, settings.robots, state, truth)
    assert [(t.parent, t.child) for t in tf] == [
        *(("world", f"{r}/base_link") for r in settings.robots), ("world", "formation")]
    assert (tf[-1].x, tf[-1].y, tf[-1].yaw) == (state.x, state.y, state.psi)
    static = protocol.static_transforms(0, settings.robots, settings.robot)
    b, r = settings.robot.half_axle, settings.robot.wheel_radius
    assert [(t.child, t.y, t.z) for t in static[:2]] == [
        ("robot1/right_wheel", -b, r), ("robot1/left_wheel", b, r)]


def test_tf_rate_and_message_counts() -> None:
    clock = protocol.StepClock.from_periods(0.01, 0.1, 0.05)
    assert [k for k in range(12) if clock.tf_due(k)] == [0, 5, 10]
    assert protocol.StepClock.from_periods(0.01, 0.1).tf_every == 1  # default: every step
    counts = protocol.topic_counts(("robot1",), clock, 10)
    assert counts["/formation/markers"] == 2 and counts["/clock"] == 11
    if protocol.TF_AVAILABLE:
        assert counts["/tf"] == 3 and counts["/tf_static"] == 1


def test_markers_show_each_robot_its_slot_and_the_formation() -> None:
    settings, state, refs, truth = _circle()
    planner = protocol.PlannerMessages(settings)
    first = dict(planner.step(0, 0, state, refs, truth))
    assert protocol.FORMATION_MARKERS not in dict(planner.step(1, 10**7, state, refs, truth))
    msg = deserialize_message(first[protocol.FORMATION_MARKERS], MarkerArray)
    # wire's bytes are the canonical CDR of what rclpy decodes (rosbags' serializer, padding 0).
    assert conv.serialize(msg) == first[protocol.FORMATION_MARKERS]
    by_ns: dict[str, list] = {}
    for m in msg.markers:
        by_ns.setdefault(m.ns, []).append(m)
        assert m.header.frame_id == "world" and m.color.a > 0
    assert set(by_ns) == {*settings.robots, "formation"}
    body, heading, right, left, text, slot, *_ = by_ns["robot2"]
    pose = truth[1][1]
    assert (body.pose.position.x, body.pose.position.y) == (pose.x, pose.y)
    assert heading.type == heading.ARROW and text.text == "robot2"
    assert math.dist((right.pose.position.x, right.pose.position.y),
                     (left.pose.position.x, left.pose.position.y)) == pytest.approx(
        2 * settings.robot.half_axle)
    assert (slot.pose.position.x, slot.pose.position.y) == (refs[1].x, refs[1].y)
    edges = by_ns["formation"][2]
    n = len(settings.robots)
    assert len(edges.points) == len(edges.colors) == n * (n - 1)
    # robot2 and robot3 are 1 cm off (robot1 on its slot): the edges are no longer all green.
    assert any(c.r > 0 for c in edges.colors)
    # The trails grow by one point per marker step, and two planners give the same bytes.
    again = protocol.PlannerMessages(settings)
    assert dict(again.step(0, 0, state, refs, truth)) == first
    second = dict(planner.step(10, 10**8, state, refs, truth))[protocol.FORMATION_MARKERS]
    trail = next(m for m in deserialize_message(second, MarkerArray).markers
                 if m.ns == "robot1" and m.id == 6)
    assert len(trail.points) == 2


def test_odom_covariance_from_the_noise() -> None:
    settings, _ = load_settings("circle_disturbed", None, {})
    pose, twist = protocol.odom_covariance(settings.noise, settings.robot)
    n, p = settings.noise, settings.robot
    assert [pose[i] for i in (0, 7, 35)] == [n.position_stddev**2] * 2 + [n.heading_stddev**2]
    assert [pose[i] for i in (14, 21, 28)] == [protocol.UNMEASURED_VARIANCE] * 3
    w = n.wheel_speed_stddev**2
    assert twist[0] == pytest.approx(p.wheel_radius**2 * w / 2)
    assert twist[35] == pytest.approx(p.wheel_radius**2 * w / (2 * p.half_axle**2))
    assert sum(1 for v in pose + twist if v) == 12  # diagonal only
    sample = settings.robot_unit("robot1").sample()
    msgs = dict(protocol.plant_messages(0, "robot1", sample, (pose, twist)))
    odom = STORE.deserialize_cdr(msgs["odom"], protocol.ODOMETRY)
    truth = STORE.deserialize_cdr(msgs["ground_truth"], protocol.ODOMETRY)
    assert list(odom.pose.covariance) == list(pose) and list(odom.twist.covariance) == list(twist)
    assert not any(truth.pose.covariance) and not any(truth.twist.covariance)
