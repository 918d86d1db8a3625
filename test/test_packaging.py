"""Packaging: package.xml is sound, and colcon installs what `ros2 run` needs."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "ddmr_formation_ros"
EXECUTABLES = [
    "ddmr-formation",
    "plant_node",
    "ctc_controller_node",
    "formation_planner_node",
    "bag_recorder_node",
    "bag_player_node",
]
EXEC_DEPENDS = {
    "rclpy",
    "std_msgs",
    "geometry_msgs",
    "nav_msgs",
    "sensor_msgs",
    "trajectory_msgs",
    "visualization_msgs",
    "rosgraph_msgs",
    "builtin_interfaces",
    "rcl_interfaces",
    "python3-numpy",
    "python3-scipy",
    "python3-matplotlib",
    "python3-yaml",
}


def test_package_xml_is_format3_ament_python_with_exec_deps() -> None:
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    assert root.findtext("version") == "0.1.0"
    assert root.findtext("license") == "Apache-2.0"
    assert root.findtext("export/build_type") == "ament_python"
    exec_deps = {e.text for e in root.findall("exec_depend")}
    assert exec_deps >= EXEC_DEPENDS, sorted(EXEC_DEPENDS - exec_deps)
    assert "python3-pytest" in {e.text for e in root.findall("test_depend")}


def test_ament_resource_marker_exists() -> None:
    assert (REPO / "resource" / PACKAGE).is_file()


def _colcon() -> str | None:
    candidate = Path(sys.prefix) / "bin" / "colcon"
    if candidate.exists():
        return str(candidate)
    return shutil.which("colcon")


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_colcon_build_installs_executables_and_config(tmp_path: Path) -> None:
    colcon = _colcon()
    if colcon is None:
        pytest.skip("colcon is not installed")
    env = dict(os.environ)
    env.pop("COLCON_PREFIX_PATH", None)
    # --paths names the package exactly: no crawl through .venv/, build/, runs/ ...
    proc = subprocess.run(
        [
            colcon,
            "--log-base",
            str(tmp_path / "log"),
            "build",
            "--paths",
            str(REPO),
            "--build-base",
            str(tmp_path / "build"),
            "--install-base",
            str(tmp_path / "install"),
            "--event-handlers",
            "console_direct-",
        ],
        cwd=tmp_path,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=230,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]

    prefix = tmp_path / "install" / PACKAGE
    lib = prefix / "lib" / PACKAGE
    for exe in EXECUTABLES:
        path = lib / exe
        assert path.is_file(), f"{path} missing; lib holds {sorted(os.listdir(lib))}"
        assert os.access(path, os.X_OK), f"{path} is not executable"

    share = prefix / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").is_file()

    wanted = sorted(p.name for p in (REPO / "config").glob("*.yaml"))
    if not wanted:
        pytest.skip("config/ holds no yaml file yet; executables checked")
    installed = sorted(p.name for p in (share / PACKAGE / "config").glob("*.yaml"))
    assert installed == wanted

    # Start one node from that folder, as `ros2 run ddmr_formation_ros plant_node` would, with
    # the installed scenario file: it must come up and wait for its peers (lockstep).
    site = next((prefix / "lib").glob("python3*/site-packages"))
    run_env = dict(env)
    run_env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), env.get("PYTHONPATH")]))
    run_env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), sys.prefix])
    node = subprocess.Popen(
        [str(lib / "plant_node"), "--ros-args", "-r", "__ns:=/robot1",
         "--params-file", str(share / PACKAGE / "config" / "circle.yaml")],
        env=run_env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            node.wait(timeout=3.0)  # still running: waiting for planner and controller
    finally:
        node.send_signal(signal.SIGINT)
        out, _ = node.communicate(timeout=20)
    assert "error" not in out.lower(), out
    bad = subprocess.run([str(lib / "plant_node"), "--ros-args", "-p", "robot.body_mass:=-1.0",
                          "-r", "__ns:=/robot1"], env=run_env, capture_output=True, text=True,
                         timeout=60, stdin=subprocess.DEVNULL)
    assert bad.returncode == 2
    assert "robot.body_mass" in bad.stderr


# ----------------------------------------------------------- ros2 run with the venv (make venv)
def _executable_paths(prefix: str, package: str) -> list[str]:
    """ros2pkg.api.get_executable_paths (what `ros2 run` and `ros2 pkg executables` use):
    the executable files under ``<prefix>/lib/<package>/``, hidden folders skipped."""
    paths = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, "lib", package)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                paths.append(path)
    return paths


def _prefix_of(package: str, ament_prefix_path: str) -> str:
    """ros2 pkg prefix: the first prefix on the path with the package's ament index marker."""
    from ament_index_python.packages import get_package_prefix

    old = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = ament_prefix_path
    try:
        return get_package_prefix(package)
    finally:
        if old is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = old


def _fake_colcon_install(root: Path) -> Path:
    """The layout a colcon install of the package has (marker, lib/<package>/<executables>)."""
    prefix = root / "install" / PACKAGE
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages" / PACKAGE).touch()
    (prefix / "lib" / PACKAGE).mkdir(parents=True)
    for name in EXECUTABLES:
        script = prefix / "lib" / PACKAGE / name
        script.write_text("#!/bin/sh\nexit 0\n")
        script.chmod(0o755)
    return prefix


def test_make_venv_layout_lets_ros2_run_find_the_nodes_in_either_order(tmp_path: Path) -> None:
    from ddmr_formation_ros.ament_prefix import expose, node_executables

    venv = tmp_path / "venv"
    launchers = expose(venv, REPO, bin_dir=Path(sys.prefix) / "bin")
    nodes = [n for n in EXECUTABLES if n != "ddmr-formation"]
    assert set(nodes) <= set(node_executables()) and "ddmr-formation" not in node_executables()
    assert (venv / "share/ddmr_formation_ros/config/circle.yaml").is_file()
    assert (venv / "share/ddmr_formation_ros/package.xml").is_file()
    install = _fake_colcon_install(tmp_path)
    for path, first in ((str(venv), venv), (f"{venv}:{install}", venv),
                        (f"{install}:{venv}", install)):
        prefix = _prefix_of(PACKAGE, path)
        assert Path(prefix) == first, path
        found = [os.path.basename(p) for p in _executable_paths(prefix, PACKAGE)]
        assert set(nodes) <= set(found), (path, found)  # ros2 run ddmr_formation_ros plant_node
        if first == venv:  # ros2 pkg executables lists the nodes only
            assert found == sorted(node_executables()) and len(found) == len(launchers)
    # A launcher runs the node: bag_player_node without bag.path is refused in one line.
    player = venv / "lib" / PACKAGE / "bag_player_node"
    proc = subprocess.run([str(player)], capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stderr
    assert "parameter 'bag.path': is required" in proc.stderr
