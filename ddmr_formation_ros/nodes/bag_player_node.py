"""bag_player_node: replays a recorded bag (not written yet: see the bags issue).

The executable exists so that the package's layout is the contract's; it says so and exits 2.
"""

from __future__ import annotations

import sys


def main(args: list[str] | None = None) -> None:
    """Entry point of ``bag_player_node``."""
    print("error: bag_player_node is not implemented yet (replay comes with the bags issue)",
          file=sys.stderr)
    sys.exit(2)


if __name__ == "__main__":
    main()
