"""The CLI's user error, in a module of its own: the subcommand modules raise it and ``main``
catches it, also when ``main`` runs as ``python -m ddmr_formation_ros.cli.main`` (``__main__``)."""

from __future__ import annotations


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""
