"""The exit statuses of every process of the package: ``ddmr-formation`` and its subcommands,
the nodes, the launcher. Every module imports them from here."""

from __future__ import annotations

EXIT_OK = 0
"""Done: the run reached its end, the command did its job."""
EXIT_FAILED = 1
"""A run failed or is incomplete: a node of the graph failed, a scenario of ``reproduce``
failed, an export found fewer messages than the bag says it holds."""
EXIT_BAD_INPUT = 2
"""Bad input (a usage error): one line on stderr naming the parameter, option or file."""
EXIT_TIMEOUT = 3
"""Lockstep: a node waited longer than scenario.step_timeout (or graph.start_timeout)."""
EXIT_DIVERGED = 4
"""A plant's state became non-finite (the simulation diverged)."""
EXIT_INTERRUPTED = 130
"""Stopped by SIGINT or SIGTERM before the end (128 + SIGINT, as a shell reports it)."""
