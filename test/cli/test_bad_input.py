"""Bad input to ``ddmr-formation``: one stderr line naming the fault, exit 2, nothing left behind.

Each case runs the real command line as a subprocess and checks: exit status 2, no traceback,
exactly one non-empty line on stderr that names what is wrong, and the ``--out`` directory
not created (or, when it existed empty, still empty).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

CLI = str(Path(sys.executable).with_name("ddmr-formation"))

GOOD_HEAD = "/**:\n  ros__parameters:\n"


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    return subprocess.run(
        [CLI, *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=120, check=False
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *words: str) -> str:
    """Exit 2, no traceback, one non-empty stderr line holding every word; return the line."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith("ddmr-formation "), line
    assert "error" in line, line
    for word in words:
        assert word in line, (word, line)
    return line


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------------- simulate

# (id, args before --out (a callable of tmp_path for files), words the error line must hold)
SIMULATE_CASES = [
    ("unknown-scenario", lambda d: ["--scenario", "no_such_scenario"],
     ["no_such_scenario", "unknown scenario", "circle"]),
    ("missing-config", lambda d: ["--config", str(d / "missing.yaml")],
     ["missing.yaml", "does not exist"]),
    ("malformed-yaml",
     lambda d: ["--config", str(write(d / "bad.yaml", GOOD_HEAD + "    a: [1, 2\n"))],
     ["bad.yaml", "not valid YAML"]),
    ("no-ros-parameters",
     lambda d: ["--config", str(write(d / "flat.yaml", "scenario:\n  duration: 2.0\n"))],
     ["flat.yaml", "ros__parameters"]),
    ("empty-config", lambda d: ["--config", str(write(d / "empty.yaml", ""))],
     ["empty.yaml", "not a ROS 2 parameter file"]),
    ("string-duration-in-file",
     lambda d: ["--config", str(write(d / "duration.yaml", GOOD_HEAD + "    scenario:\n"
                                      "      duration: two seconds\n"))],
     ["scenario.duration", "must be a number", "two seconds"]),
    ("string-duration-via-p", lambda d: ["--scenario", "circle", "-p", "scenario.duration:=abc"],
     ["scenario.duration", "must be a number"]),
    ("nan-in-file",
     lambda d: ["--config", str(write(d / "nan.yaml", GOOD_HEAD + "    robot:\n"
                                      "      body_mass: .nan\n"))],
     ["robot.body_mass", "finite"]),
    ("inf-in-file",
     lambda d: ["--config", str(write(d / "inf.yaml", GOOD_HEAD + "    controller:\n"
                                      "      kp: .inf\n"))],
     ["controller.kp", "finite"]),
    ("minus-inf-via-p", lambda d: ["--scenario", "circle", "-p", "robot.half_axle:=-.inf"],
     ["robot.half_axle", "finite"]),
    ("nan-via-p", lambda d: ["--scenario", "circle", "-p", "scenario.duration:=.nan"],
     ["scenario.duration", "finite"]),
    ("unknown-parameter", lambda d: ["--scenario", "circle", "-p", "controller.kq:=400.0"],
     ["controller.kq", "unknown parameter"]),
    ("p-without-assignment", lambda d: ["--scenario", "circle", "-p", "controller.kp=400"],
     ["controller.kp=400", "NAME:=VALUE"]),
    ("duration-below-one-period", lambda d: ["--scenario", "circle", "--duration", "0.001"],
     ["scenario.duration", "control_period"]),
    # PyYAML alone reads 1e-3 as a string; ROS 2 reads it as a number, and so must we: the
    # error is about the sign, not the type.
    ("exponent-form-is-a-number",
     lambda d: ["--scenario", "circle", "-p", "robot.body_mass:=-1e-3"],
     ["robot.body_mass", "must be > 0"]),
]
for _name in ("robot.body_mass", "robot.wheel_radius", "robot.half_axle",
              "controller.control_point"):
    for _value in ("0.0", "-0.05"):
        SIMULATE_CASES.append(
            (f"{_name}={_value}", lambda d, n=_name, v=_value: ["--scenario", "circle", "-p",
                                                                  f"{n}:={v}"],
             [_name, "> 0", _value])
        )


@pytest.fixture(scope="module")
def simulate_results(
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, tuple[subprocess.CompletedProcess, Path]]:
    """Every case of SIMULATE_CASES run at once (independent processes): id -> (result, out)."""
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    started = {}
    for case_id, args, _ in SIMULATE_CASES:
        root = tmp_path_factory.mktemp("bad")
        out = root / "bag"
        given = args(root)
        # A short run should the case be accepted by mistake (--duration overrides the
        # parameter, so not where the case itself is about scenario.duration).
        short = [] if any("duration" in a for a in given) else ["--duration", "0.5"]
        cmd = [CLI, "simulate", *short, *given, "--out", str(out), "--quiet"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env)
        started[case_id] = (cmd, proc, out)
    results = {}
    for case_id, (cmd, proc, out) in started.items():
        stdout, stderr = proc.communicate(timeout=180)
        results[case_id] = (subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr), out)
    return results


