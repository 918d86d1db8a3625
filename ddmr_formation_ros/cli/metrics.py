"""``ddmr-formation metrics BAG``: the tracking and formation metrics of a recorded run."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from .common import add_command
from .errors import CliError


def _bag_metrics(bag: str):
    """Metrics of a bag that has robots; CliError naming the bag if it has none."""
    from ..analysis import metrics_from_bag

    m = metrics_from_bag(Path(bag))
    if not m.robots:
        raise CliError(f"{bag}: no robot in the bag (no /<robot>/ground_truth with "
                       "/<robot>/reference)")
    return m


def cmd_metrics(args: argparse.Namespace) -> int:
    """Print the metrics of a bag (or of two, side by side), as a table or JSON. Exit 0."""
    from ..core.metrics import compare_json, format_comparison, format_table

    m = _bag_metrics(args.bag)
    if args.compare is not None:
        other = _bag_metrics(args.compare)
        if args.json:
            print(json.dumps(compare_json(m, other, args.bag, args.compare), indent=2))
        else:
            print(format_comparison(m, other, args.bag, args.compare))
    elif args.json:
        print(json.dumps(m.to_json(), indent=2))
    else:
        print(format_table(m))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``metrics`` subcommand."""
    p = add_command(
        subparsers, "metrics", func=cmd_metrics,
        help="tracking and formation metrics of a bag",
        description="Print the metrics of a recorded run: per robot its tracking errors "
        "(MSE of x and y against its slot), effort and smoothness, then the formation's edge "
        "errors.",
        examples=("runs/circle", "runs/circle --compare runs/circle_disturbed --json"),
    )
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--compare", metavar="BAG2",
                   help="a second bag: both runs side by side with the ratio BAG2/BAG")
