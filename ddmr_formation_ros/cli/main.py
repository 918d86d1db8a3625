"""``ddmr-formation``: one entry point, a subcommand per job, one module each under cli/.

Every subcommand module has ``register(subparsers)``, which adds its parser (help, description,
examples: :func:`~ddmr_formation_ros.cli.common.add_command`) and sets ``func`` (a function of
the parsed args returning the exit status). Bad input ends with one line on stderr naming what
is wrong and exit status 2 (a usage error also prints the subcommand's usage); Ctrl-C with
status 130 (:mod:`ddmr_formation_ros.exit_codes`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ..exit_codes import EXIT_BAD_INPUT, EXIT_INTERRUPTED
from .errors import CliError

COMMAND_MODULES: tuple[str, ...] = (
    "simulate", "launch", "metrics", "plot", "play", "reindex", "bag_commands", "reproduce",
    "view", "tune", "sweep", "catalog", "bench",
)
"""The subcommand modules under cli/, in the order ``--help`` lists their subcommands."""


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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="ddmr-formation",
        description="Formation control of differential-drive robots as a ROS 2 graph.",
        epilog="Run `ddmr-formation COMMAND --help` for a command's options and examples.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__package__}.{name}").register(sub)
    return parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The parser of every subcommand, by name."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse the command line; a usage error prints the usage of the subcommand it is about.

    A misspelt subcommand is refused with the closest one (``did you mean``); arguments the
    subcommand does not know are refused by the subcommand's parser (its usage, not the
    top-level one).
    """
    from ..params import did_you_mean

    commands = _subparsers(parser)
    words = list(sys.argv[1:] if argv is None else argv)
    first = next((w for w in words if not w.startswith("-")), None)
    if first is not None and first not in commands:
        parser.error(f"unknown command {first!r}{did_you_mean(first, commands)}; "
                     f"choose one of {', '.join(commands)}")
    args, extras = parser.parse_known_args(words)
    if extras:
        commands[args.command].error(f"unrecognized arguments: {' '.join(extras)}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ddmr-formation``."""
    _prepare_environment()
    args = parse(build_parser(), argv)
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