@pytest.mark.parametrize(("case_id", "words"), [(c, w) for c, _, w in SIMULATE_CASES],
                         ids=[c[0] for c in SIMULATE_CASES])
def test_simulate_bad_input(simulate_results, case_id: str, words: list[str]) -> None:
    proc, out = simulate_results[case_id]
    assert_one_line_error(proc, *words)
    assert not out.exists(), sorted(out.iterdir()) if out.is_dir() else out
    assert proc.stdout == ""


@pytest.mark.parametrize(
    "args",
    [
        ["--scenario", "circle", "-p", "robot.body_mass:=.nan"],
        ["--scenario", "circle", "-p", "no.such:=1"],
        ["--scenario", "nope"],
    ],
    ids=["nan", "unknown-parameter", "unknown-scenario"],
)
def test_empty_out_directory_stays_empty(tmp_path: Path, args: list[str]) -> None:
    out = tmp_path / "bag"
    out.mkdir()
    proc = run_cli("simulate", *args, "--duration", "0.5", "--out", str(out), "--quiet")
    assert_one_line_error(proc)
    assert out.is_dir() and list(out.iterdir()) == []


def _snapshot(path: Path) -> dict[str, tuple[str, int]]:
    return {
        p.name: (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
        for p in sorted(path.iterdir())
    }


@pytest.fixture(scope="module")
def existing_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("existing") / "bag"
    proc = run_cli("simulate", "--scenario", "circle", "--duration", "0.1", "--out", str(bag),
                   "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert (bag / "metadata.yaml").is_file() and (bag / "bag_0.mcap").is_file()
    return bag


def test_out_directory_holding_a_bag_is_refused_and_unchanged(existing_bag: Path) -> None:
    before = _snapshot(existing_bag)
    proc = run_cli("simulate", "--scenario", "circle_disturbed", "--duration", "0.1", "--out",
                   str(existing_bag), "--quiet")
    assert_one_line_error(proc, str(existing_bag), "not empty")
    assert _snapshot(existing_bag) == before


def test_out_path_that_is_a_file_is_refused_and_unchanged(tmp_path: Path) -> None:
    target = write(tmp_path / "notes.txt", "keep me\n")
    proc = run_cli("simulate", "--scenario", "circle", "--duration", "0.1", "--out", str(target),
                   "--quiet")
    assert_one_line_error(proc, str(target), "not a directory")
    assert target.read_text() == "keep me\n"


# ---------------------------------------------------------------------------------- metrics


def test_metrics_on_a_text_file(tmp_path: Path) -> None:
    path = write(tmp_path / "notes.txt", "not a bag\n")
    assert_one_line_error(run_cli("metrics", str(path)), str(path), "not a bag")


def test_metrics_on_an_empty_file(tmp_path: Path) -> None:
    path = write(tmp_path / "run.mcap", "")
    assert_one_line_error(run_cli("metrics", str(path), "--json"), str(path), "empty")


def test_metrics_on_an_empty_file_without_suffix(tmp_path: Path) -> None:
    path = write(tmp_path / "run", "")
    assert_one_line_error(run_cli("metrics", str(path)), str(path), "not a bag")


def test_metrics_on_garbage_mcap(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)))
    assert_one_line_error(run_cli("metrics", str(path)), str(path))


def test_metrics_on_a_directory_without_metadata(tmp_path: Path) -> None:
    path = tmp_path / "somedir"
    path.mkdir()
    write(path / "readme.txt", "hello\n")
    assert_one_line_error(run_cli("metrics", str(path), "--json"), str(path), "metadata.yaml")


def test_metrics_on_a_bag_with_its_metadata_removed(tmp_path: Path, existing_bag: Path) -> None:
    copy = tmp_path / "bag"
    copy.mkdir()
    (copy / "bag_0.mcap").write_bytes((existing_bag / "bag_0.mcap").read_bytes())
    # As rosbag2 does, a directory without metadata.yaml is read from its MCAP files.
    got = run_cli("metrics", str(copy), "--json")
    want = run_cli("metrics", str(existing_bag), "--json")
    assert got.returncode == want.returncode == 0, got.stderr
    assert json.loads(got.stdout) == json.loads(want.stdout)
    assert not (copy / "metadata.yaml").exists()  # read only, nothing written


def test_metrics_on_a_missing_path(tmp_path: Path) -> None:
    path = tmp_path / "nowhere"
    assert_one_line_error(run_cli("metrics", str(path)), str(path), "no such bag")
    assert not path.exists()
