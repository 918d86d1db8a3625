"""Bags that describe themselves: metadata.yaml ``custom_data`` of ``simulate`` and ``launch``
bags (scenario, resolved parameters, seed, version, command line), printed by ``info`` and
used by the plot titles; the resolved parameter file gives the same settings back.
(``reproduce``'s bags: test_reproduce.py.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ddmr_formation_ros import provenance
from ddmr_formation_ros.bag.reader import open_bag
from ddmr_formation_ros.jobs.plot import load_plot_data
from ddmr_formation_ros.settings import load_settings

REPO = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "ddmr_formation_ros.cli.main"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=REPO, timeout=240,
                          stdin=subprocess.DEVNULL)


def metadata_custom_data(bag: Path) -> dict:
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    return doc["rosbag2_bagfile_information"]["custom_data"]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("custom") / "some_dir_name"
    proc = run_cli("simulate", "--scenario", "eight", "--duration", "1", "-p",
                   "noise.seed:=7", "--out", str(bag), "--quiet")
    assert proc.returncode == 0, proc.stderr
    return bag


def test_simulate_writes_custom_data(simulated: Path) -> None:
    custom = metadata_custom_data(simulated)
    assert set(custom) == set(provenance.KEYS)
    assert all(isinstance(v, str) for v in custom.values())
    assert custom["scenario.name"] == "eight"
    assert custom["noise.seed"] == "7"
    assert custom["package.version"] == provenance.package_version() != "unknown"
    assert custom["command"] == (f"ddmr-formation simulate --scenario eight --duration 1 -p "
                                 f"noise.seed:=7 --out {simulated} --quiet")
    # The MCAP file embeds the same metadata (rosbag2 does too).
    with open_bag(simulated) as bag:
        assert bag.topics  # readable as before


def test_parameters_give_the_same_settings_back(simulated: Path, tmp_path: Path) -> None:
    text = metadata_custom_data(simulated)["parameters"]
    path = tmp_path / "resolved.yaml"
    path.write_text(text)
    again, _ = load_settings(None, path)
    first, _ = load_settings("eight", None, {"scenario.duration": 1.0, "noise.seed": 7})
    assert again.values == first.values


def test_info_prints_custom_data(simulated: Path) -> None:
    proc = run_cli("info", str(simulated))
    assert proc.returncode == 0, proc.stderr
    block = proc.stdout.split("Custom data:")[1]
    assert "scenario.name:" in block and "eight" in block
    assert "noise.seed:" in block and "7" in block
    assert "ddmr-formation simulate --scenario eight" in block
    proc = run_cli("info", "--json", str(simulated))
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["custom_data"] == metadata_custom_data(simulated)


def test_plot_title_uses_the_scenario_name(simulated: Path) -> None:
    assert load_plot_data(simulated).scenario == "eight"  # not the directory name


def test_parameter_text_round_trips_odd_values(tmp_path: Path) -> None:
    values = {"scenario.name": "yes", "formation.morph_shape": "", "a.b": [1.0, 2.5],
              "c": True, "d": 1e-12, "e": "1.5"}
    path = tmp_path / "p.yaml"
    path.write_text(provenance.parameter_file_text(values))
    from ddmr_formation_ros.settings import read_parameter_file

    assert read_parameter_file(path) == values


@pytest.mark.slow
def test_launch_records_custom_data(tmp_path: Path) -> None:
    bag = tmp_path / "graph"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([*CLI, "launch", "--scenario", "circle", "--duration", "0.5",
                           "--composed", "--quiet", "--bag", str(bag)], capture_output=True,
                          text=True, cwd=REPO, timeout=240, env=env, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    custom = metadata_custom_data(bag)
    assert custom["scenario.name"] == "circle"
    assert custom["command"].startswith("ddmr-formation launch --scenario circle")
    settings, _ = load_settings("circle", None, {"scenario.duration": 0.5})
    assert custom["parameters"] == provenance.resolved_parameters(settings)
