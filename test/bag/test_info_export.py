"""The indexed read_run (equal to the record-by-record one), bag info and CSV export."""

from __future__ import annotations

import csv
import math
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message

from ddmr_formation_ros import conversions as conv
from ddmr_formation_ros import messages
from ddmr_formation_ros.analysis import metrics_from_run
from ddmr_formation_ros.bag import export as export_mod
from ddmr_formation_ros.bag import tidy as tidy_mod
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.export import csv_name, export_csv
from ddmr_formation_ros.bag.info import bag_info, format_info
from ddmr_formation_ros.bag.mcap_index import IndexUnusable, read_channels
from ddmr_formation_ros.bag.reader import (
    RobotRun,
    RunData,
    _read_run_indexed,
    _read_run_records,
    data_files,
    iter_messages,
    read_run,
)
from ddmr_formation_ros.bag.tidy import COLUMNS as TIDY_COLUMNS
from ddmr_formation_ros.bag.tidy import export_tidy
from ddmr_formation_ros.bag.writer import BagWriter
from ddmr_formation_ros.core.types import Pose2D, SlotReference, WheelState

MS = 1_000_000
ODOM = "nav_msgs/msg/Odometry"
REF = "trajectory_msgs/msg/MultiDOFJointTrajectory"
JS = "sensor_msgs/msg/JointState"
FIELDS = ("stamp_ns", "t", "elapsed", "x", "y", "yaw", "xd", "yd", "thetad", "torque",
          "wheel_speed", "yaw_rate", "yaw_rate_d", "speed_ref", "speed", "slot_velocity")


def pose(k: int, sign: float = 1.0) -> Pose2D:
    return Pose2D(sign * 0.01 * k, 0.02 * k, 0.3 * math.sin(0.1 * k) - 2.5, 0.5, 0.1)


def slot(k: int) -> SlotReference:
    return SlotReference(0.01 * k + 0.001, 0.02 * k - 0.002, 0.3 * math.sin(0.1 * k) - 2.5,
                         0.4, 0.3, 0.2, 0.0, 0.0, 0.0)


def assert_same_runs(a: RunData, b: RunData) -> None:
    """Bit for bit: same robots, same arrays (dtype, shape, bytes)."""
    assert a.names == b.names
    for name in a.names:
        for field in FIELDS:
            va, vb = getattr(a.robots[name], field), getattr(b.robots[name], field)
            if va is None or vb is None:
                assert va is None and vb is None, (name, field)
                continue
            assert va.dtype == vb.dtype and va.shape == vb.shape, (name, field)
            assert va.tobytes() == vb.tobytes(), (name, field)


def both_ways(path: Path) -> RunData:
    fast = _read_run_indexed(path, data_files(path))
    assert fast is not None, "the indexed path must be used"
    assert_same_runs(fast, _read_run_records(path))
    return fast


