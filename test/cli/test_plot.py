"""``ddmr-formation plot BAG -o DIR`` as a user runs it (subprocesses).

A short simulated bag gives the five PNG figures (valid PNG files of a sensible size, other
files in DIR left alone, the written paths printed); a synthetic real-time-like bag with four
robots whose stamps differ per robot and per topic plots too; bad input ends with one line on
stderr, exit status 2 and no traceback, and creates nothing.
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from ddmr_formation_ros import messages
from ddmr_formation_ros.bag.writer import BagWriter
from ddmr_formation_ros.core.types import Pose2D, SlotReference, WheelState

CLI = str(Path(sys.executable).with_name("ddmr-formation"))
FIGURES = ("paths.png", "tracking_errors.png", "wheel_speeds.png", "torques.png",
           "formation.png")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    return subprocess.run([CLI, *args], capture_output=True, text=True, env=env, timeout=240,
                          check=False)


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the IHDR chunk; asserts the PNG signature."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE, path
    assert head[12:16] == b"IHDR", path
    return struct.unpack(">II", head[16:24])


def assert_figures(out: Path, stdout: str) -> None:
    """The five figures exist, are PNGs of a sensible size, and their paths were printed."""
    printed = [line for line in stdout.splitlines() if line.strip()]
    assert printed == [str(out / name) for name in FIGURES], stdout
    for name in FIGURES:
        path = out / name
        width, height = png_size(path)
        assert 900 <= width <= 3000 and 600 <= height <= 4000, (name, width, height)
        assert path.stat().st_size > 20_000, (name, path.stat().st_size)  # not blank
    assert not list(out.glob(".*.tmp")), list(out.iterdir())


def assert_one_line_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("ddmr-formation plot: error: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert proc.stdout == ""


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("plot") / "circle_disturbed"
    proc = run_cli("simulate", "--scenario", "circle_disturbed", "--duration", "2.0",
                   "--out", str(bag), "--quiet")
    assert proc.returncode == 0, proc.stderr
    return bag


def test_plot_writes_five_figures_and_keeps_other_files(short_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "figures"
    out.mkdir()
    keep = out / "notes.txt"
    keep.write_text("keep me\n", encoding="utf-8")
    (out / "paths.png").write_bytes(b"old")  # one of ours: replaced
    proc = run_cli("plot", str(short_bag), "-o", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert_figures(out, proc.stdout)
    assert keep.read_text(encoding="utf-8") == "keep me\n"
    assert sorted(p.name for p in out.iterdir()) == sorted([*FIGURES, "notes.txt"])


def test_plot_of_a_single_mcap_file_into_a_new_nested_directory(
    short_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / "a" / "b"
    proc = run_cli("plot", str(short_bag / "circle_disturbed_0.mcap"), "-o", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert_figures(out, proc.stdout)


def test_outline_follows_the_formations_slot_order() -> None:
    from ddmr_formation_ros.jobs.plot import _slot_chains, snapshot_times

    assert _slot_chains("wedge", 5) == [[3, 1, 0, 2, 4]]  # the V, open
    assert _slot_chains("triangle", 3) == [[1, 0, 2, 1]]
    assert _slot_chains("polygon", 4) == [[0, 1, 2, 3, 0]]
    assert _slot_chains("line", 3) == [[0, 1, 2]]
    assert _slot_chains("custom", 3) is None
    assert list(snapshot_times(20.0)) == [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5]


def _write_realtime_like_bag(path: Path, robots: int = 4, steps: int = 300) -> None:
    """A bag as a real-time run would record it: four robots on a 2 m circle, each robot's
    stamps offset from the others', references 3 ms after the ground truth they follow."""
    r_wheel, b = 0.025, 0.1
    radius, rate = 2.0, 0.2  # m, rad/s
    with BagWriter(path) as bag:
        handles = {}
        for i in range(robots):
            name = f"robot{i + 1}"
            for topic, msgtype in (("ground_truth", "nav_msgs/msg/Odometry"),
                                   ("reference", "trajectory_msgs/msg/MultiDOFJointTrajectory"),
                                   ("joint_states", "sensor_msgs/msg/JointState"),
                                   ("wheel_torque_cmd", "sensor_msgs/msg/JointState")):
                handles[name, topic] = bag.add_topic(f"/{name}/{topic}", msgtype)
        t_start = 1_700_000_000_000_000_000  # wall-clock stamps
        for k in range(steps):
            for i in range(robots):
                name = f"robot{i + 1}"
                stamp = t_start + k * 10_000_000 + i * 1_300_000
                t = (stamp - t_start) * 1e-9
                ring = radius + 0.4 * (i - robots / 2)
                phase = rate * t + 0.3 * i
                v, w = ring * rate, rate
                x, y = ring * math.cos(phase), ring * math.sin(phase)
                yaw = phase + math.pi / 2
                err = 0.01 * math.exp(-3 * t)
                pose = Pose2D(x + err, y - err, yaw + err, v, w)
                ref = SlotReference(x, y, yaw, -v * math.sin(phase), v * math.cos(phase), w,
                                    0.0, 0.0, 0.0)
                speeds = ((v + b * w) / r_wheel, (v - b * w) / r_wheel)
                wheels = WheelState(0.0, 0.0, *speeds, 0.01, 0.01)
                step = (
                    ("ground_truth", stamp, messages.encode_odometry(stamp, f"{name}/base_link",
                                                                     pose)),
                    ("joint_states", stamp, messages.encode_joint_state(stamp, wheels)),
                    ("reference", stamp + 3_000_000,
                     messages.encode_reference(stamp + 3_000_000, name, ref)),
                    ("wheel_torque_cmd", stamp + 4_000_000,
                     messages.encode_torque_command(stamp + 4_000_000, 0.01 + err, 0.01 - err)),
                )
                for topic, log_time, raw in step:
                    bag.write(handles[name, topic], log_time, raw)


