"""The parameter tables of docs/parameters.md are the schema's (params.TABLES: the scenario's,
the recorder's, the player's), row for row and in that order.

To regenerate them after changing the schema: ``python -m ddmr_formation_ros.params`` prints
the tables.
"""

from __future__ import annotations

import re
from pathlib import Path

from ddmr_formation_ros.params import TABLES, table_row

PARAMETERS_PAGE = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"
_ROW = re.compile(r"^\| `(?P<name>[a-z_.]+)` \| (?P<type>\w+) \| `(?P<default>[^`]*)` \| .*\|$")


def test_parameter_tables_match_the_schema() -> None:
    rows = [line for line in PARAMETERS_PAGE.read_text(encoding="utf-8").splitlines()
            if _ROW.match(line)]
    assert rows == [table_row(p) for specs in TABLES.values() for p in specs]
