"""Data safety of bags: split files, chunk compression, crash recovery and `reindex`.

Offline: the bags come from ``simulate`` (the same messages the graph records); a recorder
killed mid-run is imitated by cutting an MCAP file short (the graph case, a real SIGKILL, is
test/graph/test_recorder_crash.py).
"""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from support import assert_consecutive_steps, complete_chunk_messages, payloads, run_cli

from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import open_bag
from ddmr_formation_ros.bag.reindex import reindex
from ddmr_formation_ros.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter
from ddmr_formation_ros.jobs.simulate import simulate
from ddmr_formation_ros.protocol import TF_AVAILABLE
from ddmr_formation_ros.settings import load_settings

DURATION = 6.0
STEPS = round(DURATION / 0.01) + 1
TOPICS = 22 + (2 if TF_AVAILABLE else 0)  # 6 per robot, /clock, 3 under /formation/, /tf(_static)


def _simulate(out: Path, **options: object) -> Path:
    settings, _ = load_settings("circle", None, {"scenario.duration": DURATION})
    return simulate(settings, out, show_progress=False, bag_options=options)


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An unsplit, uncompressed bag of the circle scenario."""
    return _simulate(tmp_path_factory.mktemp("plain") / "plain")


def _info(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_mcap_file(path: Path) -> tuple[int, int, int]:
    """Open one file with the mcap library: (messages, start ns, end ns), every one decoded."""
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, path
        assert len(summary.channels) == TOPICS, f"{path}: channels not repeated in every file"
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        n = 0
        for _, channel, _message, decoded in reader.iter_decoded_messages():
            assert channel.message_encoding == "cdr"
            assert decoded is not None
            n += 1
        stats = summary.statistics
        assert n == stats.message_count
        return n, stats.message_start_time, stats.message_end_time


def _check_split(bag: Path, plain: Path) -> dict:
    """The split bag holds exactly the plain bag's messages and says so in metadata.yaml."""
    info = _info(bag)
    names = [f"{bag.name}_{i}.mcap" for i in range(len(info["files"]))]
    assert len(names) >= 3
    assert info["relative_file_paths"] == names
    assert sorted(p.name for p in bag.iterdir()) == sorted([*names, "metadata.yaml"])
    for entry in info["files"]:
        n, start, end = _check_mcap_file(bag / entry["path"])
        assert entry["message_count"] == n > 0
        assert entry["starting_time"]["nanoseconds_since_epoch"] == start
        assert entry["duration"]["nanoseconds"] == end - start
    assert info["message_count"] == sum(f["message_count"] for f in info["files"])
    assert info["message_count"] == _info(plain)["message_count"]
    assert [t["message_count"] for t in info["topics_with_message_count"]] == [
        t["message_count"] for t in _info(plain)["topics_with_message_count"]
    ]
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == info["message_count"]
    assert payloads(bag) == payloads(plain)
    assert assert_consecutive_steps(bag) == STEPS
    return info


def test_split_by_duration(tmp_path: Path, plain: Path) -> None:
    bag = _simulate(tmp_path / "dur", max_bag_duration=2.0)
    info = _check_split(bag, plain)
    # rosbag2: a new file for the first message more than 2 s after the file's first one.
    starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in info["files"]]
    assert starts == [0, 2_010_000_000, 4_020_000_000]
    assert all(f["duration"]["nanoseconds"] <= 2_000_000_000 for f in info["files"])


def test_split_by_size(tmp_path: Path, plain: Path) -> None:
    limit = 1_200_000
    chunk = 200_000
    bag = _simulate(tmp_path / "size", max_bag_size=limit, chunk_size=chunk)
    info = _check_split(bag, plain)
    sizes = [(bag / f["path"]).stat().st_size for f in info["files"]]
    # Each file but the last reached the limit; none exceeds it by more than one chunk and
    # the summary (the check is made before each message on what is written, as rosbag2).
    assert all(s >= limit for s in sizes[:-1]), sizes
    assert all(s < limit + chunk + 100_000 for s in sizes), sizes


def test_zstd_chunks_are_readable_and_smaller(tmp_path: Path, plain: Path) -> None:
    bag = _simulate(tmp_path / "z", compression="zstd")
    info = _info(bag)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    path = bag / "z_0.mcap"
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    _check_mcap_file(path)
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == info["message_count"]
    assert payloads(bag) == payloads(plain)
    plain_size = (plain / "plain_0.mcap").stat().st_size
    assert path.stat().st_size * 4 < plain_size  # mostly zero covariances: ~10x here


