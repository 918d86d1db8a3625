"""Safety of the defaults: discovery stays on this machine unless the user widens it,
parameter files and bag metadata are read with a safe YAML loader, no shell ever starts a
process, and a bag or output path cannot make the package write outside the directory named.

(test/bag/test_safety.py is about data safety of bags: splitting, recovery. This file has
another name because the two would share pytest's module name.)

No graph runs here: the discovery check starts each node executable alone, as ``ros2 run``
would, and looks at the UDP ports its DDS participant binds.
"""

from __future__ import annotations

import ast
import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from domain_coordinator import domain_id
from support import REPO, kill_all, run_cli, unique_config, wait_gone

from ddmr_formation_ros import messages
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.reader import open_bag
from ddmr_formation_ros.bag.writer import BagWriter
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.jobs.simulate import simulate
from ddmr_formation_ros.launcher.launch import ros_environment
from ddmr_formation_ros.ros_env import DISCOVERY_RANGE, apply_ros_defaults
from ddmr_formation_ros.settings import load_settings, read_parameter_file, settings_from_values

PACKAGE = REPO / "ddmr_formation_ros"
SOURCES = sorted(PACKAGE.rglob("*.py"))
TIMEOUT = 90.0  # s: a node's participant is up well within this, even on a loaded machine


# ------------------------------------------------------------------------------ discovery
def test_defaults_set_localhost_and_keep_what_the_user_set() -> None:
    assert apply_ros_defaults({})[DISCOVERY_RANGE] == "LOCALHOST"
    assert apply_ros_defaults({DISCOVERY_RANGE: ""})[DISCOVERY_RANGE] == "LOCALHOST"
    for value in ("SUBNET", "SYSTEM_DEFAULT", "OFF", "LOCALHOST"):
        assert apply_ros_defaults({DISCOVERY_RANGE: value})[DISCOVERY_RANGE] == value


def test_the_launchers_children_get_localhost_unless_widened(monkeypatch) -> None:
    monkeypatch.delenv(DISCOVERY_RANGE, raising=False)
    monkeypatch.setenv("ROS_DOMAIN_ID", "77")
    with ros_environment() as env:
        assert env[DISCOVERY_RANGE] == "LOCALHOST"
        assert env["ROS_DOMAIN_ID"] == "77"  # the user's domain is kept too
    assert DISCOVERY_RANGE not in os.environ  # the launcher's own environment is unchanged
    monkeypatch.setenv(DISCOVERY_RANGE, "SUBNET")
    with ros_environment() as env:
        assert env[DISCOVERY_RANGE] == "SUBNET"