def odd_bag(path: Path, broken: bool = True, **options: object) -> None:
    """Messages that break the fixed layout or do not decode, among regular ones.

    robot1: wire-encoded throughout, but k=3 carries NaN x, k=4 a zero quaternion, k=5 a
    longer frame name (another layout), k=6 is rclpy-serialized (other padding, extra
    bytes), k=7 a truncated ground truth, k=8 a duplicate stamp (the later one wins), k=9 a
    big-endian flag; joint_states swap the joint order from k=5, torques have NaN at k=2.
    Commands carry the wheel-speed reference (velocity) at even k except 10, where it is NaN;
    k=11 has three velocities, the odd others none.
    robot2: references stamped 3 ms after the ground truth (real-time pairing). Without
    ``broken``, k=7 and k=9 are regular (every message then deserializes in rosbags).
    """
    with BagWriter(path, **options) as bag:
        h = {t: bag.add_topic(t, m) for t, m in (
            ("/robot1/ground_truth", ODOM), ("/robot1/reference", REF),
            ("/robot1/joint_states", JS), ("/robot1/wheel_torque_cmd", JS),
            ("/robot2/ground_truth", ODOM), ("/robot2/reference", REF),
            ("/chatter", "std_msgs/msg/String"))}
        for k in range(12):
            ns = k * 10 * MS
            gt = messages.encode_odometry(ns, "robot1/base_link", pose(k))
            if k == 3:
                gt = messages.encode_odometry(ns, "robot1/base_link",
                                          Pose2D(math.nan, 0.0, 0.0, 0.0, 0.0))
            elif k == 4:
                raw = bytearray(gt)
                struct.pack_into("<4d", raw, len(raw) - 8 * (36 + 6 + 36) - 32, 0.0, 0.0, 0.0, 0.0)
                gt = bytes(raw)
            elif k == 5:
                gt = messages.encode_odometry(ns, "robot1/a_longer_base_link", pose(k))
            elif k == 6:
                gt = serialize_message(conv.odometry(ns, "robot1", pose(k))) + b"\0" * 8
            elif k == 7 and broken:
                gt = gt[:100]
            elif k == 9 and broken:
                gt = gt[:1] + b"\x00" + gt[2:]
            bag.write(h["/robot1/ground_truth"], ns, gt)
            if k == 8:
                bag.write(h["/robot1/ground_truth"], ns,
                          messages.encode_odometry(ns, "robot1/base_link", pose(100)))
            ref = messages.encode_reference(ns, "robot1", slot(k))
            if k == 6:
                ref = serialize_message(conv.reference(ns, "robot1", slot(k)))
            bag.write(h["/robot1/reference"], ns, ref)
            wheels = WheelState(0.1 * k, 0.2 * k, 1.0 + k, 2.0 + k, 0.0, 0.0)
            js = messages.encode_joint_state(ns, wheels)
            if k >= 5:
                msg = conv.joint_state(ns, wheels)
                msg.name = list(reversed(msg.name))
                msg.position, msg.velocity = msg.position[::-1], msg.velocity[::-1]
                msg.effort = msg.effort[::-1]
                js = conv.serialize(msg)
            bag.write(h["/robot1/joint_states"], ns, js)
            tau = (math.nan, 1.0) if k == 2 else (0.1 * k, -0.1 * k)
            eta = (3.0 + k, 4.0 + k) if k % 2 == 0 else None
            cmd = messages.encode_torque_command(ns, *tau, (math.nan, 1.0) if k == 10 else eta)
            if k == 11:
                msg = conv.torque_command(ns, *tau)
                msg.velocity = [1.0, 2.0, 3.0]
                cmd = conv.serialize(msg)
            bag.write(h["/robot1/wheel_torque_cmd"], ns, cmd)
            bag.write(h["/robot2/ground_truth"], ns,
                      messages.encode_odometry(ns, "robot2/base_link", pose(k, -1.0)))
            bag.write(h["/robot2/reference"], ns + 3 * MS,
                      messages.encode_reference(ns + 3 * MS, "robot2", slot(k)))
            bag.write(h["/chatter"], ns, conv.serialize(_string(f"hello, {k}")))


def _string(text: str) -> object:
    from std_msgs.msg import String

    return String(data=text)


# ------------------------------------------------------------------------------ read_run


