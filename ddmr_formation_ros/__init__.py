"""Differential-drive robots in formation on ROS 2 Jazzy.

The Python API (:mod:`ddmr_formation_ros.api`, imported on first use, ROS-free):
``simulate(scenario, duration=None, overrides=None, bag=None)`` runs a scenario offline and
``load(bag)`` opens a recorded bag, both returning a :class:`~ddmr_formation_ros.api.Run`.
``__version__`` is the package version (package.xml).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Robot", "Run", "__version__", "load", "simulate"]

_API = ("Robot", "Run", "load", "simulate")


def __getattr__(name: str) -> Any:
    """The API's names, imported when first asked for (the CLI imports this package and must
    start fast)."""
    if name in _API:
        return getattr(importlib.import_module(f"{__name__}.api"), name)
    if name == "__version__":
        from .provenance import package_version

        return package_version()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
