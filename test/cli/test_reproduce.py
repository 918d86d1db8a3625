"""``ddmr-formation reproduce`` as a user runs it (subprocesses through the real ROS graph).

Two quick runs (1 s of sim time, two scenarios, composed, 3 noise seeds) into two directories
write the same bytes: REPORT.md, every PNG, the bags and the seed sweep's files; the report has
a row per robot and scenario and the paper's figures, and the disturbed scenario's mean and
interval over the seeds; a third run replaces an earlier output. Bad input (an --out that exists and
holds something else, an unknown scenario) ends with one line on stderr and exit status 2
before anything runs, and leaves nothing behind. PNG normalisation and the output-directory
rules are also checked without a run.
"""

from __future__ import annotations

import filecmp
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

from ddmr_formation_ros.jobs.reproduce import MARKER, ReproduceError, check_out, normalize_png
from ddmr_formation_ros.provenance import read_custom_data

CLI = str(Path(sys.executable).with_name("ddmr-formation"))
SCENARIOS = ("circle", "eight_disturbed")
FIGURES = ("paths.png", "tracking_errors.png", "wheel_speeds.png", "torques.png",
           "formation.png")
SEEDS = 3
QUICK = ("--duration", "1", "--scenarios", ",".join(SCENARIOS), "--composed", "--seeds",
         str(SEEDS))
SEED_FILES = ("runs.csv", "summary.json", "summary.md", "boxplot.png")


def run_cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    return subprocess.run([CLI, *args], capture_output=True, text=True, env=env,
                          timeout=timeout, check=False, stdin=subprocess.DEVNULL)


