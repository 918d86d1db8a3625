"""The offline commands and the Python API without ROS: every import of rclpy (or of a ROS
message package) fails, as in a ``pip install .`` without the ROS wheels.

A directory first on PYTHONPATH holds packages of those names whose import raises
ImportError; ``simulate``, ``metrics``, ``info``, ``plot``, ``export`` (``--csv`` and ``--tidy``)
and the Python API must still exit 0.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BLOCKED = ("rclpy", "rosidl_runtime_py", "nav_msgs", "sensor_msgs", "trajectory_msgs",
           "rosgraph_msgs", "builtin_interfaces")
"""Packages a ROS-free process must not need."""


@pytest.fixture(scope="module")
def no_ros_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """An environment whose Python cannot import any of BLOCKED."""
    blocker = tmp_path_factory.mktemp("no_ros")
    for name in BLOCKED:
        pkg = blocker / name
        pkg.mkdir()
        (pkg / "__init__.py").write_text(
            f"raise ImportError('{name} is blocked: this process must not need ROS')\n")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(blocker), str(REPO), env.get("PYTHONPATH", "")) if p)
    return env


def _run(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          cwd=REPO, timeout=240, stdin=subprocess.DEVNULL)


def test_blocker_works(no_ros_env: dict[str, str]) -> None:
    proc = _run(no_ros_env, "-c", "import rclpy")
    assert proc.returncode != 0 and "blocked" in proc.stderr


def test_offline_commands_without_ros(no_ros_env: dict[str, str], tmp_path: Path) -> None:
    bag, plots, csv, tidy = (tmp_path / n for n in ("bag", "plots", "csv", "tidy"))
    cli = ("-m", "ddmr_formation_ros.cli.main")
    for args in (
        ("simulate", "--scenario", "circle", "--duration", "2", "--out", str(bag), "--quiet"),
        ("metrics", str(bag)),
        ("metrics", str(bag), "--json"),
        ("info", str(bag)),
        ("plot", str(bag), "--out", str(plots), "--quiet"),
        ("export", str(bag), "--csv", str(csv)),
        ("export", str(bag), "--tidy", "--out", str(tidy)),
        ("--help",),
    ):
        proc = _run(no_ros_env, *cli, *args)
        assert proc.returncode == 0, (args, proc.stderr)
        assert "blocked" not in proc.stderr, (args, proc.stderr)
    assert (plots / "paths.png").is_file()
    assert any(csv.iterdir())
    assert (tidy / "robot1.csv").is_file()


def test_python_api_without_ros(no_ros_env: dict[str, str], tmp_path: Path) -> None:
    code = (
        "import ddmr_formation_ros as d\n"
        f"r = d.simulate('circle', duration=1, bag={str(tmp_path / 'bag')!r})\n"
        "m = r.metrics()\n"
        f"r.plot({str(tmp_path / 'fig')!r})\n"
        f"assert d.load({str(tmp_path / 'bag')!r}).metrics() == m\n"
        "import sys; assert 'rclpy' not in sys.modules\n"
        "print(sorted(m['robots']))\n"
    )
    proc = _run(no_ros_env, "-c", code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "['robot1', 'robot2', 'robot3']"
