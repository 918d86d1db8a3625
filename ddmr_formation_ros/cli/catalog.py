"""``ddmr-formation scenarios`` and ``ddmr-formation params SCENARIO``: what can be run.

``scenarios`` lists the shipped scenarios, one line each: the name and the first comment line
of its file. ``params SCENARIO`` prints the scenario's resolved parameter file, every
parameter with its description as a comment: edit it and pass it back with ``--config``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_command

__all__ = ["cmd_params", "cmd_scenarios", "first_comment", "register"]


def first_comment(path: Path) -> str:
    """The text of the first ``#`` comment line of a file ('' if it has none)."""
    with path.open(encoding="utf-8") as f:
        for line in f:
            if line.lstrip().startswith("#"):
                return line.lstrip().lstrip("#").strip()
    return ""


def cmd_scenarios(args: argparse.Namespace) -> int:
    """Print every shipped scenario: name, then the first comment line of its file."""
    from ..settings import scenario_file, scenario_names

    names = scenario_names()
    width = max((len(n) for n in names), default=0)
    for name in names:
        print(f"{name:<{width}}  {first_comment(scenario_file(name))}".rstrip())
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    """Print the resolved parameter file of a scenario, with the descriptions as comments."""
    from ..provenance import parameter_file_text
    from ..settings import SPECS, load_settings

    settings, path = load_settings(args.scenario, None, {})
    header = [
        f"Scenario {args.scenario}: every parameter as it resolves ({path.name} and the "
        "defaults),",
        "each with its description. Edit and run with: ddmr-formation simulate --config FILE",
    ]
    descriptions = {name: spec.description for name, spec in SPECS.items()}
    print(parameter_file_text(settings.values, descriptions, header), end="")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``scenarios`` and ``params`` subcommands to ``ddmr-formation``."""
    add_command(
        subparsers, "scenarios", func=cmd_scenarios, help="list the shipped scenarios",
        description="List the scenarios shipped in config/, one line each: the name and the "
        "first comment line of its file.", examples=("",),
    )
    p = add_command(
        subparsers, "params", func=cmd_params,
        help="print a scenario's parameter file, described, ready for --config",
        description="Print the resolved parameter file of SCENARIO, every parameter with its "
        "description as a comment: edit it and run it with --config.",
        examples=("circle > mine.yaml",),
    )
    p.add_argument("scenario", help="a shipped scenario (see `ddmr-formation scenarios`)")
