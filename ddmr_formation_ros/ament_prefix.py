"""Make a virtual environment an ament prefix of this package, as a colcon install is.

``make venv`` runs ``python -m ddmr_formation_ros.ament_prefix VENV``. An editable pip install
writes the executables into ``VENV/bin/`` and no ``data_files``, so this adds what ament and
``ros2 run`` look for in a prefix:

- ``share/ament_index/resource_index/packages/ddmr_formation_ros``: the marker by which
  ``ament_index_python`` (``ros2 pkg prefix``) finds the package in the prefix;
- ``share/ddmr_formation_ros/{package.xml,config}``: links to the source tree;
- ``lib/ddmr_formation_ros/<node>``: a link to ``VENV/bin/<node>`` for every node executable
  (not the ``ddmr-formation`` CLI), where ``ros2 run`` and ``ros2 pkg executables`` look
  (``<prefix>/lib/<package>/``). With the venv ahead of a colcon install on
  AMENT_PREFIX_PATH, or without one, ``ros2 run ddmr_formation_ros plant_node`` then starts the
  venv's node; with the install ahead, the install's.

Nothing here imports ROS.
"""

from __future__ import annotations

import sys
from importlib.metadata import distribution
from pathlib import Path

PACKAGE = "ddmr_formation_ros"
CLI = "ddmr-formation"


def node_executables() -> list[str]:
    """The console scripts of the installed package that are nodes (setup.py's entry
    points, without the CLI)."""
    scripts = distribution(PACKAGE).entry_points.select(group="console_scripts")
    return sorted(e.name for e in scripts if e.name != CLI)


def expose(prefix: Path, source: Path, bin_dir: Path | None = None) -> list[Path]:
    """Write the marker, the share/ links and the lib/ node launchers into ``prefix``.

    Args:
        prefix: the venv (an ament prefix from now on).
        source: the source tree (package.xml, config/).
        bin_dir: where the node executables are (default ``prefix/bin``).

    Returns:
        The launchers written (``prefix/lib/ddmr_formation_ros/<node>``).
    """
    bin_dir = bin_dir or prefix / "bin"
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.touch()
    share = prefix / "share" / PACKAGE
    share.mkdir(parents=True, exist_ok=True)
    for name in ("package.xml", "config"):
        _link(share / name, source.resolve() / name)
    lib = prefix / "lib" / PACKAGE
    lib.mkdir(parents=True, exist_ok=True)
    launchers = []
    for node in node_executables():
        target = bin_dir / node
        if not target.is_file():
            raise FileNotFoundError(f"{target}: no such executable (is the package installed "
                                    "into this prefix?)")
        _link(lib / node, target.resolve())
        launchers.append(lib / node)
    return launchers


def _link(path: Path, target: Path) -> None:
    """path -> target as a symbolic link, replacing an earlier link or file of that name."""
    if path.is_symlink() or path.is_file():
        path.unlink()
    path.symlink_to(target)


def main() -> None:
    """``python -m ddmr_formation_ros.ament_prefix PREFIX [SOURCE]`` (SOURCE: the current
    directory)."""
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: python -m ddmr_formation_ros.ament_prefix PREFIX [SOURCE]")
    prefix = Path(sys.argv[1])
    source = Path(sys.argv[2]) if len(sys.argv) == 3 else Path.cwd()
    for launcher in expose(prefix, source):
        print(f"{launcher} -> {launcher.resolve()}")


if __name__ == "__main__":
    main()
