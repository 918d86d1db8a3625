"""``ddmr-formation --version``, ``scenarios``, ``params SCENARIO`` and the "did you mean"
hints for misspelt scenarios and parameters."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ddmr_formation_ros.provenance import package_version
from ddmr_formation_ros.settings import SPECS, config_dir, load_settings, scenario_names

REPO = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "ddmr_formation_ros.cli.main"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=REPO, timeout=120,
                          stdin=subprocess.DEVNULL)


def test_version() -> None:
    proc = run_cli("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"ddmr-formation {package_version()}\n"
    assert package_version() != "unknown"


def test_scenarios_lists_every_file_with_its_first_comment() -> None:
    proc = run_cli("scenarios")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert [line.split()[0] for line in lines] == scenario_names()
    circle = next(line for line in lines if line.split()[0] == "circle")
    first = (config_dir() / "circle.yaml").read_text().splitlines()[0].lstrip("# ")
    assert circle.endswith(first)


@pytest.mark.parametrize("scenario", ["circle", "ten_polygon", "circle_push_vs"])
def test_params_output_gives_the_same_settings_back(scenario: str, tmp_path: Path) -> None:
    proc = run_cli("params", scenario)
    assert proc.returncode == 0, proc.stderr
    for spec in SPECS.values():  # every parameter is there, described
        assert f"# {spec.description}\n" in proc.stdout, spec.name
    path = tmp_path / f"{scenario}.yaml"
    path.write_text(proc.stdout)
    again, _ = load_settings(None, path)
    shipped, _ = load_settings(scenario)
    assert again == shipped
    run = run_cli("simulate", "--config", str(path), "--duration", "0.1", "--quiet",
                  "--out", str(tmp_path / "bag"))
    assert run.returncode == 0, run.stderr


def test_params_of_an_unknown_scenario_suggests_one() -> None:
    proc = run_cli("params", "circel")
    assert proc.returncode == 2
    assert "unknown scenario 'circel' (did you mean circle?)" in proc.stderr


def test_misspelt_parameter_suggests_one(tmp_path: Path) -> None:
    proc = run_cli("simulate", "--scenario", "circle", "-p", "controller.kq:=1",
                   "--out", str(tmp_path / "bag"))
    assert proc.returncode == 2
    assert "unknown parameter (did you mean controller.kp?)" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_no_suggestion_when_nothing_is_close() -> None:
    proc = run_cli("params", "zzzz")
    assert proc.returncode == 2
    assert "did you mean" not in proc.stderr and "known: circle" in proc.stderr