def test_chunks_are_bounded(plain: Path) -> None:
    with (plain / "plain_0.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
        largest = max(len(m.data) for _, _, m in make_reader(f).iter_messages())
    assert summary is not None
    sizes = [c.uncompressed_size for c in summary.chunk_indexes]
    assert len(sizes) > 5
    # Closed at the first message that reaches the size: at most one message record (its
    # payload and a 31-byte record header) past it. The marker arrays are the largest
    # messages here (about 12 KiB with the robots' bodies and trails).
    assert largest < 64 * 1024
    assert all(DEFAULT_CHUNK_SIZE <= s < DEFAULT_CHUNK_SIZE + largest + 31 for s in sizes[:-1])


@pytest.mark.parametrize(
    ("name", "options"),
    [("plain", {}), ("split", {"max_bag_duration": 2.0, "compression": "zstd"})],
)
def test_reindex_reproduces_the_metadata_of_a_healthy_bag(
    tmp_path: Path, name: str, options: dict
) -> None:
    bag = _simulate(tmp_path / name, **options)
    before = (bag / "metadata.yaml").read_text()
    digests = {p.name: _digest(p) for p in bag.glob("*.mcap")}
    (bag / "metadata.yaml").unlink()
    r = run_cli("reindex", str(bag))
    assert r.returncode == 0, r.stderr
    assert f"{len(digests)} file(s)" in r.stdout and "recovered" not in r.stdout
    assert (bag / "metadata.yaml").read_text() == before  # same topics, counts, files
    assert {p.name: _digest(p) for p in bag.glob("*.mcap")} == digests  # not modified
    assert sorted(p.name for p in bag.iterdir()) == sorted([*digests, "metadata.yaml"])


@pytest.mark.parametrize("cut", [0.3, 0.6, 0.93])
def test_reindex_recovers_a_file_cut_short(tmp_path: Path, plain: Path, cut: float) -> None:
    bag = tmp_path / "crashed"
    bag.mkdir()
    original = (plain / "plain_0.mcap").read_bytes()
    damaged = original[: int(len(original) * cut)]
    (bag / "crashed_0.mcap").write_bytes(damaged)  # what a SIGKILL leaves: no metadata.yaml
    with pytest.raises(BagError, match="reindex"):
        open_bag(bag)
    expected = complete_chunk_messages(bag / "crashed_0.mcap")
    assert expected > 0

    r = run_cli("reindex", str(bag))
    assert r.returncode == 0, r.stderr
    # Every whole message: those of the complete chunks and those of the chunk cut short.
    recovered = int(re.search(r"recovered (\d+) messages", r.stdout).group(1))
    assert recovered >= expected
    expected = recovered
    assert (bag / "crashed_0.mcap.orig").read_bytes() == damaged
    n, _, _ = _check_mcap_file(bag / "crashed_0.mcap")
    assert n == expected == _info(bag)["message_count"]
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == expected
    steps = assert_consecutive_steps(bag)
    assert steps >= int(STEPS * cut) - 150  # at most about a chunk (~100 steps) lost
    # Byte for byte the messages the original holds.
    got, full = payloads(bag), payloads(plain)
    assert all(full[key] == value for key, value in got.items())

    # A second reindex finds the file complete and changes nothing.
    digest = _digest(bag / "crashed_0.mcap")
    r = run_cli("reindex", str(bag), "--no-backup")
    assert r.returncode == 0 and "complete" in r.stdout, r.stderr
    assert _digest(bag / "crashed_0.mcap") == digest


def test_reindex_keeps_compression_and_no_backup_when_told(tmp_path: Path) -> None:
    source = _simulate(tmp_path / "z", compression="zstd", max_bag_duration=2.0)
    last = source / "z_2.mcap"
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    (source / "metadata.yaml").unlink()
    result = reindex(source, backup=False)
    assert [f.recovered for f in result.files] == [False, False, True]
    assert not list(source.glob("*.orig"))
    with last.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert len(summary.channels) == TOPICS
    assert _info(source)["relative_file_paths"] == ["z_0.mcap", "z_1.mcap", "z_2.mcap"]
    assert assert_consecutive_steps(source) > 400


def test_a_file_killed_before_its_first_chunk_is_valid_but_empty(tmp_path: Path) -> None:
    bag = tmp_path / "early"
    writer = BagWriter(bag)
    writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    # The process dies here: header on disk, nothing else (the writer is never closed).
    header_only = (bag / "early_0.mcap").read_bytes()
    writer._writer.storage.bio.close()  # type: ignore[union-attr]
    assert header_only.startswith(b"\x89MCAP0\r\n")
    r = run_cli("reindex", str(bag))
    assert r.returncode == 0, r.stderr
    assert "recovered 0 messages" in r.stdout
    with open_bag(bag) as b:
        assert b.message_count == 0


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ("missing", "no such bag directory"),
        ("file", "not a bag directory"),
        ("no_mcap", "no .mcap file"),
        ("empty", "MCAP file is empty"),
        ("garbage", "not an MCAP file"),
        ("short", "not an MCAP file"),
    ],
)
def test_reindex_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, setup: str, message: str
) -> None:
    bag = tmp_path / "bag"
    if setup == "file":
        bag.write_text("hello")
    elif setup != "missing":
        bag.mkdir()
        (bag / "notes.txt").write_text("not a bag")
        if setup == "empty":
            (bag / "bag_0.mcap").write_bytes(b"")
        elif setup == "garbage":
            (bag / "bag_0.mcap").write_bytes(b"PK\x03\x04 this is a zip file")
        elif setup == "short":
            (bag / "bag_0.mcap").write_bytes(b"\x89MCA")
    before = sorted(p.name for p in bag.iterdir()) if bag.is_dir() else None
    r = run_cli("reindex", str(bag))
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr.count("\n") == 1 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    if before is not None:
        assert sorted(p.name for p in bag.iterdir()) == before  # nothing written


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--max-bag-size", "100"], "--max-bag-size must be 0 (no split) or at least 1024"),
        (["--max-bag-duration", "-1"], "--max-bag-duration must be a finite number >= 0"),
        (["--chunk-size", "0"], "--chunk-size must be an integer >= 1"),
    ],
)
def test_bad_bag_options_are_one_line_and_exit_2(
    tmp_path: Path, args: list[str], message: str
) -> None:
    r = run_cli("simulate", "--scenario", "circle", "--duration", "0.1", "--quiet",
                "--out", str(tmp_path / "x"), *args)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and message in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


def test_bag_writer_rejects_bad_options(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="compression must be one of none, zstd"):
        BagWriter(tmp_path / "a", compression="lz4")
    with pytest.raises(BagError, match="max_bag_size"):
        BagWriter(tmp_path / "b", max_bag_size=True)  # type: ignore[arg-type]
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
