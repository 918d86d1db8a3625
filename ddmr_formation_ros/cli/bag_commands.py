"""``ddmr-formation info`` and ``ddmr-formation export``: looking into a bag.

``info BAG [--json]`` describes a bag as ``ros2 bag info`` does, from metadata.yaml or the MCAP
summary, never reading the messages; ``export BAG --csv DIR [--topics T ...]`` writes one CSV
per topic, as the messages are; ``export BAG --tidy --out DIR`` writes the analysis tables, one
per robot (:mod:`ddmr_formation_ros.bag.tidy`). Bad input ends as every subcommand's does: one
line on stderr, exit status 2. An export that finds fewer messages than the bag says it holds
writes what it found, says so on stderr and exits 1; a topic that cannot be decoded is named on
stderr and left out.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..exit_codes import EXIT_FAILED
from .common import add_command
from .errors import CliError

__all__ = ["cmd_export", "cmd_info", "register"]


def cmd_info(args: argparse.Namespace) -> int:
    """Print the bag's files, size, storage, distribution, times, counts and topics, then
    its custom_data (:mod:`ddmr_formation_ros.provenance`)."""
    from ..bag.info import bag_info, format_info
    from ..provenance import format_custom_data, read_custom_data

    info = bag_info(Path(args.bag))
    custom = read_custom_data(Path(args.bag))
    if args.json:
        extra = {"custom_data": custom} if custom else {}
        print(json.dumps({**info.to_json(), **extra}, indent=2))
        return 0
    print(format_info(info))
    if custom:  # what wrote the bag: scenario, seed, version, command, parameters
        print()
        print(format_custom_data(custom))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Write one CSV per topic (or, ``--tidy``, a table per robot) into a new directory;
    print what was written."""
    from ..bag.export import export_csv

    if args.tidy or args.out is not None:
        return _export_tidy(args)
    if args.csv is None:
        raise CliError("give --csv DIR (a CSV per topic) or --tidy --out DIR (a table per robot)")
    result = export_csv(Path(args.bag), Path(args.csv), args.topics)
    for topic, (name, rows) in result.files.items():
        print(f"{topic}: {result.directory / name} ({rows} rows)")
    for topic, why in result.skipped.items():
        print(f"ddmr-formation export: note: {args.bag}: skipped {topic}: {why}",
              file=sys.stderr)
    if result.short:
        print(f"ddmr-formation export: error: {args.bag}: fewer messages than the bag says it "
              f"holds: {', '.join(result.short)}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _export_tidy(args: argparse.Namespace) -> int:
    """``export BAG --tidy --out DIR``: a CSV (and Parquet, with pyarrow) per robot."""
    from ..bag.tidy import export_tidy

    if not (args.tidy and args.out is not None) or args.csv is not None or args.topics:
        raise CliError("--tidy takes --out DIR, and neither --csv nor --topics")
    result = export_tidy(Path(args.bag), Path(args.out), show_progress=not args.quiet)
    for robot, names in result.files.items():
        for name in names:
            print(f"{robot}: {result.directory / name} ({result.rows[robot]} rows)")
    if not result.parquet:
        print("ddmr-formation export: note: pyarrow is not importable, so no Parquet files "
              "(pip install 'ddmr_formation_ros[parquet]')", file=sys.stderr)
    return 0


def register(subparsers: Any) -> None:
    """Add the ``info`` and ``export`` subcommands to the ``ddmr-formation`` parser."""
    p = add_command(
        subparsers, "info", func=cmd_info, help="what a bag holds (like ros2 bag info)",
        description="Describe a bag as ros2 bag info does (files, size, storage, times, "
        "message counts, topics), from metadata.yaml or the MCAP summary, then its "
        "custom_data (scenario, seed, version, command).",
        examples=("runs/circle", "runs/circle/circle_0.mcap --json"),
    )
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")

    p = add_command(
        subparsers, "export", func=cmd_export,
        help="export a bag's topics to CSV, one file per topic",
        description="Write one CSV file per topic of BAG into a new directory (a topic that "
        "cannot be decoded is named on stderr and left out), or, with --tidy, one table per "
        "robot for analysis (CSV, and Parquet where pyarrow is importable).",
        examples=("runs/circle --csv csv/circle",
                  "runs/circle --csv csv/odom --topics /robot1/odom /robot2/odom",
                  "runs/circle --tidy --out tidy/circle"),
    )
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("--csv", metavar="DIR",
                   help="directory to create for the CSV files (must not exist or be empty)")
    p.add_argument("--topics", nargs="+", metavar="T",
                   help="only these topics (default: every topic)")
    p.add_argument("--tidy", action="store_true",
                   help="the analysis export instead: a table per robot (t, pose, slot, "
                        "e_x, e_y, wheel speeds and their reference, torques) as CSV, and "
                        "Parquet with pyarrow, into --out DIR")
    p.add_argument("--out", metavar="DIR", help="--tidy: directory to create")
    p.add_argument("--quiet", action="store_true", help="--tidy: no progress line")
