"""``ddmr-formation sweep`` on real Dask: a LocalCluster, a scheduler with two workers one of
which is killed, Ctrl-C then --resume, and the bad-input refusals.

Every sweep here is the same 8 runs (2 s of eight_disturbed, 4 seeds x 2 values of
controller.kp), so each table is compared with one serial run of them in this process.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ddmr_formation_ros.jobs import sweep

REPO = Path(__file__).resolve().parents[2]
SCENARIO = "eight_disturbed"
ARGS = ["--scenario", SCENARIO, "--seeds", "4", "--grid", "controller.kp=400,900",
        "--duration", "2"]
PLAN = sweep.SweepPlan(SCENARIO, (1, 2, 3, 4), {"controller.kp": (400, 900)}, 2.0)
RUNS = 8


def _env() -> dict[str, str]:
    """This process's environment with the worktree's code and the ament index first."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    return env


def _cli(*args: str, **popen: object) -> subprocess.Popen:
    """``ddmr-formation sweep ARGS`` as a child process (stdout, stderr piped)."""
    return subprocess.Popen(
        [sys.executable, "-m", "ddmr_formation_ros.cli.main", "sweep", *args],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen,
    )


def _run_cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    p = _cli(*args)
    out, err = p.communicate(timeout=timeout)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_parts(out: Path, n: int, proc: subprocess.Popen, timeout: float = 30.0) -> int:
    """Wait until ``out`` holds at least n finished runs (or proc ends); their number."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if sweep.parts_dir(out).is_dir() and len(sweep.finished(out)) >= n:
            break
        time.sleep(0.02)
    return len(sweep.finished(out)) if sweep.parts_dir(out).is_dir() else 0


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> str:
    """runs.csv of the sweep run in this process, one run after the other."""
    out = tmp_path_factory.mktemp("serial")
    rows = sweep.execute(PLAN, out, client=None, show_progress=False)
    assert len(rows) == RUNS * 3
    return (out / "runs.csv").read_text()


def _check_complete(out: Path, serial: str) -> None:
    """runs.csv equals the serial one row for row; one part per run, summary for 2 points."""
    assert (out / "runs.csv").read_text() == serial
    assert sweep.finished(out) == {s.run_id for s in PLAN.runs()}
    summary = json.loads((out / "summary.json").read_text())
    assert [p["parameters"] for p in summary["points"]] == [{"controller.kp": 400},
                                                             {"controller.kp": 900}]
    assert summary["points"][0]["robots"]["robot1"]["mse_x"]["n"] == 4


def test_local_cluster_equals_serial(tmp_path: Path, serial: str) -> None:
    out = tmp_path / "local"
    r = _run_cli(*ARGS, "--workers", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    _check_complete(out, serial)
    assert (out / "boxplot.png").stat().st_size > 0
    assert "runs/min" in r.stderr and "left" in r.stderr
    header = serial.splitlines()[0].split(",")
    assert header == ["scenario", "seed", "controller.kp", "robot", *sweep.METRIC_COLUMNS]


def test_summary_interval_is_the_t_interval(serial: str) -> None:
    from scipy import stats

    s = sweep.stats([1.0, 2.0, 3.0, 4.0])
    half = stats.t.ppf(0.975, 3) * s["std"] / 2.0
    assert s["mean"] == 2.5 and s["n"] == 4 and s["min"] == 1.0 and s["max"] == 4.0
    assert s["ci95"] == pytest.approx([2.5 - half, 2.5 + half])
    assert sweep.stats([None, float("nan"), 2.0])["n"] == 1


@contextlib.contextmanager
def _cluster(workers: int) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A ``dask scheduler`` and ``workers`` single-threaded ``dask worker`` processes (no
    nanny: a killed worker stays dead) on localhost; the address and the worker processes."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"env": _env(), "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              **quiet)]
    try:
        for _ in range(workers):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                 "1", "--no-nanny", "--no-dashboard", "--death-timeout", "60"], **quiet))
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(workers, timeout=30)
        yield address, procs[1:]
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _wait_until_running_a_run(address: str, pid: int, timeout: float = 30.0) -> None:
    """Wait until the scheduler has a sweep run on the worker of process ``pid``."""
    from distributed import Client

    with Client(address, timeout=10) as client:
        (worker,) = [a for a, p in client.run(os.getpid).items() if p == pid]
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            keys = client.processing(workers=[worker]).get(worker, ())
            if any(str(k).startswith("sweep-run-") for k in keys):
                return
            time.sleep(0.02)
    pytest.fail("the worker never ran a sweep run")


def test_scheduler_with_a_worker_killed_mid_sweep(tmp_path: Path, serial: str) -> None:
    out = tmp_path / "remote"
    with _cluster(2) as (address, workers):
        proc = _cli(*ARGS, "--scheduler", address, "--out", str(out))
        _wait_for_parts(out, 1, proc)
        _wait_until_running_a_run(address, workers[0].pid)
        assert proc.poll() is None and len(sweep.finished(out)) < RUNS, "ended before the kill"
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait()
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    _check_complete(out, serial)


def test_interrupt_then_resume(tmp_path: Path, serial: str) -> None:
    out = tmp_path / "interrupted"
    proc = _cli(*ARGS, "--workers", "2", "--out", str(out))
    kept = _wait_for_parts(out, 2, proc)
    assert proc.poll() is None and kept < RUNS, "the sweep ended before Ctrl-C"
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    kept = len(sweep.finished(out))
    assert 2 <= kept < RUNS and not (out / "runs.csv").exists()
    refused = _run_cli(*ARGS, "--workers", "2", "--out", str(out))
    assert refused.returncode == 2 and "--resume" in refused.stderr
    r = _run_cli(*ARGS, "--workers", "2", "--resume", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert f"/{RUNS - kept} runs" in r.stderr  # only the missing runs ran
    _check_complete(out, serial)


@pytest.mark.parametrize(("args", "named"), [
    (["--grid", "controller.bogus=1,2"], "controller.bogus"),
    (["--grid", "controller.kp=400,fast"], "controller.kp"),
    (["--grid", "noise.seed=1,2"], "noise.seed"),
    (["--scheduler", "tcp://127.0.0.1:{port}", "--connect-timeout", "1"], "--scheduler"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    tmp_path: Path, args: list[str], named: str
) -> None:
    out = tmp_path / "never"
    args = [a.format(port=_free_port()) for a in args]
    r = _run_cli("--scenario", SCENARIO, "--duration", "1", *args, "--out", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and lines[0].startswith(
        "ddmr-formation sweep: error:"), r.stderr
    assert not out.exists()


def test_bags_one_per_run_and_the_same_rows(tmp_path: Path) -> None:
    plan = sweep.SweepPlan(SCENARIO, (1,), {}, 0.5)
    plain = sweep.execute(plan, tmp_path / "plain", show_progress=False)
    bagged = sweep.execute(sweep.SweepPlan(SCENARIO, (1,), {}, 0.5, bags=True),
                           tmp_path / "bags", show_progress=False)
    assert bagged == plain
    (run,) = plan.runs()
    assert (tmp_path / "bags" / "bags" / run.run_id / "metadata.yaml").is_file()


def test_a_run_without_bags_does_not_import_rclpy(tmp_path: Path) -> None:
    code = (f"import sys; from pathlib import Path; from ddmr_formation_ros.jobs import sweep; "
            f"sweep.execute(sweep.SweepPlan({SCENARIO!r}, (1,), {{}}, 0.2), "
            f"Path({str(tmp_path)!r}), show_progress=False); "
            f"assert 'rclpy' not in sys.modules, 'rclpy imported'")
    r = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr


def test_a_list_parameter_takes_lists_or_a_broadcast_scalar(tmp_path: Path) -> None:
    from ddmr_formation_ros.cli.sweep import _grid

    grid = _grid(["controller.outer_gain=20,[25,30]", "controller.kp=900"])
    assert grid == {"controller.outer_gain": ([20, 20], [25, 30]), "controller.kp": (900,)}
    assert sweep.broadcast("controller.kp", 900) == 900  # a scalar parameter: as is
    plans = [sweep.SweepPlan(SCENARIO, (1,), _grid([f"controller.outer_gain={g}"]), 0.2)
             for g in ("20", "[20,20]")]
    for plan in plans:
        plan.validate()
    broadcast, listed = (sweep.execute(p, tmp_path / str(k), show_progress=False)
                         for k, p in enumerate(plans))
    assert broadcast == listed and broadcast[0]["controller.outer_gain"] == [20, 20]
    summary = json.loads((tmp_path / "0" / "summary.json").read_text())
    assert summary["points"][0]["parameters"] == {"controller.outer_gain": [20, 20]}
    table = (tmp_path / "0" / "summary.md").read_text().splitlines()
    assert table[0] == ("| outer_gain | robot | figure | mean | std | 95 % interval | min | "
                        "max | n |")
    assert table[2].startswith("| [20, 20] | robot1 | mse_x | ") and table[2].endswith(" | 1 |")
    assert len(table) == 2 + 3 * 2  # a row per robot and figure


def test_summary_markdown_gives_mean_std_interval_min_max_n() -> None:
    s = sweep.stats([1e-9, 2e-9, 4e-9])
    one = sweep.stats([3e-9])  # one seed: no std, no interval
    summary = {"grid": {"controller.kp": [900]},
               "points": [{"parameters": {"controller.kp": 900},
                           "robots": {"robot2": {"mse_x": one, "mse_y": s}}}]}
    lines = sweep.summary_markdown(summary).splitlines()
    low, high = s["ci95"]
    assert lines[2:] == [
        "| 900 | robot2 | mse_x | 3.0000e-09 | - | - | 3.0000e-09 | 3.0000e-09 | 1 |",
        f"| 900 | robot2 | mse_y | 2.3333e-09 | {s['std']:.4e} | [{low:.4e}, {high:.4e}] | "
        "1.0000e-09 | 4.0000e-09 | 3 |",
    ]
