"""open_bag validation, iter_messages and read_run on small synthetic bags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore

from ddmr_formation_ros import conversions as conv
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import iter_messages, open_bag, read_run
from ddmr_formation_ros.bag.writer import BagWriter
from ddmr_formation_ros.core.types import WHEEL_JOINTS, Pose2D, SlotReference, WheelState

MS = 1_000_000


def ref_at(k: int) -> SlotReference:
    """A reference whose fields encode the step k."""
    return SlotReference(k + 0.5, -k - 0.25, 0.1 * k, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def write_run(path: Path) -> None:
    """robot2 (written first) and robot1; ground truth at k=0..4, references at k=1..5.

    robot1 has torques at k = 1, 3 and joint states at every k; robot2 has neither.
    """
    with BagWriter(path) as bag:
        handles: dict[str, int] = {}

        def put(topic: str, msgtype: str, k: int, msg: object) -> None:
            if topic not in handles:
                handles[topic] = bag.add_topic(topic, msgtype)
            bag.write(handles[topic], k * 10 * MS, conv.serialize(msg))

        for k in range(6):
            ns = k * 10 * MS
            for robot, sign in (("robot2", -1.0), ("robot1", 1.0)):
                if k < 5:
                    pose = Pose2D(sign * k, 2.0 * k, 0.05 * k, 0.0, 0.0)
                    put(
                        f"/{robot}/ground_truth",
                        "nav_msgs/msg/Odometry",
                        k,
                        conv.odometry(ns, robot, pose),
                    )
                if k >= 1:
                    put(
                        f"/{robot}/reference",
                        "trajectory_msgs/msg/MultiDOFJointTrajectory",
                        k,
                        conv.reference(ns, robot, ref_at(k)),
                    )
            if k in (1, 3):
                put(
                    "/robot1/wheel_torque_cmd",
                    "sensor_msgs/msg/JointState",
                    k,
                    conv.torque_command(ns, 0.1 * k, -0.1 * k),
                )
            put(
                "/robot1/joint_states",
                "sensor_msgs/msg/JointState",
                k,
                conv.joint_state(ns, WheelState(0.0, 0.0, 1.0 * k, 2.0 * k, 0.0, 0.0)),
            )
            put("/clock", "rosgraph_msgs/msg/Clock", k, conv.clock(ns))


def test_read_run_aligns_on_common_stamps(tmp_path: Path) -> None:
    write_run(tmp_path / "run")
    run = read_run(tmp_path / "run")
    assert run.names == ["robot1", "robot2"]
    r1 = run.robots["robot1"]
    assert r1.stamp_ns.tolist() == [10 * MS, 20 * MS, 30 * MS, 40 * MS]
    np.testing.assert_allclose(r1.t, [0.01, 0.02, 0.03, 0.04])
    k = np.arange(1, 5)
    np.testing.assert_array_equal(r1.x, k)
    np.testing.assert_array_equal(r1.y, 2.0 * k)
    np.testing.assert_allclose(r1.yaw, 0.05 * k)
    np.testing.assert_array_equal(r1.xd, k + 0.5)
    np.testing.assert_array_equal(r1.yd, -k - 0.25)
    np.testing.assert_allclose(r1.thetad, 0.1 * k)
    assert r1.torque is not None and r1.torque.shape == (4, 2)
    np.testing.assert_allclose(r1.torque[[0, 2]], [[0.1, -0.1], [0.3, -0.3]])
    assert np.isnan(r1.torque[[1, 3]]).all()
    assert r1.wheel_speed is not None
    np.testing.assert_array_equal(r1.wheel_speed, np.column_stack([1.0 * k, 2.0 * k]))
    r2 = run.robots["robot2"]
    np.testing.assert_array_equal(r2.x, -k)
    assert r2.torque is None and r2.wheel_speed is None


def test_iter_messages_filters_topics_and_reads_single_mcap(tmp_path: Path) -> None:
    write_run(tmp_path / "run")
    clocks = list(iter_messages(tmp_path / "run", topics=["/clock"]))
    assert [(t, m, lt) for t, m, lt, _ in clocks] == [
        ("/clock", "rosgraph_msgs/msg/Clock", k * 10 * MS) for k in range(6)
    ]
    assert [conv.stamp_ns(msg.clock) for *_, msg in clocks] == [k * 10 * MS for k in range(6)]
    single = tmp_path / "run" / "run_0.mcap"
    with open_bag(single) as bag:
        assert bag.message_counts["/robot1/ground_truth"] == 5
        assert (bag.start_ns, bag.end_ns) == (0, 50 * MS)
    assert read_run(single).robots["robot1"].stamp_ns.size == 4
    torques = [m for *_, m in iter_messages(single, ["/robot1/wheel_torque_cmd"])]
    assert [(m.effort[0], m.effort[1]) for m in torques] == [
        (0.1, -0.1),
        (0.30000000000000004, -0.30000000000000004),
    ]


def test_serialize_has_no_trailing_bytes() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    msgdef = store.get_msgdef("sensor_msgs/msg/JointState")
    for msg in (
        conv.torque_command(5, 1.0, 2.0),
        conv.joint_state(5, WheelState(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)),
    ):
        data = conv.serialize(msg)
        _, end = msgdef.deserialize_cdr_le(data[4:], 0, msgdef.cls, store)
        assert len(data) == 4 + end
        back = store.deserialize_cdr(data, "sensor_msgs/msg/JointState")  # strict size check
        assert list(back.effort) == list(msg.effort) and list(back.name) == list(msg.name)


def test_reader_tolerates_rmw_padding(tmp_path: Path) -> None:
    path = tmp_path / "padded"
    with BagWriter(path) as bag:
        h = bag.add_topic("/robot1/wheel_torque_cmd", "sensor_msgs/msg/JointState")
        raw = serialize_message(conv.torque_command(0, 1.5, -2.5))
        assert len(raw) > len(conv.serialize(conv.torque_command(0, 1.5, -2.5)))
        bag.write(h, 0, raw)
    ((*_, msg),) = list(iter_messages(path))
    assert list(msg.name) == list(WHEEL_JOINTS) and list(msg.effort) == [1.5, -2.5]


def one_line(err: pytest.ExceptionInfo[BagError]) -> str:
    """The error text, checked to be one line."""
    text = str(err.value)
    assert "\n" not in text
    return text


def test_open_bag_rejects_what_is_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag") as err:
        open_bag(tmp_path / "missing")
    one_line(err)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="not a bag"):
        open_bag(tmp_path / "notes.txt")
    (tmp_path / "plain").mkdir()
    with pytest.raises(BagError, match=r"no metadata\.yaml"):
        open_bag(tmp_path / "plain")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="empty"):
        open_bag(tmp_path / "empty.mcap")


def edit_metadata(path: Path, **changes: object) -> None:
    """Change top-level fields of a bag's metadata.yaml."""
    meta = path / "metadata.yaml"
    document = yaml.safe_load(meta.read_text())
    document["rosbag2_bagfile_information"].update(changes)
    meta.write_text(yaml.safe_dump(document))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"version": 42}, "unsupported rosbag2 metadata version 42"),
        ({"storage_identifier": "sqlite3"}, "'sqlite3' is not mcap"),
        ({"relative_file_paths": ["gone_0.mcap"]}, "gone_0.mcap .* is missing"),
    ],
)
def test_open_bag_rejects_bad_metadata(
    tmp_path: Path, changes: dict[str, object], message: str
) -> None:
    write_run(tmp_path / "run")
    edit_metadata(tmp_path / "run", **changes)
    with pytest.raises(BagError, match=message) as err:
        open_bag(tmp_path / "run")
    one_line(err)