def test_plot_of_a_realtime_bag_with_four_robots(tmp_path: Path) -> None:
    bag = tmp_path / "realtime_four"
    _write_realtime_like_bag(bag)
    out = tmp_path / "out"
    proc = run_cli("plot", str(bag), "-o", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert_figures(out, proc.stdout)


def _write_bag_without_robots(path: Path) -> None:
    with BagWriter(path) as bag:
        clock = bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(10):
            bag.write(clock, k * 10_000_000, messages.encode_clock(k * 10_000_000))


@pytest.mark.parametrize("case", ["text-file", "no-robots", "missing", "out-is-a-file"])
def test_plot_bad_input(case: str, short_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    if case == "text-file":
        bag = tmp_path / "notes.txt"
        bag.write_text("not a bag\n", encoding="utf-8")
        words = [str(bag), "not a bag"]
    elif case == "no-robots":
        bag = tmp_path / "clock_only"
        _write_bag_without_robots(bag)
        words = [str(bag), "no robot"]
    elif case == "missing":
        bag = tmp_path / "nowhere"
        words = [str(bag), "no such bag"]
    else:
        bag = short_bag
        out.write_text("mine\n", encoding="utf-8")
        words = [str(out), "not a directory"]
    proc = run_cli("plot", str(bag), "-o", str(out))
    assert_one_line_error(proc, *words)
    if case == "out-is-a-file":
        assert out.read_text(encoding="utf-8") == "mine\n"
    else:
        assert not out.exists()


@pytest.mark.parametrize("fmt, magic", [("png", PNG_SIGNATURE), ("pdf", b"%PDF"),
                                        ("svg", b"<?xml")])
def test_plot_formats(fmt: str, magic: bytes, short_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / fmt
    proc = run_cli("plot", str(short_bag), "-o", str(out), "--format", fmt, "--quiet")
    assert proc.returncode == 0, proc.stderr
    names = [f"{n.removesuffix('.png')}.{fmt}" for n in FIGURES]
    assert proc.stdout.split() == [str(out / n) for n in names]
    for name in names:
        assert (out / name).read_bytes().startswith(magic), name


def test_plot_dpi_scales_the_png(short_bag: Path, tmp_path: Path) -> None:
    proc = run_cli("plot", str(short_bag), "-o", str(tmp_path / "a"), "--dpi", "60", "--quiet")
    assert proc.returncode == 0, proc.stderr
    small = png_size(tmp_path / "a" / "torques.png")
    proc = run_cli("plot", str(short_bag), "-o", str(tmp_path / "b"), "--quiet")
    big = png_size(tmp_path / "b" / "torques.png")
    assert small[0] * 2 == big[0] and small[1] * 2 == big[1], (small, big)


def test_plot_overlays_a_second_run(short_bag: Path, tmp_path: Path) -> None:
    other = tmp_path / "stiffer"
    proc = run_cli("simulate", "--scenario", "circle_disturbed", "--duration", "2.0",
                   "-p", "controller.kp:=4000.0", "--out", str(other), "--quiet")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("plot", str(short_bag), str(other), "-o", str(tmp_path / "ab"), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert_figures(tmp_path / "ab", proc.stdout)


def test_plot_animate_writes_a_gif_with_the_frames(short_bag: Path, tmp_path: Path) -> None:
    from PIL import Image

    out = tmp_path / "anim"
    proc = run_cli("plot", str(short_bag), "-o", str(out), "--animate", "--frames", "12",
                   "--quiet")
    assert proc.returncode == 0, proc.stderr
    gif = out / "formation.gif"
    assert proc.stdout.split()[-1] == str(gif)
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames == 12


def test_plot_bad_format_gives_plots_usage(short_bag: Path, tmp_path: Path) -> None:
    proc = run_cli("plot", str(short_bag), "-o", str(tmp_path / "x"), "--format", "jpg")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("usage: ddmr-formation plot "), proc.stderr
    assert "--format" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()


def test_the_cli_formats_are_the_plot_modules() -> None:
    from ddmr_formation_ros.cli.plot import FORMATS as CLI_FORMATS
    from ddmr_formation_ros.jobs.plot import FORMATS as PLOT_FORMATS

    assert CLI_FORMATS == PLOT_FORMATS
