"""The Python API (docs/api.md): ``simulate`` and ``load`` return one Run with every robot's
arrays, the metrics of ``metrics --json``, a DataFrame and the figures; the docs page's
example runs as written."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ddmr_formation_ros as d
from ddmr_formation_ros.api import PANDAS_COLUMNS, Run
from ddmr_formation_ros.core.errors import ParameterError

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "api.md"


@pytest.fixture(scope="module")
def run() -> Run:
    return d.simulate("circle", duration=1)


def test_simulate_returns_the_arrays(run: Run) -> None:
    assert run.scenario == "circle" and list(run.robots) == ["robot1", "robot2", "robot3"]
    r = run.robots["robot2"]
    n = r.t.size
    assert n == 101 and r.t[-1] == pytest.approx(1.0)
    for name in ("x", "y", "yaw", "x_d", "y_d", "theta_d", "e_x", "e_y"):
        assert getattr(r, name).shape == (n,), name
    assert r.wheel_speed.shape == r.torque.shape == (n, 2)
    np.testing.assert_array_equal(r.e_x, r.x_d - r.x)
    assert run.custom_data["command"] == "ddmr_formation_ros.simulate('circle', duration=1)"


def test_metrics_are_those_of_the_cli(run: Run) -> None:
    proc = subprocess.run([sys.executable, "-m", "ddmr_formation_ros.cli.main", "metrics",
                           "--json", str(run.path)], capture_output=True, text=True,
                          cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert run.metrics() == json.loads(proc.stdout)


def test_to_pandas(run: Run) -> None:
    pytest.importorskip("pandas")
    frame = run.to_pandas()
    assert list(frame.columns) == list(PANDAS_COLUMNS)
    assert len(frame) == sum(r.t.size for r in run.robots.values())
    assert set(frame["robot"]) == set(run.robots)


def test_to_pandas_without_pandas_says_so(run: Run, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now fails
    with pytest.raises(ImportError, match=r"needs pandas.*pip install pandas"):
        run.to_pandas()


def test_plot_and_load(run: Run, tmp_path: Path) -> None:
    paths = run.plot(tmp_path / "fig")
    assert paths[0].name == "paths.png" and all(p.is_file() for p in paths)
    bag = tmp_path / "kept"
    kept = d.simulate("eight", duration=0.5, overrides={"noise.seed": 3}, bag=bag)
    again = d.load(bag)
    assert again.scenario == "eight" and again.metrics() == kept.metrics()
    assert again.custom_data["noise.seed"] == "3"


def test_temporary_bag_goes_with_the_run() -> None:
    import gc

    path = d.simulate("circle", duration=0.2).path
    gc.collect()
    assert not path.exists()


def test_bad_input_is_one_parameter_error() -> None:
    with pytest.raises(ParameterError, match="unknown scenario"):
        d.simulate("no_such_scenario")
    with pytest.raises(ParameterError, match=r"controller\.nope"):
        d.simulate("circle", duration=0.1, overrides={"controller.nope": 1})


def test_the_package_faces_the_api() -> None:
    from ddmr_formation_ros import api

    assert d.simulate is api.simulate and d.load is api.load
    assert isinstance(d.__version__, str) and d.__version__ != "unknown"


def test_the_docs_example_runs(tmp_path: Path) -> None:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert blocks
    proc = subprocess.run([sys.executable, "-c", "\n".join(blocks)], capture_output=True,
                          text=True, cwd=tmp_path, timeout=240)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("circle\n")
    assert (tmp_path / "figures" / "paths.png").is_file()
    assert (tmp_path / "runs" / "eight-api" / "metadata.yaml").is_file()
