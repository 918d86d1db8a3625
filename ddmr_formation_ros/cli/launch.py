"""``ddmr-formation launch``: a scenario through the ROS 2 graph (the launcher starts the
nodes, the recorder writes the bag; see ddmr_formation_ros.launcher)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .common import add_bag_args, add_command, add_scenario_args, bag_options, overrides
from .errors import CliError
from .view import add_view_option, checked_address


def _default_bag(name: str) -> Path:
    import datetime

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{name}-{stamp}"


def cmd_launch(args: argparse.Namespace) -> int:
    """Run the graph; print the bag and its metrics. Exit 0, or the launcher's status."""
    from ..analysis import metrics_from_bag
    from ..core.metrics import format_table
    from ..launcher.graph import check_only, records_here
    from ..launcher.launch import launch
    from ..settings import load_settings

    given = overrides(args)
    if args.realtime:
        given["scenario.time_mode"] = "realtime"
    if args.pace is not None:
        if args.realtime:
            raise CliError("--pace: paces a lockstep run; a --realtime run keeps the wall clock")
        given["scenario.pace"] = args.pace
    settings, params_file = load_settings(args.scenario, args.config, given)
    view = None if args.view is None else str(checked_address(args.view, "--view"))
    bag = None if args.no_bag else Path(args.bag or _default_bag(settings.scenario.name))
    only = args.only or ()
    try:
        check_only(settings, only, bag is not None)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if bag is not None:  # a symlink, a file, a non-empty directory: one line (BagError)
        from ..bag.writer import bag_directory, check_target

        bag = bag_directory(bag)
        check_target(bag)
    # The recorder's own parameters (bag.*) go to bag_recorder_node only (launcher.graph).
    recorder = {f"bag.{name}": value for name, value in bag_options(args).items()}
    if bag is not None:
        from ..provenance import custom_data

        recorder["bag.custom_data"] = custom_data(settings, args.command_line)
    result = launch(settings, params_file.resolve(), {**given, **recorder}, bag,
                    only,
                    show_progress=not args.quiet, composed=args.composed, view=view)
    if result.code != 0:
        if bag is not None and bag.exists():
            print(f"bag (up to the failure): {bag}", file=sys.stderr)
        return result.code
    if bag is not None and records_here(only):  # else the recorder runs on another host
        print(f"bag: {bag}")
        print(format_table(metrics_from_bag(bag)))
    return 0


def register(subparsers: Any) -> None:
    """Add the ``launch`` subcommand."""
    p = add_command(
        subparsers, "launch", func=cmd_launch,
        help="run a scenario through the ROS 2 graph, record a bag",
        description="Start the planner, a controller and a plant per robot and the recorder "
        "as ROS 2 nodes on ROS_DOMAIN_ID, run the scenario (lockstep unless --realtime) and "
        "print the bag and its metrics.",
        examples=("--scenario circle --composed",
                  "--scenario eight --realtime --duration 30 --view",
                  "--scenario circle --only robot1 --bag runs/multi"),
    )
    add_scenario_args(p)
    p.add_argument("--bag", help="bag directory to create (default runs/<scenario>-<time>)")
    p.add_argument("--no-bag", action="store_true", help="run without the recorder")
    p.add_argument("--realtime", action="store_true", help="pace on the wall clock")
    p.add_argument("--pace", type=float, metavar="X",
                   help="lockstep at most X times real time, to watch it (scenario.pace; "
                        "0 = as fast as possible, the default); the bag is the same")
    p.add_argument("--composed", action="store_true",
                   help="planner, controllers and plants in one process (several times faster)")
    p.add_argument("--only", action="append", metavar="PART",
                   help="start only this part of the graph, for running it across hosts: a "
                        "robot name (its plant and controller), planner or recorder; "
                        "repeatable. Every host gives the same scenario, ROS_DOMAIN_ID and "
                        "--bag/--no-bag choice; see docs/multi-host.md")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    add_view_option(p)
    add_bag_args(p)
