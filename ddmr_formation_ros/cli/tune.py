"""``ddmr-formation tune --out DIR``: the controller tuning study (``jobs.tuning``).

Runs the offline core over a grid of gains and writes DIR/tuning.csv and DIR/tuning.png (the
trade-off between tracking and smoothness that docs/tuning.md shows).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_command


def cmd_tune(args: argparse.Namespace) -> int:
    """Run the study; print where it wrote. Exit 0."""
    from ..jobs.tuning import run

    out = Path(args.out)
    code = run(out, show_progress=not args.quiet)
    print(f"tuning: {out / 'tuning.csv'}, {out / 'tuning.png'}")
    return code


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``tune`` subcommand."""
    p = add_command(
        subparsers, "tune", func=cmd_tune, examples=("--out runs/tuning",),
        help="the controller tuning study: tracking against smoothness over a grid of gains",
        description=(
            "Run the offline core over a grid of gains (K, kp, kd): the undisturbed whole-run "
            "MSE, stability with a one-period delay and +-20 % model error, and on "
            "eight_disturbed the MSE, torque-change RMS and yaw-rate error with and without the "
            "pose estimator. Writes DIR/tuning.csv and DIR/tuning.png (about 5 minutes)."
        ),
    )
    p.add_argument("--out", required=True, help="directory for tuning.csv and tuning.png")
    p.add_argument("--quiet", action="store_true", help="no progress line")
