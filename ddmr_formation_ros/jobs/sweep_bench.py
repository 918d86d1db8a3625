"""The sweep benchmark: ``ddmr-formation sweep`` runs per minute with 1 and 2 workers, and the
overhead per run against the run itself.

``python -m ddmr_formation_ros.jobs.sweep_bench [--runs N] [--duration S] [--workers 1,2]`` runs the
same Monte Carlo sweep (seeds 1..N of eight_disturbed, S s each) three ways: in this process,
one run after the other (the run itself: :func:`ddmr_formation_ros.jobs.sweep.run_one` and writing
its part), then as the ``ddmr-formation sweep`` command with each worker count, end to end (a
new LocalCluster, the runs, runs.csv, summary.json and the figures). The overhead per run is
the command's worker-seconds per run (wall x workers / runs) less the in-process run time;
the fixed cost (start-up, cluster, figures) is the command's wall time for one 0.01 s run, and
the marginal overhead per run leaves it out.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .sweep import SweepPlan, execute


def in_process(plan: SweepPlan, out: Path) -> float:
    """Wall time (s) of the plan's runs one after the other in this process (no figures'
    time: measured up to the last part)."""
    start = time.perf_counter()
    execute(plan, out, client=None, show_progress=False)
    return time.perf_counter() - start


def command(plan: SweepPlan, workers: int, out: Path) -> float:
    """Wall time (s) of ``ddmr-formation sweep`` for the plan with this many workers."""
    seeds = ",".join(map(str, plan.seeds))
    args = [sys.executable, "-m", "ddmr_formation_ros.cli.main", "sweep", "--scenario",
            plan.scenario, "--seed-list", seeds, "--workers", str(workers), "--quiet",
            "--out", str(out)]
    if plan.duration is not None:
        args += ["--duration", str(plan.duration)]
    start = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its table. Exit 0."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="eight_disturbed")
    p.add_argument("--runs", type=int, default=12, help="runs (seeds 1..N)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    p.add_argument("--workers", default="1,2", help="worker counts, e.g. 1,2")
    args = p.parse_args(argv)
    plan = SweepPlan(args.scenario, tuple(range(1, args.runs + 1)), {}, args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        base = in_process(plan, Path(tmp) / "in-process")
        per_run = base / args.runs
        print(f"{args.runs} runs of {args.scenario}, {args.duration:g} s each")
        print(f"in process, serial: {per_run:.2f} s per run "
              f"({60.0 * args.runs / base:.1f} runs/min)")
        tiny = SweepPlan(args.scenario, (1,), {}, 0.01)
        print("workers  wall (s)  runs/min  overhead/run (s, %)  fixed (s)  "
              "marginal overhead/run (s, %)")
        for w in (int(x) for x in args.workers.split(",")):
            wall = command(plan, w, Path(tmp) / f"workers-{w}")
            fixed = command(tiny, w, Path(tmp) / f"fixed-{w}")
            overhead = wall * w / args.runs - per_run
            marginal = (wall - fixed) * w / args.runs - per_run
            print(f"{w:7d}  {wall:8.1f}  {60.0 * args.runs / wall:8.1f}  "
                  f"{overhead:8.2f} {100.0 * overhead / per_run:8.0f} %  {fixed:9.1f}  "
                  f"{marginal:14.3f} {100.0 * marginal / per_run:8.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
