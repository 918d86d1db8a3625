"""``ddmr-formation reindex BAG``: rebuild metadata.yaml, recover files a crash left unfinished.

The only command that modifies a bag (that is its job): a damaged data file is replaced by its
recovered version (the original kept as ``<file>.orig`` unless ``--no-backup``) and
metadata.yaml is written anew. Every other command only reads bags.
"""

from __future__ import annotations

import argparse

from .common import add_command


def cmd_reindex(args: argparse.Namespace) -> int:
    """Reindex the bag; print a line per file and one for the metadata. Exit 0."""
    from ..bag.reindex import reindex

    result = reindex(args.bag, backup=not args.no_backup)
    for line in result.lines():
        print(line)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``reindex`` subcommand."""
    p = add_command(
        subparsers, "reindex", func=cmd_reindex,
        examples=("runs/circle", "runs/crashed --no-backup"),
        help="rebuild a bag's metadata.yaml from its MCAP files; recover a recorder's crash",
        description=(
            "Rebuild metadata.yaml from the MCAP files of BAG (like ros2 bag reindex) and "
            "recover files without footer and summary (a recorder killed with SIGKILL): every "
            "message written whole is kept, the damaged file is replaced atomically and its "
            "original kept as <file>.orig."
        ),
    )
    p.add_argument("bag", help="bag directory")
    p.add_argument("--no-backup", action="store_true",
                   help="do not keep the originals of recovered files as <file>.orig")
