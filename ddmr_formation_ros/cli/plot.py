"""``ddmr-formation plot BAG [BAG_B] -o DIR``: the run's figures (see ddmr_formation_ros.jobs.plot).

Writes paths, tracking_errors, wheel_speeds, torques and formation (``--format`` png, pdf or
svg, ``--dpi``) into DIR (created if missing) and prints their paths; a second bag is
overlaid on paths, tracking_errors and formation; ``--animate`` also writes the formation
moving (GIF, or MP4 with ffmpeg). DIR may already hold files: only those names are replaced.
Bad input (not a bag, a bag without robots, DIR a file) ends with one line on stderr and exit
status 2; a bad option value gives plot's usage line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..exit_codes import EXIT_BAD_INPUT
from .common import add_command

FORMATS = ("png", "pdf", "svg")  # ddmr_formation_ros.jobs.plot.FORMATS (not imported: fast start)
ANIMATION_NAME = "formation.gif"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def cmd_plot(args: argparse.Namespace) -> int:
    """Run ``plot``; return the exit status."""
    from ..jobs.plot import PlotError, plot_bag

    animate = None
    if args.animate is not None:
        animate = Path(args.out) / ANIMATION_NAME if args.animate == "" else Path(args.animate)
    try:
        paths = plot_bag(args.bag, args.out, show_progress=not args.quiet,
                         wheel_radius=args.wheel_radius, half_axle=args.half_axle,
                         fmt=args.format, dpi=args.dpi, compare=args.compare,
                         animate=animate, frames=args.frames, fps=args.fps)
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
        help="figures of a bag (PNG, PDF, SVG): paths, tracking errors, wheel speeds, torques, "
        "formation; a second bag overlaid; --animate: the formation moving (GIF)",
        description="Write paths, tracking_errors, wheel_speeds, torques and formation of a "
        "recorded run into DIR (only these five files are replaced). With BAG_B, its paths, "
        "tracking errors and formation errors are drawn dashed over BAG's.",
        examples=("runs/circle -o figures/circle", "runs/circle runs/circle-kp400 -o figures/ab",
                  "runs/circle -o figures/circle --format pdf --animate"),
    )
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("compare", nargs="?", metavar="BAG_B",
                   help="a second bag to overlay (e.g. the same scenario with other gains)")
    p.add_argument("-o", "--out", required=True, metavar="DIR",
                   help="output directory (created if missing; other files in it are kept)")
    p.add_argument("--format", choices=FORMATS, default="png",
                   help="file format of the figures (default png)")
    p.add_argument("--dpi", type=_positive_int, default=120,
                   help="resolution of PNG figures (dots per inch; default 120)")
    p.add_argument("--animate", nargs="?", const="", metavar="FILE",
                   help=f"also write the formation moving: FILE .gif or .mp4 (needs ffmpeg); "
                   f"default DIR/{ANIMATION_NAME}")
    p.add_argument("--frames", type=_positive_int, default=100,
                   help="frames of the animation, evenly spread over the run (default 100)")
    p.add_argument("--fps", type=float, default=20.0,
                   help="frames per second of the animation (default 20)")
    p.add_argument("--wheel-radius", type=float, metavar="R",
                   help="wheel radius r (m) for the slot's ideal wheel speeds "
                   "(default: the bag's parameters, else fitted to the bag)")
    p.add_argument("--half-axle", type=float, metavar="B",
                   help="half axle length b (m), likewise")
    p.add_argument("--quiet", action="store_true", help="no progress line")