def test_open_bag_reports_truncated_and_garbage_metadata(tmp_path: Path) -> None:
    write_run(tmp_path / "run")
    data = tmp_path / "run" / "run_0.mcap"
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(BagError, match="truncated") as err:
        open_bag(tmp_path / "run")
    assert "reindex" in one_line(err)
    with pytest.raises(BagError, match="truncated"):
        open_bag(data)
    (tmp_path / "run" / "metadata.yaml").write_text("{: [")
    with pytest.raises(BagError, match="unreadable metadata"):
        open_bag(tmp_path / "run")
    data.write_bytes(b"")
    (tmp_path / "run" / "metadata.yaml").unlink()
    with pytest.raises(BagError, match="empty") as err:  # nothing reindex could recover
        open_bag(tmp_path / "run")
    assert "reindex" not in one_line(err)


def test_read_run_on_a_bag_without_robots(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "clock") as bag:
        bag.write(
            bag.add_topic("/clock", "rosgraph_msgs/msg/Clock"), 0, conv.serialize(conv.clock(0))
        )
    assert read_run(tmp_path / "clock").robots == {}
    assert not math.isnan(0.0)


def test_read_run_refuses_a_bag_holding_fewer_messages_than_its_metadata(tmp_path: Path) -> None:
    write_run(tmp_path / "run")
    meta_path = tmp_path / "run" / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == "/robot1/ground_truth":
            n = entry["message_count"]
            entry["message_count"] = n + 3
    meta_path.write_text(yaml.safe_dump(meta))
    expected = rf"fewer messages .*/robot1/ground_truth \({n} of {n + 3}\)"
    with pytest.raises(BagError, match=expected):
        read_run(tmp_path / "run")


def test_read_run_keeps_slot_velocity_twist_and_custom_data(tmp_path: Path) -> None:
    from ddmr_formation_ros.jobs.simulate import simulate
    from ddmr_formation_ros.settings import load_settings

    settings, _ = load_settings("five_wedge", None, {"scenario.duration": 0.2})
    run = read_run(simulate(settings, tmp_path / "bag", show_progress=False))
    assert run.scenario == "five_wedge" and run.leader == "robot1"
    assert run.parameters["formation.shape"] == "wedge"
    assert run.parameters["robot.wheel_radius"] == settings.values["robot.wheel_radius"]
    r = run.robots["robot2"]
    assert r.elapsed[0] == 0.0 and r.slot_velocity.shape == r.twist.shape == (r.t.size, 2)
    np.testing.assert_array_equal(r.twist[:, 1], r.yaw_rate)
    assert np.isfinite(r.slot_speed).all() and np.isfinite(r.speed).all()
