"""``ddmr-formation simulate``: a scenario on the offline core, without ROS transport, into a
bag that equals the graph's lockstep bag byte for byte (see ddmr_formation_ros.jobs.simulate)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .common import add_bag_args, add_command, add_scenario_args, bag_options, settings


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run the scenario, write the bag, print its path and metrics. Exit 0."""
    from ..analysis import metrics_from_bag
    from ..core.metrics import format_table
    from ..jobs.simulate import simulate

    out = Path(args.out)
    written = simulate(settings(args), out, show_progress=not args.quiet,
                       bag_options=bag_options(args), command=args.command_line)
    print(f"bag: {out}")
    print(format_table(metrics_from_bag(written)))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``simulate`` subcommand."""
    p = add_command(
        subparsers, "simulate", func=cmd_simulate,
        help="run a scenario without ROS transport, write a bag",
        description="Run a scenario on the offline core (no ROS needed) and write its bag: "
        "the same bytes as the lockstep graph's (`launch`) bag. Prints the bag and its "
        "tracking and formation metrics.",
        examples=("--scenario circle --out runs/circle",
                  "--scenario eight --duration 20 -p controller.kp:=900.0 --out runs/eight"),
    )
    add_scenario_args(p)
    p.add_argument("--out", required=True, help="bag directory to create (must not hold a bag)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    add_bag_args(p)
