"""``ddmr-formation sweep``: Monte Carlo and parameter sweeps on Dask (the ``sweep`` module).

Every combination of seed and grid values runs through the offline core on a LocalCluster of
this machine, or on an existing cluster (``--scheduler``). Writes DIR/runs.csv,
DIR/summary.json, DIR/summary.md and the figures; Ctrl-C keeps the finished runs and
``--resume`` completes the sweep. Bad input (a parameter, a value, the scheduler) is one
line and exit 2 before anything is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .common import add_command
from .errors import CliError


def _seeds(args: argparse.Namespace) -> tuple[int, ...]:
    """The seeds of --seed-list, or 1..N of --seeds N."""
    if args.seed_list is not None:
        try:
            seeds = tuple(int(s) for s in args.seed_list.split(","))
        except ValueError:
            raise CliError(f"--seed-list {args.seed_list!r}: expected integers S1,S2,...") \
                from None
        if len(set(seeds)) != len(seeds):
            raise CliError(f"--seed-list {args.seed_list!r}: a seed is given twice")
        return seeds
    if args.seeds < 1:
        raise CliError(f"--seeds {args.seeds}: must be at least 1")
    return tuple(range(1, args.seeds + 1))


def _grid(items: list[str]) -> dict[str, tuple[Any, ...]]:
    """--grid PARAM=V1,V2,... options as {PARAM: values}; each value read as YAML (so
    ``[1,2],[3,4]`` gives two lists), a scalar of a list-valued parameter broadcast to its
    length (``controller.outer_gain=20,30`` gives [20, 20] and [30, 30]; sweep.broadcast)."""
    import yaml

    from ..jobs.sweep import SEED, broadcast
    from ..settings import parse_yaml

    grid: dict[str, tuple[Any, ...]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name or not text:
            raise CliError(f"--grid {item!r}: expected PARAM=V1,V2,...")
        if name == SEED:
            raise CliError(f"--grid {name}: the seeds are --seeds N or --seed-list S1,S2,...")
        if name in grid:
            raise CliError(f"--grid {name}: given twice")
        try:
            values = [broadcast(name, v) for v in parse_yaml(f"[{text}]")]
        except yaml.YAMLError:
            raise CliError(f"--grid {item!r}: the values are not YAML scalars or lists") \
                from None
        if len(values) != len(set(map(repr, values))):
            raise CliError(f"--grid {item!r}: a value is given twice")
        grid[name] = tuple(values)
    return grid


def _client(args: argparse.Namespace):
    """The Dask client and its closer: the --scheduler's, or a new LocalCluster's."""
    from ..jobs.sweep import local_client, remote_client

    if args.scheduler is None:
        if args.workers is not None and args.workers < 1:
            raise CliError(f"--workers {args.workers}: must be at least 1")
        return local_client(args.workers)
    try:
        return remote_client(args.scheduler, timeout=args.connect_timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CliError(f"--scheduler {args.scheduler}: cannot connect ({reason})") from None


def cmd_sweep(args: argparse.Namespace) -> int:
    """Check the input, connect, run the sweep; print where it wrote. Exit 0."""
    from ..jobs.sweep import SweepPlan, execute, finished, parts_dir

    plan = SweepPlan(args.scenario, _seeds(args), _grid(args.grid), args.duration, args.bags)
    plan.validate()
    out = Path(args.out).resolve()
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {args.out}: exists and is not a directory")
    if not args.resume and parts_dir(out).is_dir() and finished(out):
        raise CliError(f"--out {args.out}: already holds a sweep; give --resume to complete "
                       "it, or another directory")
    client, close = _client(args)
    try:
        rows = execute(plan, out, client, resume=args.resume, show_progress=not args.quiet)
    finally:
        close()
    runs = len(plan.runs())
    print(f"sweep: {runs} runs, {len(rows)} rows: {out / 'runs.csv'}, {out / 'summary.json'}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = add_command(
        subparsers, "sweep", func=cmd_sweep,
        examples=("--scenario eight_disturbed --seeds 20 --out runs/sweep",
                  "--scenario circle --grid controller.kp=400,900 --grid controller.kd=30,60 "
                  "--duration 20 --out runs/grid",
                  "--scenario eight_disturbed --seeds 100 --scheduler tcp://HOST:8786 "
                  "--out runs/big"),
        help="Monte Carlo and parameter sweeps of the offline core, on this machine or a "
             "Dask cluster",
        description=(
            "Run every combination of seed (noise.seed) and --grid values through the offline "
            "core on Dask: a LocalCluster with one worker process per core, or the cluster of "
            "--scheduler. Writes DIR/runs.csv (a row per run and robot), DIR/summary.json "
            "(per grid point, robot and figure: mean, std, min, max, 95 % CI of the mean, n), "
            "DIR/summary.md (its MSE rows as a table), "
            "DIR/boxplot.png and, for a two-parameter grid, DIR/heatmap.png. Ctrl-C keeps the "
            "finished runs; --resume completes the sweep."
        ),
    )
    p.add_argument("--scenario", required=True, help="a shipped scenario, e.g. eight_disturbed")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=int, default=1, metavar="N",
                       help="seeds 1..N (default 1)")
    seeds.add_argument("--seed-list", metavar="S1,S2,...", help="these seeds")
    p.add_argument("--grid", action="append", default=[], metavar="PARAM=V1,V2,...",
                   help="sweep a parameter by its full name over these values (read as YAML), "
                        "e.g. --grid controller.kp=400,900; a list-valued parameter takes "
                        "lists or a scalar for every element: controller.outer_gain="
                        "[20,25],[30,30] or controller.outer_gain=20,30; repeatable: every "
                        "combination")
    p.add_argument("--duration", type=float, help="override scenario.duration (s)")
    engine = p.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=int, metavar="N",
                        help="worker processes of the local cluster (default: one per core)")
    engine.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask scheduler's cluster, e.g. tcp://HOST:8786")
    p.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="give up connecting to --scheduler after S seconds (default 5)")
    p.add_argument("--bags", action="store_true",
                   help="also write one bag per run to DIR/bags/<run id> (on the worker's "
                        "file system)")
    p.add_argument("--resume", action="store_true",
                   help="complete an interrupted sweep in DIR: skip the runs already there")
    p.add_argument("--out", required=True, metavar="DIR", help="directory of the results")
    p.add_argument("--quiet", action="store_true", help="no progress line")