@functools.cache
def _parsed(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def _calls(tree: ast.AST) -> list[tuple[str, ast.Call]]:
    """(dotted name, node) of every call in tree, e.g. ('rclpy.init', ...)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            parts, f = [], node.func
            while isinstance(f, ast.Attribute):
                parts.append(f.attr)
                f = f.value
            if isinstance(f, ast.Name):
                parts.append(f.id)
            out.append((".".join(reversed(parts)), node))
    return out


def test_every_start_of_rclpy_applies_the_defaults_first() -> None:
    """Each function that calls rclpy.init calls apply_ros_defaults on a line before it."""
    starts = 0
    for path in SOURCES:
        for fn in ast.walk(_parsed(path)):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            calls = _calls(fn)
            inits = [c.lineno for name, c in calls if name == "rclpy.init"]
            defaults = [c.lineno for name, c in calls if name == "apply_ros_defaults"]
            for line in inits:
                starts += 1
                assert any(d < line for d in defaults), (
                    f"{path.relative_to(REPO)}:{line}: rclpy.init without apply_ros_defaults()"
                )
    assert starts >= 4  # the nodes (base), the recorder, the player, the capacity bench


def _udp_ports(pid: int) -> set[int]:
    """Local UDP ports of the sockets process ``pid`` holds."""
    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("udp", "udp6"):
        try:
            lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if fields[9] in inodes:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def _discovery(proc: subprocess.Popen, domain: int) -> bool:
    """Whether the process listens on the domain's multicast discovery port (7400 + 250 d),
    which DDS binds unless discovery is limited to localhost; waits for its participant (a
    unicast discovery port of the domain) first."""
    base = 7400 + 250 * domain
    deadline = time.monotonic() + TIMEOUT
    while True:
        assert proc.poll() is None, f"{proc.args} ended with {proc.returncode}"
        ports = _udp_ports(proc.pid)
        if any(base + 10 <= p < base + 250 for p in ports):
            break
        assert time.monotonic() < deadline, f"{proc.args}: no DDS participant after {TIMEOUT} s"
        time.sleep(0.2)
    time.sleep(1.0)  # the multicast socket comes with the participant; give it a moment
    return base in _udp_ports(proc.pid)


def test_every_ros_process_started_alone_discovers_on_localhost_only(tmp_path) -> None:
    """Each node executable and the CLI's ``play``, started without
    ROS_AUTOMATIC_DISCOVERY_RANGE, stays off the multicast discovery port; a plant started
    with SUBNET set by the user binds it (the check can fail, the user's choice is kept)."""
    cfg = unique_config(tmp_path, "circle")
    settings, _ = load_settings(None, cfg, {"scenario.duration": 0.05})
    bag = simulate(settings, tmp_path / "bag", show_progress=False)
    wait = ["-p", "scenario.step_timeout:=600.0", "-p", "graph.start_timeout:=600.0"]
    node = [sys.executable, "-m"]
    ros = ["--ros-args", "--params-file", str(cfg)]
    commands = {
        "plant_node": [*node, "ddmr_formation_ros.nodes.plant_node", *ros, "-r",
                       "__ns:=/robot1", *wait],
        # (the controller and the planner start through the same run_nodes as the plant)
        "formation_container": [*node, "ddmr_formation_ros.nodes.container", "robot3", *ros,
                                *wait],
        "bag_recorder_node": [*node, "ddmr_formation_ros.nodes.bag_recorder_node", *ros, "-p",
                              f"bag.path:={tmp_path / 'recorded'}"],
        "bag_player_node": [*node, "ddmr_formation_ros.nodes.bag_player_node", *ros, "-p",
                            f"bag.path:={bag}", "-p", "play.start_paused:=true"],
        "ddmr-formation play": [*node, "ddmr_formation_ros.cli.main", "play", str(bag),
                                "--start-paused"],
    }
    procs: dict[str, subprocess.Popen] = {}
    try:
        with domain_id() as domain:
            env = {k: v for k, v in os.environ.items() if k != DISCOVERY_RANGE}
            env["ROS_DOMAIN_ID"] = str(domain)
            for name, argv in commands.items():
                procs[name] = subprocess.Popen(argv, env=env, cwd=tmp_path,
                                               stdin=subprocess.DEVNULL,
                                               stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL)
            wide = {**env, DISCOVERY_RANGE: "SUBNET"}
            procs["plant_node (SUBNET)"] = subprocess.Popen(
                commands["plant_node"], env=wide, cwd=tmp_path, stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            found = {name: _discovery(p, domain) for name, p in procs.items()}
        assert found.pop("plant_node (SUBNET)"), "SUBNET set by the user was not kept"
        assert not any(found.values()), f"multicast discovery on: {found}"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            p.wait(timeout=30)
        kill_all(str(tmp_path))
    assert not wait_gone(str(tmp_path))


# ---------------------------------------------------------------------------- YAML loading
_TAGS = ["!!python/object/apply:os.system ['touch {marker}']",
         "!!python/object/new:os.system ['touch {marker}']",
         "!!python/name:os.system ''"]


def _evil_parameter_file(tmp_path: Path, tag: str) -> tuple[Path, Path]:
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.yaml"
    path.write_text("/**:\n  ros__parameters:\n    scenario.name: "
                    f"{tag.format(marker=marker)}\n", encoding="utf-8")
    return path, marker


@pytest.mark.parametrize("tag", _TAGS)
def test_a_python_tag_in_a_parameter_file_is_refused(tmp_path, tag) -> None:
    path, marker = _evil_parameter_file(tmp_path, tag)
    with pytest.raises(ParameterError) as err:
        read_parameter_file(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and "python" in text
    assert not marker.exists()


def test_the_cli_refuses_a_python_tag_in_one_line(tmp_path) -> None:
    path, marker = _evil_parameter_file(tmp_path, _TAGS[0])
    for args in (["simulate", "--config", str(path), "--out", str(tmp_path / "out")],
                 ["simulate", "--scenario", "circle", "--out", str(tmp_path / "out"), "-p",
                  f"scenario.name:={_TAGS[0].format(marker=marker)}"]):
        r = run_cli(*args)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
        assert not marker.exists() and not (tmp_path / "out").exists()


def test_bag_metadata_with_a_python_tag_is_refused(tmp_path) -> None:
    settings, _ = load_settings("circle", None, {"scenario.duration": 0.05})
    bag = simulate(settings, tmp_path / "bag", show_progress=False)
    marker = tmp_path / "pwned"
    meta = bag / "metadata.yaml"
    meta.write_text(f"x: !!python/object/apply:os.system ['touch {marker}']\n"
                    + meta.read_text(encoding="utf-8"), encoding="utf-8")
    with pytest.raises(BagError), open_bag(bag):
        pass
    r = run_cli("info", str(bag))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not marker.exists()


_UNSAFE_LOADERS = {"Loader", "UnsafeLoader", "FullLoader", "CLoader", "CUnsafeLoader",
                   "CFullLoader"}


def test_every_yaml_load_of_the_package_uses_a_safe_loader() -> None:
    from ddmr_formation_ros import settings

    assert issubclass(settings._ParamLoader, yaml.SafeLoader)
    loads = 0
    for path in SOURCES:
        for name, call in _calls(_parsed(path)):
            where = f"{path.relative_to(REPO)}:{call.lineno}"
            assert name not in ("yaml.unsafe_load", "yaml.full_load", "yaml.unsafe_load_all",
                                "yaml.full_load_all"), where
            if name in ("yaml.load", "yaml.load_all"):
                loads += 1
                kw = {k.arg: k.value for k in call.keywords}
                assert "Loader" in kw, f"{where}: yaml.load without Loader="
                used = ast.unparse(kw["Loader"])
                assert not any(part in _UNSAFE_LOADERS for part in used.replace("(", " ")
                               .replace(",", " ").replace(".", " ").split()), where
    assert loads >= 1


# ------------------------------------------------------------------------------- no shell
_SUBPROCESS = {"subprocess.Popen", "subprocess.run", "subprocess.call",
               "subprocess.check_call", "subprocess.check_output", "Popen"}
_SHELLS = {"os.system", "os.popen", "os.spawnl", "os.spawnlp", "os.execl", "os.execlp",
           "pty.spawn", "commands.getoutput", "asyncio.create_subprocess_shell"}


def shell_uses(tree: ast.AST, label: str) -> list[str]:
    """Every place in ``tree`` that starts a process through a shell (or could)."""
    found = []
    for name, call in _calls(tree):
        where = f"{label}:{call.lineno}: {name}"
        if name in _SHELLS:
            found.append(where)
        if name in _SUBPROCESS:
            for k in call.keywords:
                if k.arg == "shell" and not (isinstance(k.value, ast.Constant)
                                             and k.value.value is False):
                    found.append(f"{where} with shell={ast.unparse(k.value)}")
            if call.args and isinstance(call.args[0], (ast.Constant, ast.JoinedStr,
                                                       ast.BinOp)):
                found.append(f"{where} with a string command")
    return found


def test_the_check_finds_a_shell() -> None:
    bad = ("import os, subprocess\nsubprocess.run('ls', shell=True)\nos.system('ls')\n"
           "subprocess.Popen(f'ls {x}')\nsubprocess.call(['ls'], shell=flag)\n")
    assert len(shell_uses(ast.parse(bad), "bad")) == 5
    ok = "import subprocess\nsubprocess.run(['ls'], shell=False)\n"
    assert shell_uses(ast.parse(ok), "ok") == []


def test_no_process_is_started_through_a_shell() -> None:
    found = [w for p in SOURCES for w in shell_uses(_parsed(p), str(p.relative_to(REPO)))]
    assert found == []


# ---------------------------------------------------------------------------------- paths
def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*")}


def _one_line_error(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert all(w in lines[0] for w in words), lines[0]


def _write_one(path: Path) -> BagWriter:
    bag = BagWriter(path)
    handle = bag.add_topic("/robot1/wheel_torque_cmd", "sensor_msgs/msg/JointState")
    bag.write(handle, 0, messages.encode_torque_command(0, 1.0, -1.0))
    bag.close()
    return bag


@pytest.mark.parametrize("target", ["empty", "full", "missing", "file"])
def test_a_bag_path_that_is_a_symlink_is_refused(tmp_path, target) -> None:
    elsewhere = tmp_path / "elsewhere"
    if target in ("empty", "full"):
        elsewhere.mkdir()
        if target == "full":
            (elsewhere / "keep.txt").write_text("mine")
    elif target == "file":
        elsewhere.write_text("mine")
    link = tmp_path / "bag"
    link.symlink_to(elsewhere)
    before = _tree(tmp_path)
    with pytest.raises(BagError, match="symbolic link"):
        BagWriter(link)
    assert _tree(tmp_path) == before


def test_a_bag_path_must_end_in_a_directory_name(tmp_path) -> None:
    (tmp_path / "x").mkdir()
    with pytest.raises(BagError, match="must end in the name"):
        BagWriter(tmp_path / "x" / "..")
    assert _tree(tmp_path) == {Path("x")}


def test_dotdot_in_a_bag_path_creates_nothing_on_the_way(tmp_path) -> None:
    """``a/missing/../bag`` is the bag ``a/bag``; ``a/missing`` is never created."""
    (tmp_path / "a").mkdir()
    bag = _write_one(tmp_path / "a" / "missing" / ".." / "bag")
    assert bag.path == tmp_path / "a" / "bag"
    assert _tree(tmp_path) == {Path("a"), Path("a/bag"), Path("a/bag/bag_0.mcap"),
                               Path("a/bag/metadata.yaml")}


def test_only_an_empty_directory_or_one_with_the_launchers_logs_is_taken(tmp_path) -> None:
    full = tmp_path / "full"
    (full / "logs").mkdir(parents=True)
    (full / "other.txt").write_text("mine")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(full)
    assert _tree(full) == {Path("logs"), Path("other.txt")}
    logs_only = tmp_path / "run"
    (logs_only / "logs").mkdir(parents=True)
    (logs_only / "logs" / "plant_node.log").write_text("log")
    _write_one(logs_only)
    assert _tree(logs_only) == {Path("logs"), Path("logs/plant_node.log"),
                                Path("run_0.mcap"), Path("metadata.yaml")}
    with open_bag(logs_only) as b:  # the logs do not disturb the reader
        assert b.message_count == 1


def test_cli_output_paths_stay_where_the_user_said(tmp_path) -> None:
    """simulate --out with '..' writes the bag it names and nothing on the way; simulate and
    launch refuse a symlink in one line before anything starts."""
    r = run_cli("simulate", "--scenario", "circle", "--duration", "0.1", "--quiet",
                "--out", str(tmp_path / "missing" / ".." / "bag"))
    assert r.returncode == 0, r.stderr
    assert {p.parts[0] for p in _tree(tmp_path)} == {"bag"}
    (tmp_path / "target").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "target")
    before = _tree(tmp_path)
    for cmd, opt in (("simulate", "--out"), ("launch", "--bag")):
        r = run_cli(cmd, "--scenario", "circle", "--duration", "0.1", "--quiet", opt,
                    str(tmp_path / "link"))
        _one_line_error(r, "symbolic link")
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("name", ["../../evil", "a/b", "..", "x y", "robot-1", ""])
def test_names_that_become_paths_are_ros_names(name) -> None:
    for param in ("scenario.name", "formation.robots"):
        value = [name, "robot2", "robot3"] if param == "formation.robots" else name
        with pytest.raises(ParameterError, match=param.replace(".", r"\.")) as err:
            settings_from_values({param: value})
        assert "\n" not in str(err.value)


def test_a_scenario_name_cannot_lead_the_default_bag_out_of_runs(tmp_path) -> None:
    runs = REPO / "runs"
    before = set(runs.iterdir()) if runs.is_dir() else set()
    parent = set(REPO.parent.iterdir())
    for cmd in ("launch", "simulate"):
        extra = ("--out", str(tmp_path / "out")) if cmd == "simulate" else ()
        r = run_cli(cmd, "--scenario", "circle", "--duration", "0.1", "-p",
                    "scenario.name:=../../evil", *extra)
        _one_line_error(r, "scenario.name")
    assert (set(runs.iterdir()) if runs.is_dir() else set()) == before
    assert set(REPO.parent.iterdir()) == parent
    assert not (tmp_path / "out").exists()


def test_export_keeps_every_file_in_its_directory(tmp_path) -> None:
    """Topic names from a bag (any bag) become file names inside the export directory only."""
    bag = BagWriter(tmp_path / "bag")
    for topic in ("/../../evil", "/..", "/a/../../b"):
        h = bag.add_topic(topic, "sensor_msgs/msg/JointState")
        bag.write(h, 0, messages.encode_torque_command(0, 1.0, -1.0))
    bag.close()
    r = run_cli("export", str(tmp_path / "bag"), "--csv", str(tmp_path / "csv"))
    assert r.returncode == 0, r.stderr
    files = _tree(tmp_path) - {p for p in _tree(tmp_path) if p.parts[0] == "bag"}
    assert {p.parts[0] for p in files} == {"csv"}
    assert all(len(p.parts) == 2 for p in files if p != Path("csv"))
    assert len(files) == 4  # the directory and three CSV files
