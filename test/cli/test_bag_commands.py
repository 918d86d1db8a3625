"""``ddmr-formation info``, ``metrics --compare`` and ``export`` as a user runs them, and their
answers to bad input: one stderr line naming the path or topic, exit 2, the bag unchanged."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import pytest
from support import run_cli, run_ok

from ddmr_formation_ros.bag.writer import BagWriter


def assert_one_line_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("ddmr-formation ") and "error" in lines[0], lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def snapshot(path: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under path (or of path itself)."""
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return {str(p.relative_to(path.parent)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in files}


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for name, scenario in (("circle", "circle"), ("eight", "eight_disturbed")):
        out[name] = root / name
        run_ok("simulate", "--scenario", scenario, "--duration", "0.3", "--out", str(out[name]),
           "--quiet")
    out["chatter"] = root / "chatter"
    with BagWriter(out["chatter"]) as bag:
        h = bag.add_topic("/chatter", "std_msgs/msg/String")
        bag.write(h, 5, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00\x00")
    return out


def test_info_text_and_json(bags: dict[str, Path]) -> None:
    text = run_ok("info", str(bags["circle"]))
    lines = text.splitlines()
    assert lines[0].startswith("Files:             circle_0.mcap (")
    assert "Storage id:        mcap" in lines and "ROS Distro:        jazzy" in lines
    assert "Duration:          0.300000000s" in lines
    assert "Messages:          " in text
    topic_lines = [x for x in lines if "Topic: " in x]
    assert any(x.endswith("Topic: /robot2/reference | Type: "
                          "trajectory_msgs/msg/MultiDOFJointTrajectory | Count: 31 | "
                          "Serialization Format: cdr") for x in topic_lines)
    info = json.loads(run_ok("info", str(bags["circle"]), "--json"))
    assert info["duration"] == {"ns": 300_000_000, "s": 0.3}
    assert info["start"]["ns"] == 0 and info["end"]["s"] == 0.3
    assert len(info["topics"]) == len(topic_lines)
    assert info["message_count"] == sum(t["count"] for t in info["topics"])
    assert info["size"] == (bags["circle"] / "circle_0.mcap").stat().st_size
    single = json.loads(run_ok("info", str(bags["circle"] / "circle_0.mcap"), "--json"))
    assert single["topics"] == info["topics"] and single["message_count"] == info["message_count"]
    other = json.loads(run_ok("info", str(bags["chatter"]), "--json"))  # not one of our bags
    assert other["topics"] == [{"name": "/chatter", "type": "std_msgs/msg/String", "count": 1,
                                "serialization_format": "cdr"}]


def test_metrics_compare(bags: dict[str, Path]) -> None:
    a = json.loads(run_ok("metrics", str(bags["circle"]), "--json"))
    b = json.loads(run_ok("metrics", str(bags["eight"]), "--json"))
    both = json.loads(run_ok("metrics", str(bags["circle"]), "--compare", str(bags["eight"]),
                         "--json"))
    assert both["a"] == {"bag": str(bags["circle"]), **a}
    assert both["b"] == {"bag": str(bags["eight"]), **b}
    for robot in ("robot1", "robot2", "robot3"):
        for key in ("mse_x", "mse_y", "max_abs_error", "rmse"):
            want = b["robots"][robot][key] / a["robots"][robot][key]
            assert both["ratio"]["robots"][robot][key] == pytest.approx(want, rel=1e-12)
    table = run_ok("metrics", str(bags["circle"]), "--compare", str(bags["eight"]))
    assert table.splitlines()[:2] == [f"A: {bags['circle']}", f"B: {bags['eight']}"]
    row = next(x for x in table.splitlines() if x.startswith("robot3     MSE e_y"))
    ra, rb = a["robots"]["robot3"]["mse_y"], b["robots"]["robot3"]["mse_y"]
    assert row.split()[-3:] == [f"{ra:.4e}", f"{rb:.4e}", f"{rb / ra:.3g}"]
    assert "formation" in table and "robot1-robot2" in table


def test_export_cli(bags: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "csv"
    text = run_ok("export", str(bags["circle"]), "--csv", str(out), "--topics",
              "/robot1/ground_truth", "robot1/wheel_torque_cmd")
    assert "/robot1/ground_truth: " in text and "(31 rows)" in text
    assert sorted(p.name for p in out.iterdir()) == ["robot1__ground_truth.csv",
                                                     "robot1__wheel_torque_cmd.csv"]
    with open(out / "robot1__wheel_torque_cmd.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0][:2] == ["time_s", "header.stamp.sec"] and "effort.1" in rows[0]
    assert [r[0] for r in rows[1:4]] == ["0.000000000", "0.010000000", "0.020000000"]


def test_export_tidy_cli(bags: dict[str, Path], tmp_path: Path) -> None:
    from ddmr_formation_ros.bag.tidy import COLUMNS, parquet_available

    out = tmp_path / "tidy"
    proc = run_cli("export", str(bags["eight"]), "--tidy", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    suffixes = [".csv", ".parquet"] if parquet_available() else [".csv"]
    assert proc.stdout.splitlines() == [f"robot{i}: {out / f'robot{i}{s}'} (31 rows)"
                                        for i in (1, 2, 3) for s in suffixes]
    assert "export eight: 0.3/0.3 s (100%)" in proc.stderr
    assert ("pyarrow is not importable" in proc.stderr) != parquet_available()
    with open(out / "robot3.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [name for name, _ in COLUMNS] and len(rows) == 32
    assert all(cell != "" for row in rows[1:] for cell in row)  # simulate records everything
    proc = run_cli("export", str(bags["eight"]), "--tidy", "--out", str(tmp_path / "q"),
                   "--quiet")
    assert proc.returncode == 0 and "export eight:" not in proc.stderr


@pytest.mark.parametrize("args", [
    ["--tidy"], ["--out", "DIR"], ["--tidy", "--out", "DIR", "--csv", "DIR2"],
    ["--tidy", "--out", "DIR", "--topics", "/robot1/odom"], [],
])
def test_export_usage_errors(bags: dict[str, Path], tmp_path: Path, args: list[str]) -> None:
    args = [str(tmp_path / a) if a.startswith("DIR") else a for a in args]
    assert_one_line_error(run_cli("export", str(bags["circle"]), *args), "--")
    assert sorted(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------ bad input


def _bad_bags(root: Path, good: Path) -> dict[str, tuple[Path, list[str]]]:
    """name -> (path, words the error line must hold)."""
    root.mkdir()
    out: dict[str, tuple[Path, list[str]]] = {}
    text = root / "notes.txt"
    text.write_text("not a bag\n")
    out["text-file"] = (text, ["notes.txt", "not a bag"])
    empty = root / "empty.mcap"
    empty.write_bytes(b"")
    out["empty-mcap"] = (empty, ["empty.mcap", "empty"])
    data = (good / "circle_0.mcap").read_bytes()
    cut = root / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    out["truncated-mcap"] = (cut, ["cut.mcap", "truncated"])
    cutdir = root / "cutdir"
    shutil.copytree(good, cutdir)
    (cutdir / "circle_0.mcap").write_bytes(data[: len(data) // 3])
    out["truncated-in-dir"] = (cutdir, ["cutdir", "truncated"])
    sqlite = root / "sqlite"
    sqlite.mkdir()
    (sqlite / "sqlite_0.db3").write_bytes(b"SQLite format 3\x00" + b"\x00" * 100)
    (sqlite / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: sqlite3\n"
        "  relative_file_paths: [sqlite_0.db3]\n")
    out["sqlite3"] = (sqlite, ["sqlite", "'sqlite3' is not mcap"])
    v42 = root / "v42"
    shutil.copytree(good, v42)
    meta = (v42 / "metadata.yaml").read_text().replace("version: 9", "version: 42", 1)
    (v42 / "metadata.yaml").write_text(meta)
    out["version-42"] = (v42, ["metadata.yaml", "version 42"])
    out["missing"] = (root / "nowhere", ["nowhere", "no such bag"])
    return out


BAD = ["text-file", "empty-mcap", "truncated-mcap", "truncated-in-dir", "sqlite3", "version-42",
       "missing"]


@pytest.fixture(scope="module")
def bad_bags(bags: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
             ) -> dict[str, tuple[Path, list[str]]]:
    return _bad_bags(tmp_path_factory.mktemp("bad") / "b", bags["circle"])


@pytest.mark.parametrize("case", BAD)
@pytest.mark.parametrize("command", ["info", "metrics", "compare", "export", "tidy"])
def test_bad_bag(bad_bags: dict[str, tuple[Path, list[str]]], bags: dict[str, Path],
                 tmp_path: Path, command: str, case: str) -> None:
    path, words = bad_bags[case]
    before = snapshot(path) if path.exists() else None
    args = {
        "info": ["info", str(path), "--json"],
        "metrics": ["metrics", str(path)],
        "compare": ["metrics", str(bags["circle"]), "--compare", str(path)],
        "export": ["export", str(path), "--csv", str(tmp_path / "out")],
        "tidy": ["export", str(path), "--tidy", "--out", str(tmp_path / "out")],
    }[command]
    assert_one_line_error(run_cli(*args), *words)
    assert (snapshot(path) if path.exists() else None) == before
    assert not (tmp_path / "out").exists()


def test_unknown_topic_and_bag_without_robots(bags: dict[str, Path], tmp_path: Path) -> None:
    before = snapshot(bags["circle"])
    out = tmp_path / "out"
    assert_one_line_error(run_cli("export", str(bags["circle"]), "--csv", str(out), "--topics",
                                  "/robot1/odom", "/robot9/odom"), "/robot9/odom", "no topic")
    assert not out.exists()
    assert_one_line_error(run_cli("metrics", str(bags["circle"]), "--compare",
                                  str(bags["chatter"])), str(bags["chatter"]), "no robot")
    assert_one_line_error(run_cli("metrics", str(bags["chatter"]), "--json"), "no robot")
    assert_one_line_error(run_cli("export", str(bags["chatter"]), "--tidy", "--out", str(out)),
                          str(bags["chatter"]), "no robot")
    assert not out.exists()
    out.mkdir()
    (out / "keep.txt").write_text("mine\n")
    assert_one_line_error(run_cli("export", str(bags["circle"]), "--csv", str(out)),
                          str(out), "not empty")
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert snapshot(bags["circle"]) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left
