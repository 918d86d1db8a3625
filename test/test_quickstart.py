"""The README's commands run as written and print what the README shows.

Every ``console`` block of README.md is one command (``$ ddmr-formation ...``) and the output
it shows, shortened. The blocks run in order in one empty directory (later ones read the bags
earlier ones wrote). Each line shown must be a line of the command's output (stdout or
stderr), with two allowances: every number may differ (the figures vary a little between
machines), and ``...`` stands for anything (a line of its own: lines left out). ``view`` runs
until Ctrl-C: it gets SIGINT once its first line is out.
"""

from __future__ import annotations

import os
import queue
import re
import shlex
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
CLI = [sys.executable, "-m", "ddmr_formation_ros.cli.main"]
_BLOCK = re.compile(r"^```console\n(.*?)^```", re.M | re.S)
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_TOKEN = re.compile(rf"(?P<etc>\.\.\.)|(?P<num>(?<![\w.]){_NUMBER})|(?P<space>\s+)")


def readme_commands() -> list[tuple[list[str], list[str]]]:
    """(argv after ``ddmr-formation``, the output lines shown) of every console block."""
    blocks = []
    for block in _BLOCK.findall(README.read_text(encoding="utf-8")):
        first, *shown = block.rstrip("\n").split("\n")
        assert first.startswith("$ ddmr-formation "), first
        blocks.append((shlex.split(first[2:], comments=True)[1:], shown))
    return blocks


def line_pattern(shown: str) -> re.Pattern[str]:
    """A shown line as a pattern: numbers and ``...`` match any, whitespace any run of it."""
    parts, at = [], 0
    for m in _TOKEN.finditer(shown):
        parts.append(re.escape(shown[at:m.start()]))
        parts.append(".*" if m["etc"] else _NUMBER if m["num"] else r"\s+")
        at = m.end()
    parts.append(re.escape(shown[at:]))
    return re.compile("".join(parts))


def missing_lines(shown: list[str], output: str) -> list[str]:
    lines = [line.strip() for line in re.split(r"[\r\n]+", output) if line.strip()]
    return [s for s in shown if s.strip() != "..."
            if not any(line_pattern(s.strip()).fullmatch(line) for line in lines)]


def test_patterns() -> None:
    p = line_pattern("robot1         4.5133e-08   (100%), 11.8x real time ...")
    assert p.fullmatch("robot1 1.0e-09 (90%), 3x real time and more")
    assert not p.fullmatch("robot2 1.0e-09 (90%), 3x real time")
    assert line_pattern("bag: .../runs/circle").fullmatch("bag: /tmp/x/runs/circle")
    assert missing_lines(["...", "robot4  1.0", "edge 2"], "robot1 1.0\nedge  3e-5\r") == [
        "robot4  1.0"]


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_view(argv: list[str], cwd: Path, env: dict[str, str]) -> str:
    """Start ``view``, return its first line, stop it with SIGINT (Ctrl-C)."""
    if len(argv) == 1 and not _port_free(8765):  # the default port is taken on this machine
        argv = [*argv, str(_free_port())]
    with open(cwd / "view.err", "w") as err:
        proc = subprocess.Popen([*CLI, *argv], cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=err, stdin=subprocess.DEVNULL, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout],
                     daemon=True).start()
    try:
        first = lines.get(timeout=60)
    except queue.Empty:
        first = ""
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return first + (cwd / "view.err").read_text()


@pytest.mark.slow
def test_readme_commands_print_what_the_readme_shows(tmp_path: Path) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO), *[p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]])
    blocks = readme_commands()
    commands = [argv[0] for argv, _ in blocks]
    assert commands == ["simulate", "metrics", "plot", "launch", "view", "play", "scenarios"]
    for argv, shown in blocks:
        if argv[0] == "view":
            output = run_view(argv, tmp_path, env)
        else:
            proc = subprocess.run([*CLI, *argv], cwd=tmp_path, env=env, capture_output=True,
                                  text=True, timeout=240, stdin=subprocess.DEVNULL)
            assert proc.returncode == 0, (argv, proc.stderr[-2000:])
            output = proc.stdout + "\n" + proc.stderr
        assert missing_lines(shown, output) == [], (argv, output[-3000:])
