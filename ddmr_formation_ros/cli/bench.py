"""``ddmr-formation bench``: real-time factors, scaling with the number of robots and the
real-time capacity of the graph (ddmr_formation_ros.jobs.bench and .capacity)."""

from __future__ import annotations

import argparse
from typing import Any

from .common import add_command


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmark the options select; return its exit status."""
    from ..jobs.bench import run_bench, run_scaling

    if args.realtime_capacity:
        from ..jobs.capacity import run_capacity

        return run_capacity(args)
    if args.robots:
        return run_scaling(args)
    return run_bench(args)


def register(subparsers: Any) -> None:
    """Add the ``bench`` subcommand."""
    p = add_command(
        subparsers, "bench", func=cmd_bench,
        help="benchmarks: real-time factors, scaling, real-time capacity",
        description="Time a scenario offline and through the graph (the median of --runs), "
        "or, with --robots, how the time per step grows with the number of robots, or, with "
        "--realtime-capacity, how many robots the real-time graph holds.",
        examples=("--duration 10 --runs 3", "--robots 3,5,10 --offline-only",
                  "--realtime-capacity --robots 3,5 --duration 10"),
    )
    p.add_argument("--scenario", default="circle")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds per run")
    p.add_argument("--runs", type=int, default=5, help="runs; the median is reported")
    p.add_argument("--offline-only", action="store_true", help="skip the ROS graph runs")
    p.add_argument("--profile", action="store_true",
                   help="also profile one graph run of each kind: CPU time per step by category")
    p.add_argument("--robots", metavar="N,N,...",
                   help="scaling mode: the scenario with N robots on a polygon for each N "
                        "(e.g. 3,5,10): real-time factor and wall ms per step (and per robot)")
    p.add_argument("--realtime-capacity", action="store_true",
                   help="run the real-time graph with each N of --robots (default "
                        "3,5,10,15,20) for --duration s, with and without the recorder: "
                        "control-period jitter, missed periods, CPU, the largest N that holds")
    p.add_argument("--recorder", choices=("both", "on", "off"), default="both",
                   help="--realtime-capacity: runs with the recorder, without, or both")
    p.add_argument("--composed", action="store_true",
                   help="--realtime-capacity: planner, controllers and plants in one process")
    p.add_argument("--view", action="store_true",
                   help="--realtime-capacity: also run the live view, watched by a Foxglove "
                        "client subscribed to the shipped layout's topics")
