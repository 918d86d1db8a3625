"""``ddmr-formation bench --realtime-capacity`` at a tiny size produces its report.

Only the report is checked (rows, columns, the verdict lines, nothing left running): timings on
a shared 2-core machine say nothing, so no speed is asserted. The measurement itself is run by
hand (docs/performance.md).
"""

from __future__ import annotations

import re

import pytest
from support import processes_with, run_cli, wait_gone

pytestmark = pytest.mark.slow
NUMBER = r"(?:[0-9.]+|nan)"


def test_capacity_bench_reports_both_variants():
    r = run_cli("bench", "--realtime-capacity", "--robots", "2", "--duration", "3",
                "--composed", "--view", timeout=300)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "real-time capacity: scenario circle" in out and "composed" in out
    for rec in ("no", "yes"):
        row = re.search(rf"^\s+2\s+{rec}\s+yes\s+(.*)$", out, re.MULTILINE)
        assert row, out
        cells = row.group(1)
        # numbers (intervals, latency, missed %, CPU) and a verdict, or the reason it failed
        # planner, probe and bag command intervals (the bag's only with the recorder)
        bag = rf"{NUMBER}/{NUMBER}/{NUMBER}" if rec == "yes" else "-"
        ok = re.fullmatch(rf"(?:{NUMBER}/{NUMBER}/{NUMBER}\s+){{2}}{bag}\s+{NUMBER}/{NUMBER}\s+"
                          rf"{NUMBER}\s+\d+\s+(?:-|{NUMBER}/{NUMBER}/{NUMBER})\s+{NUMBER}\s+"
                          rf"{NUMBER}\s+(?:yes|NO)", cells.strip())
        assert ok or cells.strip().startswith("failed: "), cells
        # the CPU line of each run that was measured
        assert ok is None or re.search(rf"^  N=2 +rec {rec:<3} .*probe \d+.*the view's client "
                                       rf"got [1-9]\d* messages.*limit: ", out, re.MULTILINE), out
    for variant in ("without", "with"):
        assert re.search(rf"^largest N that holds the 10 ms period {variant} the recorder: "
                         r"(?:2|none of \[2\])", out, re.MULTILINE), out
    assert not wait_gone("ddmr-capacity-", timeout=10.0), processes_with("ddmr-capacity-")
