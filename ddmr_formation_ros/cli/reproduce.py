"""``ddmr-formation reproduce``: the paper's MSE table from the ROS graph (see
ddmr_formation_ros.jobs.reproduce).

Runs the scenarios through the graph in lockstep, writes their bags, figures and REPORT.md into
the output directory, byte for byte the same on every run. Bad input (an unknown scenario, an
--out that exists and holds anything but an earlier reproduce output) ends with one line on
stderr and exit status 2 before anything runs; a scenario that fails leaves --out untouched and
exits with the launcher's status (1, or 130 when interrupted).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..exit_codes import EXIT_BAD_INPUT
from .common import add_command

DEFAULT_OUT = "runs/reproduce"


def _scenario_list(text: str) -> tuple[str, ...]:
    return tuple(part.strip() for part in text.split(","))


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run ``reproduce``; return the exit status."""
    from ..jobs.reproduce import Options, ReproduceError, reproduce

    options = Options(
        out=Path(args.out),
        duration=args.duration,
        composed=args.composed,
        scenarios=None if args.scenarios is None else _scenario_list(args.scenarios),
        show_progress=not args.quiet,
        seeds=args.seeds,
    )
    try:
        code = reproduce(options)
    except ReproduceError as exc:
        print(f"ddmr-formation reproduce: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if code == 0:
        print(Path(args.out) / "REPORT.md")
    return code


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``reproduce`` subcommand to ``ddmr-formation``."""
    from ..scenarios import MAIN_SCENARIOS, OPTIONAL_SCENARIOS

    p = add_command(
        subparsers, "reproduce", func=cmd_reproduce,
        examples=("--out runs/reproduce", "--scenarios circle,eight --duration 20 --quiet"),
        help="run the paper's scenarios through the graph; bags, figures and REPORT.md",
        description="Run circle, circle_disturbed, eight and eight_disturbed (and the optional "
        f"scenarios shipped: {', '.join(OPTIONAL_SCENARIOS)}) through the ROS 2 graph in "
        "lockstep, recording a bag each, draw their figures and write REPORT.md with the MSE "
        "table beside the paper's. Two runs give the same bytes.",
    )
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help="output directory: must not exist, be empty, or be an earlier "
                   f"reproduce output, which is replaced (default {DEFAULT_OUT})")
    p.add_argument("--duration", type=float, metavar="S",
                   help="override every scenario's duration (s of sim time)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--composed", dest="composed", action="store_true", default=True,
                      help="planner, controllers and plants in one process (default; faster)")
    mode.add_argument("--processes", dest="composed", action="store_false",
                      help="one process per node, as `launch` without --composed")
    p.add_argument("--scenarios", metavar="A,B,...",
                   help=f"only these scenarios (default: {', '.join(MAIN_SCENARIOS)} and the "
                   "optional ones shipped)")
    p.add_argument("--seeds", type=int, metavar="N",
                   help="also run circle_disturbed and eight_disturbed over the noise seeds "
                   "1..N on the offline core (the sweep machinery, not N graph runs): the "
                   "report gains every robot's mean MSE and its 95 %% interval")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
