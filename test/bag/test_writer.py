"""BagWriter writes bags as Jazzy's ``ros2 bag record -s mcap``; rosbags and mcap read them."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import QoSDurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from visualization_msgs.msg import MarkerArray

from ddmr_formation_ros import conversions as conv
from ddmr_formation_ros import messages
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.writer import BagWriter, qos_yaml
from ddmr_formation_ros.core.types import Pose2D, SlotReference, WheelState

REF = SlotReference(1.0, 2.0, 0.3, 0.4, -0.5, 0.06, 0.7, -0.8, 0.09)


def sample_messages(k: int) -> list[tuple[str, str, Any]]:
    """Every message type of the contract at step k: (topic, type, rclpy message)."""
    ns = k * 10_000_000
    return [
        ("/clock", "rosgraph_msgs/msg/Clock", conv.clock(ns)),
        (
            "/robot1/ground_truth",
            "nav_msgs/msg/Odometry",
            conv.odometry(ns, "robot1", Pose2D(0.1 * k, -0.2 * k, 0.05 * k, 0.3, -0.04)),
        ),
        (
            "/robot1/joint_states",
            "sensor_msgs/msg/JointState",
            conv.joint_state(ns, WheelState(0.1 * k, 0.2 * k, 1.5, 1.25, 0.01, -0.02)),
        ),
        (
            "/robot1/wheel_torque_cmd",
            "sensor_msgs/msg/JointState",
            conv.torque_command(ns, 0.125 * k, -0.5),
        ),
        (
            "/robot1/reference",
            "trajectory_msgs/msg/MultiDOFJointTrajectory",
            conv.reference(ns, "robot1", REF),
        ),
        (
            "/formation/state",
            "nav_msgs/msg/Odometry",
            conv.formation_state(ns, 1.0, 2.0, 0.25, 0.3, 0.1, 0.02),
        ),
        (
            "/formation/markers",
            "visualization_msgs/msg/MarkerArray",
            deserialize_message(messages.encode_marker_array([
                messages.MarkerSpec(ns, "world", "robot1", 5, 4, (0, 0, 0, 0, 0, 0, 1),
                                    (0.02, 0, 0), (0.1, 0.8, 0.2, 0.9),
                                    ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))),
                messages.MarkerSpec(ns, "world", "robot1", 4, 9, (1, 2, 0.3, 0, 0, 0, 1),
                                    (0, 0, 0.1), (1.0, 1.0, 1.0, 1.0), text="robot1"),
            ]), MarkerArray),
        ),
    ]


def assert_same(expected: Any, actual: Any, where: str = "msg") -> None:
    """Assert that a decoded message equals the rclpy message field by field (recursively)."""
    if hasattr(expected, "get_fields_and_field_types"):
        for field in expected.get_fields_and_field_types():
            assert_same(getattr(expected, field), getattr(actual, field), f"{where}.{field}")
    elif isinstance(expected, (list, tuple)) and expected and hasattr(expected[0], "__slots__"):
        assert len(actual) == len(expected), where
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            assert_same(e, a, f"{where}[{i}]")
    elif isinstance(expected, float):  # float32 fields (colors, scales) come back rounded
        assert actual in (expected, float(np.float32(expected))), where
    elif isinstance(expected, (str, bool, int)):
        assert actual == expected, where
    elif isinstance(actual, (bytes, bytearray)):  # uint8[] decoded as bytes
        assert bytes(expected) == actual, where
    else:  # numeric arrays: numpy, array.array, lists
        assert np.array_equal(np.asarray(expected), np.asarray(actual)), where


@pytest.fixture
def written(tmp_path: Path) -> tuple[Path, list[tuple[str, str, int, Any]]]:
    """A bag with three steps of every message type, and what was written."""
    path = tmp_path / "run1"
    records: list[tuple[str, str, int, Any]] = []
    qos = qos_yaml(QoSProfile(depth=10))
    with BagWriter(path) as bag:
        handles: dict[str, int] = {}
        for k in range(3):
            for topic, msgtype, msg in sample_messages(k):
                if topic not in handles:
                    handles[topic] = bag.add_topic(topic, msgtype, qos)
                bag.write(handles[topic], k * 10_000_000, conv.serialize(msg))
                records.append((topic, msgtype, k * 10_000_000, msg))
    return path, records


def test_layout_and_metadata(written: tuple[Path, list[Any]]) -> None:
    path, records = written
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run1_0.mcap"]
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["files"][0]["path"] == "run1_0.mcap"
    assert info["message_count"] == len(records) == info["files"][0]["message_count"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == 20_000_000
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {topic: 3 for topic, _, _ in sample_messages(0)}
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        qos = meta["offered_qos_profiles"]
        assert isinstance(qos, list) and qos[0]["history"] == "keep_last"
        assert qos[0]["depth"] == 10 and qos[0]["reliability"] == "reliable"
        package, _, name = meta["type"].split("/")
        description = Path(sys.prefix, "share", package, "msg", f"{name}.json")
        if description.is_file():  # the hash ROS itself generated for this type
            hashes = json.loads(description.read_text())["type_hashes"]
            assert meta["type_description_hash"] == next(
                h["hash_string"] for h in hashes if h["type_name"] == meta["type"]
            )
        assert meta["type_description_hash"].startswith("RIHS01_")


def test_mcap_records(written: tuple[Path, list[Any]]) -> None:
    path, records = written
    with (path / "run1_0.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(records)
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
        odometry = next(s for s in summary.schemas.values() if s.name == "nav_msgs/msg/Odometry")
        text = odometry.data.decode()
        for dependency in (
            "std_msgs/Header",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/TwistWithCovariance",
            "builtin_interfaces/Time",
        ):
            assert f"\nMSG: {dependency}\n" in text
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["depth"] == 10
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        inner = yaml.safe_load(metadata["rosbag2"]["serialized_metadata"])
        assert inner["ros_distro"] == "jazzy" and inner["relative_file_paths"] == ["run1_0.mcap"]

        decoded = [
            (channel.topic, message.log_time, ros_msg)
            for _, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=False)
        ]
    assert len(decoded) == len(records)
    for (topic, _, log_time, expected), (dtopic, dtime, actual) in zip(
        records, decoded, strict=True
    ):
        assert (dtopic, dtime) == (topic, log_time)
        assert_same(expected, actual, topic)


def test_rosbags_reads_every_field(written: tuple[Path, list[Any]]) -> None:
    path, records = written
    expected = {(topic, t): msg for topic, _, t, msg in records}
    seen = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            assert_same(expected[(connection.topic, log_time)], msg, connection.topic)
            seen += 1
    assert seen == len(records)


def test_data_is_written_unchanged(tmp_path: Path) -> None:
    blobs = [b"\x00\x01\x00\x00" + bytes(range(k)) for k in range(5)]
    with BagWriter(tmp_path / "raw") as bag:
        h = bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k, blob in enumerate(blobs):
            bag.write(h, k, blob)
    with (tmp_path / "raw" / "raw_0.mcap").open("rb") as f:
        assert [m.data for _, _, m in make_reader(f).iter_messages()] == blobs


def test_empty_bag_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "empty"
    with BagWriter(path) as bag:
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 0 and info["topics_with_message_count"][0]["message_count"] == 0
    with AnyReader([path]) as reader:
        assert reader.message_count == 0 and [c.topic for c in reader.connections] == ["/clock"]
    with (path / "empty_0.mcap").open("rb") as f:
        reader = make_reader(f)
        assert list(reader.iter_messages()) == []
        stats = reader.get_summary().statistics
        assert stats.message_count == 0 and stats.message_start_time <= stats.message_end_time
    no_topics = tmp_path / "none"
    BagWriter(no_topics).close()
    with AnyReader([no_topics]) as reader:
        assert reader.message_count == 0


def test_refuses_non_empty_directory_and_creates_nothing(tmp_path: Path) -> None:
    path = tmp_path / "taken"
    path.mkdir()
    (path / "notes.txt").write_text("mine")
    with pytest.raises(BagError, match="not empty") as err:
        BagWriter(path)
    assert "\n" not in str(err.value)
    assert [p.name for p in path.iterdir()] == ["notes.txt"]
    file_path = tmp_path / "file"
    file_path.write_text("x")
    with pytest.raises(BagError, match="not a directory"):
        BagWriter(file_path)
    assert file_path.read_text() == "x"


def test_accepts_an_existing_empty_directory(tmp_path: Path) -> None:
    path = tmp_path / "fresh"
    path.mkdir()
    with BagWriter(path) as bag:
        bag.write(
            bag.add_topic("/clock", "rosgraph_msgs/msg/Clock"), 5, serialize_message(conv.clock(5))
        )
    assert (path / "fresh_0.mcap").is_file() and (path / "metadata.yaml").is_file()


def test_exception_inside_with_leaves_a_readable_bag(tmp_path: Path) -> None:
    path = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="boom"), BagWriter(path) as bag:
        h = bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(3):
            bag.write(h, k, serialize_message(conv.clock(k)))
        raise RuntimeError("boom")
    with AnyReader([path]) as reader:
        assert [t for _, t, _ in reader.messages()] == [0, 1, 2]
    with (path / "crash_0.mcap").open("rb") as f:
        assert len(list(make_reader(f).iter_messages())) == 3


def test_misuse_is_reported(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "misuse")
    h = bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    with pytest.raises(BagError, match="added twice"):
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    with pytest.raises(BagError, match="unknown message type"):
        bag.add_topic("/x", "nope_msgs/msg/Nope")
    with pytest.raises(BagError, match="offered_qos_profiles"):
        bag.add_topic("/y", "std_msgs/msg/Float64", "depth: [")
    with pytest.raises(BagError, match="unknown topic handle"):
        bag.write(h + 5, 0, b"")
    bag.close()
    bag.close()
    with pytest.raises(BagError, match="closed"):
        bag.write(h, 0, b"")


def test_qos_yaml_matches_jazzy_names() -> None:
    text = qos_yaml(QoSProfile(depth=1, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    (profile,) = yaml.safe_load(text)
    assert list(profile) == [
        "history",
        "depth",
        "reliability",
        "durability",
        "deadline",
        "lifespan",
        "liveliness",
        "liveliness_lease_duration",
        "avoid_ros_namespace_conventions",
    ]
    assert profile["durability"] == "transient_local" and profile["liveliness"] == "automatic"
    assert profile["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert qos_yaml() == "[]"
    assert not math.isnan(profile["depth"])
