"""The parameter table of docs/parameters.md is the schema's (settings.PARAMETERS), row for row.

To regenerate it after changing the schema: ``python -m test.test_readme`` prints the table.
"""

from __future__ import annotations

import re
from pathlib import Path

from ddmr_formation_ros.settings import PARAMETERS, ParamSpec

PARAMETERS_PAGE = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"
_ROW = re.compile(r"^\| `(?P<name>[a-z_.]+)` \| (?P<type>\w+) \| `(?P<default>[^`]*)` \| .*\|$")


def table_row(spec: ParamSpec) -> str:
    """The table row of one parameter."""
    return f"| `{spec.name}` | {spec.type} | `{spec.default}` | {spec.description} |"


def test_parameter_table_matches_the_schema() -> None:
    rows = [line for line in PARAMETERS_PAGE.read_text(encoding="utf-8").splitlines()
            if _ROW.match(line)]
    assert rows == [table_row(p) for p in PARAMETERS]


if __name__ == "__main__":
    print("| parameter | type | default | meaning (units) |\n|---|---|---|---|")
    for p in PARAMETERS:
        print(table_row(p))
