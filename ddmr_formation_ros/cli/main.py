"""``ddmr-formation``: one entry point, a subcommand per job.

Each subcommand is a few lines calling the package's modules. Bad input ends with one line on
stderr naming what is wrong and exit status 2; Ctrl-C with status 130.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from ..exit_codes import EXIT_BAD_INPUT, EXIT_INTERRUPTED
from .errors import CliError

# Further subcommands, one module each under cli/, each with ``register(subparsers)`` that adds
# its parser and sets ``func`` (a function of the parsed args returning the exit status).
_COMMAND_MODULES: tuple[str, ...] = (
    "plot", "play", "reindex", "bag_commands", "reproduce", "view", "tune", "sweep",
    "catalog",
)


class _VersionAction(argparse.Action):
    """``--version``: print the package version and exit (read only when asked for)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print the package version and exit")

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        from ..provenance import package_version

        print(f"{parser.prog} {package_version()}")
        parser.exit()


def _prepare_environment() -> None:
    """Defaults every ROS process of ours needs: localhost discovery and the ament index."""
    from ..ros_env import apply_ros_defaults

    apply_ros_defaults()


def _overrides(args: argparse.Namespace) -> dict:
    """Parameter overrides from --duration and -p NAME:=VALUE (values read as YAML)."""
    import yaml

    from ..settings import parse_yaml

    out: dict = {}
    for item in args.param:
        name, sep, text = item.partition(":=")
        if not sep or not name:
            raise CliError(f"-p {item!r}: expected NAME:=VALUE")
        try:
            out[name] = parse_yaml(text)
        except yaml.YAMLError:
            raise CliError(f"-p {item!r}: the value is not a YAML scalar or list") from None
    if getattr(args, "duration", None) is not None:
        out["scenario.duration"] = args.duration
    return out


def _settings(args: argparse.Namespace):
    from ..settings import load_settings

    settings, _ = load_settings(args.scenario, args.config, _overrides(args))
    return settings


def _bag_options(args: argparse.Namespace) -> dict:
    """BagWriter keyword options from --max-bag-size, --max-bag-duration, --chunk-size and
    --compression (only those given), checked; a bad value is a BagError naming the option."""
    from ..bag.writer import DEFAULT_CHUNK_SIZE, check_options

    given = {
        name: getattr(args, name)
        for name in ("max_bag_size", "max_bag_duration", "chunk_size", "compression")
        if getattr(args, name, None) is not None
    }
    check_options(
        given.get("max_bag_size", 0),
        given.get("max_bag_duration", 0.0),
        given.get("chunk_size", DEFAULT_CHUNK_SIZE),
        given.get("compression", "none"),
        label=lambda name: "--" + name.replace("_", "-"),
    )
    return given


def cmd_simulate(args: argparse.Namespace) -> int:
    from ..analysis import metrics_from_bag
    from ..core.metrics import format_table
    from ..simulate import simulate

    settings = _settings(args)
    out = Path(args.out)
    written = simulate(settings, out, show_progress=not args.quiet,
                       bag_options=_bag_options(args), command=args.command_line)
    print(f"bag: {out}")
    print(format_table(metrics_from_bag(written)))
    return 0


def _default_bag(name: str) -> Path:
    import datetime

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{name}-{stamp}"


def cmd_launch(args: argparse.Namespace) -> int:
    from ..analysis import metrics_from_bag
    from ..core.metrics import format_table
    from ..launcher.graph import check_only, records_here
    from ..launcher.launch import launch
    from ..settings import load_settings
    from .view import checked_address

    overrides = _overrides(args)
    if args.realtime:
        overrides["scenario.time_mode"] = "realtime"
    if args.pace is not None:
        if args.realtime:
            raise CliError("--pace: paces a lockstep run; a --realtime run keeps the wall clock")
        overrides["scenario.pace"] = args.pace
    settings, params_file = load_settings(args.scenario, args.config, overrides)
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
    recorder = {f"bag.{name}": value for name, value in _bag_options(args).items()}
    if bag is not None:
        from ..provenance import custom_data

        recorder["bag.custom_data"] = custom_data(settings, args.command_line)
    result = launch(settings, params_file.resolve(), {**overrides, **recorder}, bag,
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


def _bag_metrics(bag: str):
    """Metrics of a bag that has robots; CliError naming the bag if it has none."""
    from ..analysis import metrics_from_bag

    m = metrics_from_bag(Path(bag))
    if not m.robots:
        raise CliError(f"{bag}: no robot in the bag (no /<robot>/ground_truth with "
                       "/<robot>/reference)")
    return m


def cmd_metrics(args: argparse.Namespace) -> int:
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


def cmd_bench(args: argparse.Namespace) -> int:
    from ..bench import run_bench, run_scaling

    if args.realtime_capacity:
        from ..capacity import run_capacity

        return run_capacity(args)
    if args.robots:
        return run_scaling(args)
    return run_bench(args)


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--scenario", help="a shipped scenario: circle, circle_disturbed, eight, ...")
    g.add_argument("--config", help="a ROS 2 parameter file")
    p.add_argument("--duration", type=float, help="override scenario.duration (s)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="override one parameter, e.g. -p controller.kp:=400.0 (repeatable)")


def _add_bag_args(p: argparse.ArgumentParser) -> None:
    """Options of the bag written, as ``ros2 bag record`` names them."""
    p.add_argument("--max-bag-size", type=int, metavar="BYTES",
                   help="split: start a new file once the current one holds BYTES (0 = no split)")
    p.add_argument("--max-bag-duration", type=float, metavar="SECONDS",
                   help="split: start a new file every SECONDS of log time (0 = no split)")
    p.add_argument("--chunk-size", type=int, metavar="BYTES",
                   help="MCAP chunk size, uncompressed (default 786432); a crash loses at most "
                        "the chunk being filled")
    p.add_argument("--compression", choices=("none", "zstd"),
                   help="MCAP chunk compression (default none)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from .view import add_view_option

    parser = argparse.ArgumentParser(
        prog="ddmr-formation",
        description="Formation control of differential-drive robots as a ROS 2 graph.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("simulate", help="run a scenario without ROS transport, write a bag")
    _add_scenario_args(p)
    p.add_argument("--out", required=True, help="bag directory to create (must not hold a bag)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    _add_bag_args(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("launch", help="run a scenario through the ROS 2 graph, record a bag")
    _add_scenario_args(p)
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
    _add_bag_args(p)
    p.set_defaults(func=cmd_launch)

    p = sub.add_parser("metrics", help="tracking and formation metrics of a bag")
    p.add_argument("bag", help="bag directory (or .mcap file)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--compare", metavar="BAG2",
                   help="a second bag: both runs side by side with the ratio BAG2/BAG")
    p.set_defaults(func=cmd_metrics)

    for name in _COMMAND_MODULES:
        importlib.import_module(f"{__package__}.{name}").register(sub)

    p = sub.add_parser("bench", help="benchmarks: real-time factors, scaling, real-time capacity")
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
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ddmr-formation``."""
    _prepare_environment()
    parser = build_parser()
    args = parser.parse_args(argv)
    from ..provenance import command_line

    args.command_line = command_line(argv)  # recorded in the bags it writes
    from ..bag.errors import BagError
    from ..core.errors import ParameterError

    try:
        return int(args.func(args) or 0)
    except (ParameterError, BagError, CliError) as exc:
        print(f"ddmr-formation {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"ddmr-formation {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`)
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
