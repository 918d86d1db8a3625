"""``ddmr-formation plot BAG -o DIR``: the run's figures as PNG files (see ddmr_formation_ros.plot).

Writes paths.png, tracking_errors.png, wheel_speeds.png, torques.png and formation.png into DIR
(created if missing) and prints their paths. DIR may already hold files: only those five names
are replaced, nothing else is touched. Bad input (not a bag, a bag without robots, DIR a file)
ends with one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys

from ..exit_codes import EXIT_BAD_INPUT
from .common import add_command


def cmd_plot(args: argparse.Namespace) -> int:
    """Run ``plot``; return the exit status."""
    from ..plot import PlotError, plot_bag

    try:
        paths = plot_bag(args.bag, args.out, show_progress=not args.quiet,
                         wheel_radius=args.wheel_radius, half_axle=args.half_axle)
    except PlotError as exc:
        print(f"ddmr-formation plot: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for path in paths:
        print(path)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plot`` subcommand to ``ddmr-formation``."""
    p = add_command(
        subparsers, "plot", func=cmd_plot,
        help="figures of a bag as PNG: paths, tracking errors, wheel speeds, torques, formation",
        description="Write paths.png, tracking_errors.png, wheel_speeds.png, torques.png and "
        "formation.png of a recorded run into DIR (only these five files are replaced).",
        examples=("runs/circle -o figures/circle",),
    )
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("-o", "--out", required=True, metavar="DIR",
                   help="output directory (created if missing; other files in it are kept)")
    p.add_argument("--wheel-radius", type=float, metavar="R",
                   help="wheel radius r (m) for the slot's ideal wheel speeds "
                   "(default: bag metadata, else fitted to the bag)")
    p.add_argument("--half-axle", type=float, metavar="B",
                   help="half axle length b (m), likewise")
    p.add_argument("--quiet", action="store_true", help="no progress line")
