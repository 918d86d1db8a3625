"""What the subcommand modules share: how a subcommand is added (help, description, example),
the scenario options (``--scenario``/``--config``, ``--duration``, ``-p``) and the options of a
bag written (``--max-bag-size``, ...)."""

from __future__ import annotations

import argparse
import textwrap
from collections.abc import Callable
from typing import Any

from ..params import COMPRESSIONS, default
from .errors import CliError

__all__ = ["add_bag_args", "add_command", "add_scenario_args", "bag_options", "overrides",
           "settings"]


def add_command(subparsers: Any, name: str, *, help: str, description: str,
                examples: tuple[str, ...], func: Callable[[argparse.Namespace], int]
                ) -> argparse.ArgumentParser:
    """Add subcommand ``name``: its one-line help, a description (wrapped) and examples (the
    epilog of ``--help``), run by ``func`` (the parsed args -> exit status)."""
    text = "\n\n".join(textwrap.fill(part, 88) for part in description.split("\n\n"))
    epilog = "example" + ("s" if len(examples) > 1 else "") + ":\n" + "\n".join(
        f"  ddmr-formation {name} {e}".rstrip() for e in examples)
    p = subparsers.add_parser(name, help=help, description=text, epilog=epilog,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.set_defaults(func=func)
    return p


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """``--scenario NAME`` or ``--config FILE``, ``--duration S`` and ``-p NAME:=VALUE``."""
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--scenario", help="a shipped scenario: circle, circle_disturbed, eight, ...")
    g.add_argument("--config", help="a ROS 2 parameter file")
    p.add_argument("--duration", type=float, help="override scenario.duration (s)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="override one parameter, e.g. -p controller.kp:=400.0 (repeatable)")


def add_bag_args(p: argparse.ArgumentParser) -> None:
    """Options of the bag written, as ``ros2 bag record`` names them."""
    p.add_argument("--max-bag-size", type=int, metavar="BYTES",
                   help="split: start a new file once the current one holds BYTES (0 = no split)")
    p.add_argument("--max-bag-duration", type=float, metavar="SECONDS",
                   help="split: start a new file every SECONDS of log time (0 = no split)")
    p.add_argument("--chunk-size", type=int, metavar="BYTES",
                   help=f"MCAP chunk size, uncompressed (default {default('bag.chunk_size')}); "
                        "a crash loses at most the chunk being filled")
    p.add_argument("--compression", choices=COMPRESSIONS,
                   help=f"MCAP chunk compression (default {default('bag.compression')})")


def overrides(args: argparse.Namespace) -> dict:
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


def settings(args: argparse.Namespace):
    """The Settings of --scenario/--config with the overrides."""
    from ..settings import load_settings

    loaded, _ = load_settings(args.scenario, args.config, overrides(args))
    return loaded


def bag_options(args: argparse.Namespace) -> dict:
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
