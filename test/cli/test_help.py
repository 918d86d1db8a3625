"""Every subcommand's ``--help`` has a description and an example; a usage error prints the
usage of the subcommand it is about; a misspelt subcommand gets the closest one."""

from __future__ import annotations

import pytest
from support import run_cli

from ddmr_formation_ros.cli.main import _subparsers, build_parser

COMMANDS = _subparsers(build_parser())


def test_every_subcommand_is_a_registered_module() -> None:
    from ddmr_formation_ros.cli.main import COMMAND_MODULES

    assert len(COMMANDS) >= len(COMMAND_MODULES) == 13
    assert {"simulate", "launch", "metrics", "bench", "plot", "export"} <= set(COMMANDS)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_has_a_description_and_an_example(name: str) -> None:
    parser = COMMANDS[name]
    assert parser.description and len(parser.description) > 40, name
    assert parser.epilog and parser.epilog.startswith("example"), name
    assert f"  ddmr-formation {name}" in parser.epilog
    text = parser.format_help()
    assert parser.epilog in text and parser.description.splitlines()[0] in text


def test_an_unknown_option_prints_the_subcommands_usage() -> None:
    proc = run_cli("plot", "bag", "-o", "out", "--colour", "red", timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith("usage: ddmr-formation plot ")
    assert proc.stderr.rstrip().endswith(
        "ddmr-formation plot: error: unrecognized arguments: --colour red")


def test_a_misspelt_subcommand_gets_the_closest_one() -> None:
    proc = run_cli("simulat", "--scenario", "circle", timeout=60)
    assert proc.returncode == 2
    assert "unknown command 'simulat' (did you mean simulate?)" in proc.stderr
    proc = run_cli("zzz", timeout=60)
    assert proc.returncode == 2
    assert "unknown command 'zzz'; choose one of simulate, " in proc.stderr