def tree(root: Path) -> list[str]:
    """Every file under root, relative, sorted."""
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def assert_one_line_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("ddmr-formation reproduce: error: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert proc.stdout == ""


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("reproduce")
    outs = (base / "first", base / "second")
    for out in outs:
        proc = run_cli("reproduce", "--out", str(out), *QUICK)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip() == str(out / "REPORT.md"), proc.stdout
        assert "[1/2] circle" in proc.stderr and "[2/2] eight_disturbed" in proc.stderr
    assert sorted(p.name for p in base.iterdir()) == ["first", "second"]  # no leftovers
    return outs


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_two_runs_write_the_same_bytes(two_runs: tuple[Path, Path]) -> None:
    first, second = two_runs
    files = tree(first)
    assert files == tree(second)
    expected = {"REPORT.md", MARKER} | {f"figures/{s}/{f}" for s in SCENARIOS for f in FIGURES}
    assert expected <= set(files), sorted(expected - set(files))
    for s in SCENARIOS:
        assert f"bags/{s}/metadata.yaml" in files and f"bags/{s}/{s}_0.mcap" in files
    seeds = [f for f in files if f.startswith("seeds/")]  # the disturbed scenario only
    assert seeds == [f"seeds/eight_disturbed/{f}" for f in sorted(SEED_FILES)], seeds
    pngs = [f for f in files if f.endswith(".png")]
    assert len(pngs) == len(SCENARIOS) * len(FIGURES) + 1
    for name in files:  # REPORT.md, every PNG, and the (canonical) bags
        assert filecmp.cmp(first / name, second / name, shallow=False), name
    for png in pngs:
        data = (first / png).read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n")
        assert b"tEXt" not in data and b"tIME" not in data and b"Matplotlib" not in data, png


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_report_has_every_row_and_no_run_specific_text(two_runs: tuple[Path, Path]) -> None:
    first, _ = two_runs
    report = (first / "REPORT.md").read_text(encoding="utf-8")
    head = next(line for line in report.splitlines() if line.startswith("| scenario | robot |"))
    met = [c.strip() for c in head.strip("|").split("|")].index("met")
    for s in SCENARIOS:
        for role, robot in (("R_L", "robot1"), ("R_F1", "robot2"), ("R_F2", "robot3")):
            rows = [line for line in report.splitlines()
                    if line.startswith(f"| `{s}` | {role} ({robot}) |")]
            assert len(rows) == 1, (s, robot)
            cells = [c.strip() for c in rows[0].strip("|").split("|")]
            mse = [float(cells[2]), float(cells[3])]  # MSE e_x, MSE e_y: numbers
            assert all(v >= 0 for v in mse)
            assert cells[met] in ("yes", "no")
        assert f"config/{s}.yaml" in report
        effort = report.split("## Effort and smoothness per robot and scenario", 1)[1]
        effort = effort.split(f"`{s}`:\n\n", 1)[1].split("\n\n", 1)[0].splitlines()
        assert effort[0].startswith("| robot | torque RMS (N m) |"), effort[0]
        assert [line.split("|")[1].strip() for line in effort[2:]] == [
            "R_L (robot1)", "R_F1 (robot2)", "R_F2 (robot3)"]
        for line in effort[2:]:  # torque RMS from the last sample (t = 1 s) on: a number
            assert float(line.split("|")[2]) > 0, line
        for f in FIGURES:
            assert f"](figures/{s}/{f})" in report
    for paper in ("4.5152e-10", "3.3945e-10", "1.0e-05", "1.1e-05", "4.5e-10", "1.0e-06"):
        assert paper in report, paper
    assert "ddmr-formation reproduce --out <out> --duration 1.0 --composed" in report
    assert f"--seeds {SEEDS}" in report
    assert "| `scenario.duration` | `1.0` | `188.5` | --duration |" in report
    assert "`noise.seed` = 1" in report
    for leak in (str(first), str(first.parent), os.uname().nodename, "real time", "KiB"):
        assert leak not in report, leak


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_report_gives_the_disturbed_mse_over_the_seeds(two_runs: tuple[Path, Path]) -> None:
    first, _ = two_runs
    report = (first / "REPORT.md").read_text(encoding="utf-8")
    section = report.split(f"## Over {SEEDS} noise seeds", 1)[1].split("\n## ", 1)[0]
    assert "offline core" in section and f"not {SEEDS} graph runs" in section
    assert ("ddmr-formation sweep --scenario eight_disturbed --seeds 3 --duration 1.0 --out "
            "<out>/seeds/eight_disturbed") in section
    assert "](seeds/eight_disturbed/boxplot.png)" in section
    assert "`circle`" not in section  # undisturbed: no seeds
    rows = [line for line in section.splitlines()
            if line.startswith(f"| `eight_disturbed`, seeds 1..{SEEDS} |")]
    assert [r.split("|")[2].strip() for r in rows] == ["R_L (robot1)", "R_F1 (robot2)",
                                                       "R_F2 (robot3)"]
    csv_rows = (first / "seeds" / "eight_disturbed" / "runs.csv").read_text().splitlines()
    head = csv_rows[0].split(",")
    assert len(csv_rows) == 1 + SEEDS * 3
    for k, row in enumerate(rows):
        cells = [c.strip() for c in row.strip("|").split("|")]
        mean_x, low, high = float(cells[2]), *map(float, cells[3].strip("[]").split(", "))
        assert low <= mean_x <= high and cells[6] == str(SEEDS)
        seed1 = dict(zip(head, csv_rows[1 + k].split(","), strict=True))  # the file's seed
        assert seed1["seed"] == "1" and f"{float(seed1['mse_x']):.4e}" == cells[7]
        assert f"{float(seed1['mse_y']):.4e}" == cells[8]  # the graph gives the same numbers
    assert "1.0e-05 (worst)" in rows[2]


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_bags_describe_themselves_without_run_specific_paths(two_runs: tuple[Path, Path]
                                                             ) -> None:
    first, _ = two_runs
    for s in SCENARIOS:
        custom = read_custom_data(first / "bags" / s)
        assert custom["scenario.name"] == s
        assert custom["noise.seed"] == "1"
        assert custom["command"] == ("ddmr-formation reproduce --out <out> --duration 1.0 "
                                     f"--composed --scenarios {','.join(SCENARIOS)} "
                                     f"--seeds {SEEDS}")
        assert "duration: 1.0" in custom["parameters"]
        for value in custom.values():
            assert str(first) not in value and str(first.parent) not in value


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_a_previous_output_is_replaced(two_runs: tuple[Path, Path]) -> None:
    first, second = two_runs
    proc = run_cli("reproduce", "--out", str(first), *QUICK, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert tree(first) == tree(second)
    assert filecmp.cmp(first / "REPORT.md", second / "REPORT.md", shallow=False)
    assert sorted(p.name for p in first.parent.iterdir()) == ["first", "second"]


def test_existing_non_empty_out_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n", encoding="utf-8")
    proc = run_cli("reproduce", "--out", str(out), *QUICK)
    assert_one_line_error(proc, str(out), "not empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_out_that_is_a_file_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "results"
    out.write_text("x", encoding="utf-8")
    proc = run_cli("reproduce", "--out", str(out), *QUICK)
    assert_one_line_error(proc, "not a directory")


def test_unknown_scenario_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "results"
    proc = run_cli("reproduce", "--out", str(out), "--duration", "1",
                   "--scenarios", "circle,square")
    assert_one_line_error(proc, "'square'", "circle_disturbed")
    assert not any(tmp_path.iterdir())


def test_bad_seeds_are_refused(tmp_path: Path) -> None:
    proc = run_cli("reproduce", "--out", str(tmp_path / "r"), *QUICK, "--seeds", "0")
    assert_one_line_error(proc, "--seeds 0")
    assert not any(tmp_path.iterdir())


def test_bad_duration_is_refused(tmp_path: Path) -> None:
    proc = run_cli("reproduce", "--out", str(tmp_path / "r"), "--duration", "-1",
                   "--scenarios", "circle")
    assert_one_line_error(proc, "scenario.duration")
    assert not any(tmp_path.iterdir())


def test_check_out_rules(tmp_path: Path) -> None:
    assert check_out(tmp_path / "absent") == "new"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert check_out(empty) == "empty"
    previous = tmp_path / "previous"
    (previous / "figures").mkdir(parents=True)
    (previous / MARKER).write_text("x", encoding="utf-8")
    (previous / "REPORT.md").write_text("x", encoding="utf-8")
    assert check_out(previous) == "previous"
    (previous / "extra.txt").write_text("mine", encoding="utf-8")  # not only reproduce's
    with pytest.raises(ReproduceError, match="not empty"):
        check_out(previous)
    other = tmp_path / "other"
    other.mkdir()
    (other / "REPORT.md").write_text("x", encoding="utf-8")  # no marker
    with pytest.raises(ReproduceError, match="not empty"):
        check_out(other)


def _chunk(kind: bytes, body: bytes) -> bytes:
    return (struct.pack(">I", len(body)) + kind + body
            + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))


def test_normalize_png_drops_text_and_time_only(tmp_path: Path) -> None:
    ihdr = _chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
    idat = _chunk(b"IDAT", zlib.compress(b"\x00\x00"))
    iend = _chunk(b"IEND", b"")
    text = _chunk(b"tEXt", b"Software\x00Matplotlib version3.x")
    stamp = _chunk(b"tIME", struct.pack(">HBBBBB", 2024, 1, 2, 3, 4, 5))
    phys = _chunk(b"pHYs", struct.pack(">IIB", 4724, 4724, 1))
    sig = b"\x89PNG\r\n\x1a\n"
    path = tmp_path / "a.png"
    path.write_bytes(sig + ihdr + text + phys + stamp + idat + iend)
    normalize_png(path)
    assert path.read_bytes() == sig + ihdr + phys + idat + iend
    normalize_png(path)  # idempotent
    assert path.read_bytes() == sig + ihdr + phys + idat + iend
    bad = tmp_path / "b.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ReproduceError):
        normalize_png(bad)


def test_matplotlib_renders_are_identical_after_normalisation(tmp_path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    paths = []
    for k in range(2):
        fig = Figure(figsize=(4, 3), dpi=100)
        FigureCanvasAgg(fig)
        fig.subplots().plot([0, 1, 2], [0, 1, 4], label="x")
        path = tmp_path / f"{k}.png"
        fig.savefig(path, format="png", dpi=100)
        normalize_png(path)
        paths.append(path)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert b"tEXt" not in paths[0].read_bytes()