def test_indexed_read_run_equals_records_on_odd_messages(tmp_path: Path) -> None:
    odd_bag(tmp_path / "odd")
    run = both_ways(tmp_path / "odd")
    r1 = run.robots["robot1"]
    assert r1.stamp_ns.tolist() == [k * 10 * MS for k in range(12)]
    row = {int(s) // (10 * MS): i for i, s in enumerate(r1.stamp_ns)}
    for k in (3, 4, 7, 9):  # NaN x, zero quaternion, truncated, big-endian flag
        assert np.isnan(r1.yaw[row[k]]), k
    assert not np.isnan(r1.yaw[[row[k] for k in (0, 1, 2, 5, 6, 8, 10, 11)]]).any()
    assert r1.x[row[5]] == pose(5).x and r1.x[row[6]] == pose(6).x  # other layouts decode
    assert r1.x[row[8]] == pose(100).x  # the later message of a stamp wins
    assert r1.torque is not None and np.isnan(r1.torque[row[2]]).all()
    assert r1.wheel_speed is not None
    np.testing.assert_array_equal(r1.wheel_speed[row[10]], [11.0, 12.0])  # mapped by name
    assert r1.speed_ref is not None and r1.speed_ref.shape == (12, 2)
    for k in range(12):
        if k % 2 == 0 and k not in (2, 10):
            np.testing.assert_array_equal(r1.speed_ref[row[k]], [3.0 + k, 4.0 + k])
        else:  # torques NaN (2), velocity NaN (10), three values (11), none (odd)
            assert np.isnan(r1.speed_ref[row[k]]).all(), k
    np.testing.assert_array_equal(r1.torque[row[10]], [1.0, -1.0])  # the torques stay
    np.testing.assert_array_equal(r1.torque[row[11]], [0.1 * 11, -0.1 * 11])
    assert r1.yaw_rate[row[0]] == pose(0).omega and np.isnan(r1.yaw_rate[row[3]])
    assert (r1.yaw_rate_d == slot(0).omega).all()
    r2 = run.robots["robot2"]  # paired with the latest reference before, moved forward
    assert r2.stamp_ns.tolist() == [k * 10 * MS for k in range(1, 12)]
    np.testing.assert_allclose(r2.xd[0], slot(0).x + slot(0).vx * 0.007)
    assert (r2.yaw_rate_d == slot(0).omega).all()  # the reference's, also when moved forward
    assert r2.torque is None and r2.wheel_speed is None and r2.speed_ref is None


def test_indexed_read_run_on_split_zstd_bag_and_single_file(tmp_path: Path) -> None:
    odd_bag(tmp_path / "plain")
    odd_bag(tmp_path / "split", max_bag_duration=0.05, chunk_size=2000, compression="zstd")
    assert len(data_files(tmp_path / "split")) > 1
    assert_same_runs(both_ways(tmp_path / "split"), both_ways(tmp_path / "plain"))
    single = tmp_path / "plain" / "plain_0.mcap"
    assert_same_runs(both_ways(single), read_run(tmp_path / "plain"))


@pytest.mark.parametrize("scenario", ["circle", "eight_disturbed"])
def test_indexed_read_run_equals_records_on_simulated_bag(tmp_path: Path, scenario: str
                                                          ) -> None:
    from ddmr_formation_ros.jobs.simulate import simulate
    from ddmr_formation_ros.settings import load_settings

    settings, _ = load_settings(scenario, None, {"scenario.duration": 1.0})
    simulate(settings, tmp_path / "bag", show_progress=False)
    run = both_ways(tmp_path / "bag")
    assert run.names == ["robot1", "robot2", "robot3"]
    assert run.robots["robot1"].stamp_ns.size == 101
    for r in run.robots.values():  # the controller's eta_d, on every row
        assert r.speed_ref is not None and np.isfinite(r.speed_ref).all()
        assert np.isfinite(r.yaw_rate).all() and np.isfinite(r.yaw_rate_d).all()


def test_unusable_index_falls_back_to_records(tmp_path: Path) -> None:
    odd_bag(tmp_path / "b")
    data = tmp_path / "b" / "b_0.mcap"
    raw = bytearray(data.read_bytes())
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bytes(raw[: len(raw) // 2]))
    with pytest.raises(IndexUnusable):
        read_channels(cut, lambda t: True)
    with pytest.raises(BagError, match=r"cut\.mcap"):
        read_run(cut)


# ---------------------------------------------------------------------------------- info


def test_info_of_directory_and_single_file(tmp_path: Path) -> None:
    odd_bag(tmp_path / "odd", max_bag_duration=0.05)
    info = bag_info(tmp_path / "odd")
    meta = yaml.safe_load((tmp_path / "odd" / "metadata.yaml").read_text())
    meta = meta["rosbag2_bagfile_information"]
    assert [f.name for f in info.files] == meta["relative_file_paths"]
    assert len(info.files) > 1
    assert info.size == sum((tmp_path / "odd" / f.name).stat().st_size for f in info.files)
    assert (info.storage_identifier, info.ros_distro, info.version) == ("mcap", "jazzy", 9)
    assert (info.start_ns, info.end_ns) == (0, 113 * MS)
    assert info.message_count == 12 * 7 + 1
    counts = {t.name: t.count for t in info.topics}
    assert counts["/robot1/ground_truth"] == 13 and counts["/chatter"] == 12
    text = format_info(info)
    assert "Topic: /chatter | Type: std_msgs/msg/String | Count: 12 | Serialization Format: cdr" \
        in text
    assert "Duration:          0.113000000s" in text
    assert "End:               Jan  1 1970 00:00:00.113000000 UTC (0.113000000)" in text
    first = tmp_path / "odd" / info.files[0].name
    one = bag_info(first)
    assert (one.ros_distro, one.version, one.start_ns) == ("jazzy", 9, 0)
    assert one.message_count == sum(t.count for t in one.topics) < info.message_count
    assert one.to_json()["files"] == [{"name": first.name, "size": first.stat().st_size}]


# -------------------------------------------------------------------------------- export


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_export_flattens_every_field(tmp_path: Path) -> None:
    odd_bag(tmp_path / "b", broken=False)
    result = export_csv(tmp_path / "b", tmp_path / "csv")
    names = sorted(p.name for p in (tmp_path / "csv").iterdir())
    assert names == sorted(csv_name(t) for t in result.files)
    assert "robot1__ground_truth.csv" in names and "chatter.csv" in names
    head, rows = read_csv(tmp_path / "csv" / "robot2__ground_truth.csv")
    assert head[:4] == ["time_s", "header.stamp.sec", "header.stamp.nanosec", "header.frame_id"]
    assert [h for h in head if h.startswith("pose.covariance.")] == [
        f"pose.covariance.{i}" for i in range(36)]
    assert "pose.pose.position.x" in head and "twist.twist.angular.z" in head
    msgs = list(iter_messages(tmp_path / "b", ["/robot2/ground_truth"]))
    assert len(rows) == len(msgs) == 12
    col = head.index("pose.pose.position.x")
    for row, (_, _, log_time, msg) in zip(rows, msgs, strict=True):
        assert row[0] == f"{log_time // 10**9}.{log_time % 10**9:09d}"
        assert float(row[col]) == msg.pose.pose.position.x  # exact round trip
    head, rows = read_csv(tmp_path / "csv" / "chatter.csv")
    assert head == ["time_s", "data"] and rows[3] == ["0.030000000", "hello, 3"]
    head, rows = read_csv(tmp_path / "csv" / "robot1__joint_states.csv")
    assert {"name.0", "name.1", "velocity.0", "velocity.1"} <= set(head)
    assert rows[5][head.index("name.0")] == "left_wheel_joint"


def test_export_selected_topics_and_refusals(tmp_path: Path) -> None:
    odd_bag(tmp_path / "b")  # broken messages only on /robot1/ground_truth
    export_csv(tmp_path / "b", tmp_path / "one", ["chatter", "/robot1/reference"])
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == [
        "chatter.csv", "robot1__reference.csv"]
    with pytest.raises(BagError, match="/nope"):
        export_csv(tmp_path / "b", tmp_path / "two", ["/nope"])
    with pytest.raises(BagError, match="not empty"):
        export_csv(tmp_path / "b", tmp_path / "one")
    with pytest.raises(BagError, match="inside the bag"):
        export_csv(tmp_path / "b", tmp_path / "b" / "csv")
    (tmp_path / "empty").mkdir()
    export_csv(tmp_path / "b", tmp_path / "empty", ["/chatter"])  # an empty target is fine
    assert [p.name for p in (tmp_path / "empty").iterdir()] == ["chatter.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "empty", "one"]


def test_export_leaves_nothing_on_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    odd_bag(tmp_path / "b")
    calls = {"n": 0}
    original = export_mod._TopicCsv.write

    def failing(self: export_mod._TopicCsv, log_time: int, msg: object) -> None:
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        original(self, log_time, msg)

    monkeypatch.setattr(export_mod._TopicCsv, "write", failing)
    with pytest.raises(KeyboardInterrupt):
        export_csv(tmp_path / "b", tmp_path / "csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    monkeypatch.setattr(export_mod._TopicCsv, "write", original)
    with pytest.raises(BagError, match="/robot1/ground_truth"):  # a truncated message
        export_csv(tmp_path / "b", tmp_path / "csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_export_grows_columns_for_longer_sequences(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as bag:
        h = bag.add_topic("/js", JS)
        for k, n in enumerate((1, 3, 2)):
            msg = conv.joint_state(k * MS, WheelState(0, 0, 0, 0, 0, 0))
            msg.name = [f"j{i}" for i in range(n)]
            msg.position, msg.velocity, msg.effort = [float(k)] * n, [], []
            bag.write(h, k * MS, conv.serialize(msg))
    export_csv(tmp_path / "b", tmp_path / "csv")
    head, rows = read_csv(tmp_path / "csv" / "js.csv")
    assert head[-2:] == ["name.2", "position.2"] or set(head[-4:]) == {
        "name.1", "name.2", "position.1", "position.2"}
    assert all(len(r) == len(head) for r in rows)
    assert rows[0][head.index("name.2")] == "" and rows[1][head.index("name.2")] == "j2"
    assert rows[2][head.index("position.1")] == "2.0"


# --------------------------------------------------------------------------- tidy export


def _simulated(path: Path, scenario: str = "eight_disturbed", duration: float = 1.0) -> Path:
    from ddmr_formation_ros.jobs.simulate import simulate
    from ddmr_formation_ros.settings import load_settings

    settings, _ = load_settings(scenario, None, {"scenario.duration": duration})
    simulate(settings, path, show_progress=False)
    return path


def _expected_columns(r: RobotRun) -> dict[str, np.ndarray]:
    """What the tidy table of robot r must hold, from read_run's arrays directly."""
    return {"t": r.stamp_ns / 1e9, "x": r.x, "y": r.y, "yaw": r.yaw, "x_d": r.xd, "y_d": r.yd,
            "yaw_d": r.thetad, "e_x": r.xd - r.x, "e_y": r.yd - r.y,
            "eta_r": r.wheel_speed[:, 0], "eta_l": r.wheel_speed[:, 1],
            "eta_d_r": r.speed_ref[:, 0], "eta_d_l": r.speed_ref[:, 1],
            "tau_r": r.torque[:, 0], "tau_l": r.torque[:, 1]}


def test_tidy_csv_holds_read_run_exactly(tmp_path: Path) -> None:
    bag = _simulated(tmp_path / "bag")
    result = export_tidy(bag, tmp_path / "tidy", show_progress=False, parquet=False)
    run = read_run(bag)
    assert sorted(p.name for p in (tmp_path / "tidy").iterdir()) == [
        "robot1.csv", "robot2.csv", "robot3.csv"]
    assert result.files == {n: [f"{n}.csv"] for n in run.names} and not result.parquet
    for name, r in run.robots.items():
        head, rows = read_csv(tmp_path / "tidy" / f"{name}.csv")
        assert head == [c for c, _ in TIDY_COLUMNS] == list(_expected_columns(r))
        assert len(rows) == result.rows[name] == r.t.size == 101
        assert [row[0] for row in rows] == [export_mod.time_text(s) for s in r.stamp_ns]
        got = np.array([[float(c) for c in row] for row in rows])
        want = np.column_stack(list(_expected_columns(r).values()))
        assert np.array_equal(got, want)  # every double exactly
    m = metrics_from_run(run).robots["robot2"]  # the errors are the metrics' errors
    head, rows = read_csv(tmp_path / "tidy" / "robot2.csv")
    e_x = np.array([float(row[head.index("e_x")]) for row in rows])
    e_y = np.array([float(row[head.index("e_y")]) for row in rows])
    assert float(np.mean(e_x**2)) == m.mse_x and float(np.mean(e_y**2)) == m.mse_y


def test_tidy_parquet_equals_the_csv(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    bag = _simulated(tmp_path / "bag", "circle", 0.5)
    result = export_tidy(bag, tmp_path / "tidy", show_progress=False)
    assert result.parquet and result.files["robot1"] == ["robot1.csv", "robot1.parquet"]
    run = read_run(bag)
    for name, r in run.robots.items():
        table = pq.read_table(tmp_path / "tidy" / f"{name}.parquet")
        assert table.column_names == [c for c, _ in TIDY_COLUMNS]
        for column, want in _expected_columns(r).items():
            got = table.column(column).to_numpy()
            assert got.dtype == np.float64 and np.array_equal(got, want), column
        meta = table.schema.metadata
        assert meta[b"column.e_x"].decode().endswith("(m)")


def test_tidy_without_pyarrow(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    for name in ("pyarrow", "pyarrow.parquet"):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError
    assert not tidy_mod.parquet_available()
    bag = _simulated(tmp_path / "bag", "circle", 0.3)
    with pytest.raises(BagError, match="pyarrow"):
        export_tidy(bag, tmp_path / "tidy", show_progress=False, parquet=True)
    assert not (tmp_path / "tidy").exists()
    result = export_tidy(bag, tmp_path / "tidy", show_progress=False)
    assert not result.parquet
    assert sorted(p.name for p in (tmp_path / "tidy").iterdir()) == [
        "robot1.csv", "robot2.csv", "robot3.csv"]


def test_tidy_missing_values_refusals_and_interrupt(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    odd_bag(tmp_path / "b")  # broken messages on /robot1/ground_truth, no torques of robot2
    run = read_run(tmp_path / "b")
    export_tidy(tmp_path / "b", tmp_path / "tidy", show_progress=False, parquet=False)
    for name, r in run.robots.items():
        head, rows = read_csv(tmp_path / "tidy" / f"{name}.csv")
        cols = tidy_mod.robot_columns(r)
        assert len(rows) == r.t.size
        for j, column in enumerate(head):
            for row, value in zip(rows, cols[column], strict=True):
                assert row[j] == "" if math.isnan(value) else float(row[j]) == value
    _, rows = read_csv(tmp_path / "tidy" / "robot2.csv")
    assert all(row[-6:] == [""] * 6 for row in rows)  # no joint_states nor torques
    _, rows = read_csv(tmp_path / "tidy" / "robot1.csv")
    assert any(row[1] == "" for row in rows)  # the ground truth that did not decode
    with pytest.raises(BagError, match="not empty"):
        export_tidy(tmp_path / "b", tmp_path / "tidy", show_progress=False)
    with pytest.raises(BagError, match="no robot"):
        with BagWriter(tmp_path / "chatter") as bag:
            h = bag.add_topic("/chatter", "std_msgs/msg/String")
            bag.write(h, 5, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00\x00")
        export_tidy(tmp_path / "chatter", tmp_path / "none", show_progress=False)
    calls = {"n": 0}
    original = tidy_mod._csv_rows

    def failing(*args: object) -> list:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return original(*args)

    monkeypatch.setattr(tidy_mod, "_csv_rows", failing)
    with pytest.raises(KeyboardInterrupt):
        export_tidy(tmp_path / "b", tmp_path / "cut", show_progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "chatter", "tidy"]


def test_tidy_progress_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _simulated(tmp_path / "bag", "circle", 12.0)  # three slices of CHUNK_S
    export_tidy(bag, tmp_path / "tidy", parquet=False)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("export bag: 5.0/12.0 s (42%)")
    assert err[-1].startswith("export bag: 12.0/12.0 s (100%)")
    export_tidy(bag, tmp_path / "quiet", show_progress=False, parquet=False)
    assert capsys.readouterr().err == ""


def test_tidy_file_names_of_nested_namespaces(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as bag:
        for robot in ("team/a", "team__a", ".."):
            gt = bag.add_topic(f"/{robot}/ground_truth", ODOM)
            ref = bag.add_topic(f"/{robot}/reference", REF)
            for k in range(3):
                bag.write(gt, k * MS, messages.encode_odometry(k * MS, "base_link", pose(k)))
                bag.write(ref, k * MS, messages.encode_reference(k * MS, robot, slot(k)))
    result = export_tidy(tmp_path / "b", tmp_path / "tidy", show_progress=False, parquet=False)
    assert result.files == {"..": ["...csv"], "team/a": ["team__a.csv"],
                            "team__a": ["team__a_2.csv"]}
    assert sorted(p.name for p in (tmp_path / "tidy").iterdir()) == [
        "...csv", "team__a.csv", "team__a_2.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "tidy"]
