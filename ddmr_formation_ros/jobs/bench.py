"""``ddmr-formation bench``: real-time factors offline and through the ROS graph.

Measured on purpose, never in the unit tests. Every figure is a median over ``--runs`` runs of
the same scenario, all in one invocation, so ratios compare like with like on a noisy machine.

* offline, numerics only: the TeamStepper without building any message;
* offline, ``simulate``: the same plus encoding every message and writing the bag;
* graph, lockstep with the recorder: one process per node, and ``--composed`` (planner,
  controllers and plants in one process); steady state between the planner's first and last
  progress reports, so process start-up and shutdown are left out. The recorder's message
  count is checked against what the scenario must produce (dropped = expected - recorded).
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from .. import protocol
from ..bag.reader import open_bag
from ..settings import Settings, load_settings
from .simulate import simulate


def expected_messages(settings: Settings) -> int:
    """How many messages a complete lockstep run records (every topic, every step)."""
    clock = protocol.StepClock.of(settings.scenario)
    return sum(protocol.topic_counts(settings.robots, clock, settings.scenario.steps).values())


def _offline_numerics(settings: Settings) -> float:
    stepper = settings.stepper()
    t0 = time.perf_counter()
    for _ in stepper:
        pass
    return settings.scenario.duration / (time.perf_counter() - t0)


def _offline_simulate(settings: Settings, tmp: Path, i: int) -> float:
    t0 = time.perf_counter()
    simulate(settings, tmp / f"offline{i}", show_progress=False)
    return settings.scenario.duration / (time.perf_counter() - t0)


def _graph(settings: Settings, params_file: Path, overrides: dict, tmp: Path, name: str,
           composed: bool) -> tuple[float, int]:
    from ..launcher.launch import launch

    bag = tmp / name
    result = launch(settings, params_file, overrides, bag, show_progress=False,
                    log_dir=tmp / f"{name}_logs", composed=composed)
    if result.code != 0:
        raise RuntimeError(f"graph run failed: {result.reason}")
    with open_bag(bag) as b:
        dropped = expected_messages(settings) - b.message_count
    return result.real_time_factor or float("nan"), dropped


_CATEGORIES = (
    ("start-up (imports, node creation)",
     lambda f, n: f.startswith("<frozen") or n in ("<built-in method marshal.loads>",
                                                   "<built-in method builtins.exec>")
     or "_imp." in n or "importlib" in f or "declare_parameter" in n),
    ("compute (core numerics)", lambda f, n: "/ddmr_formation_ros/core/" in f),
    ("messages (wire encode/decode, bag write)",
     lambda f, n: any(k in f for k in ("/messages/", "/protocol.py", "/conversions.py", "/bag/"))),
    ("transport (publish, take)", lambda f, n: n in ("publish_raw", "take_message") or
     ("publish" in n and "rclpy" in f)),
    ("executor and DDS threads (spin_once, waiting sets, callbacks' glue)",
     lambda f, n: "rclpy" in f or "spin_once" in n or "method 'acquire'" in n),
)


def profile_graph(settings: Settings, params_file: Path, overrides: dict, composed: bool) -> str:
    """CPU time per lockstep step by category, from cProfile (process time) of every node."""
    import os
    import pstats

    from ..launcher.launch import launch

    with tempfile.TemporaryDirectory(prefix="ddmr-profile-") as tmpdir:
        tmp = Path(tmpdir)
        (tmp / "prof").mkdir()
        os.environ["DDMR_PROFILE_DIR"] = str(tmp / "prof")
        try:
            result = launch(settings, params_file, overrides, tmp / "bag", show_progress=False,
                            log_dir=tmp / "logs", composed=composed)
        finally:
            del os.environ["DDMR_PROFILE_DIR"]
        if result.code != 0:
            raise RuntimeError(f"graph run failed: {result.reason}")
        steps = settings.scenario.steps + 1
        lines = [f"CPU time per step ({'composed' if composed else 'one process per node'}, "
                 f"recorder on, {steps} steps; start-up included, so read the split):"]
        totals: dict[str, float] = {}
        grand = 0.0
        for prof in sorted((tmp / "prof").glob("*.prof")):
            stats = pstats.Stats(str(prof)).stats
            for (filename, _, name), (_, _, tottime, _, _) in stats.items():
                grand += tottime
                label = next((c for c, test in _CATEGORIES if test(filename, name)), "other")
                totals[label] = totals.get(label, 0.0) + tottime
        for label, value in sorted(totals.items(), key=lambda kv: -kv[1]):
            lines.append(f"  {label:<70} {1e3 * value / steps:7.3f} ms")
        lines.append(f"  {'total over all processes':<70} {1e3 * grand / steps:7.3f} ms")
        return "\n".join(lines)


def run_bench(args: argparse.Namespace) -> int:
    """Run the benchmarks and print a table of medians."""
    overrides = {"scenario.duration": args.duration}
    settings, params_file = load_settings(args.scenario, None, overrides)
    rows: dict[str, list[float]] = {}
    drops: dict[str, list[int]] = {}
    with tempfile.TemporaryDirectory(prefix="ddmr-bench-") as tmpdir:
        tmp = Path(tmpdir)
        for i in range(args.runs):
            print(f"run {i + 1}/{args.runs} ...", flush=True)
            rows.setdefault("offline, numerics only", []).append(_offline_numerics(settings))
            rows.setdefault("offline, simulate (bag written)", []).append(
                _offline_simulate(settings, tmp, i)
            )
            if not args.offline_only:
                for label, composed in (("graph, one process per node", False),
                                        ("graph, composed", True)):
                    rtf, dropped = _graph(settings, params_file.resolve(), overrides, tmp,
                                          f"{'c' if composed else 'p'}{i}", composed)
                    rows.setdefault(label, []).append(rtf)
                    drops.setdefault(label, []).append(dropped)
    print()
    print(f"scenario {settings.scenario.name}, {args.duration:g} s simulated, "
          f"{settings.scenario.control_period * 1e3:g} ms control period, {args.runs} runs")
    print(f"{'mode':<36} {'median RTF':>10} {'min':>8} {'max':>8} {'dropped':>8}")
    for label, values in rows.items():
        d = drops.get(label)
        dropped = f"{max(d)}" if d else "-"
        print(f"{label:<36} {statistics.median(values):>10.1f} {min(values):>8.1f} "
              f"{max(values):>8.1f} {dropped:>8}")
    if getattr(args, "profile", False):
        for composed in (False, True):
            print(profile_graph(settings, params_file.resolve(), overrides, composed))
    numerics = 1e3 * settings.scenario.control_period / statistics.median(
        rows["offline, numerics only"])
    offline = 1e3 * settings.scenario.control_period / statistics.median(
        rows["offline, simulate (bag written)"])
    print()
    print("where the wall time of one 10 ms step goes (from the medians above):")
    print(f"  compute (plants, planner, controllers)          {numerics:7.3f} ms")
    print(f"  messages (encode, decode, bag write)            {offline - numerics:7.3f} ms")
    for label in ("graph, one process per node", "graph, composed"):
        if label in rows:
            graph = 1e3 * settings.scenario.control_period / statistics.median(rows[label])
            print(f"  {label}: transport + executor + wake-ups {graph - offline:7.3f} ms "
                  f"(step {graph:.3f} ms)")
    base = statistics.median(rows["offline, simulate (bag written)"])
    for label in ("graph, one process per node", "graph, composed"):
        if label in rows:
            ratio = base / statistics.median(rows[label])
            print(f"offline simulate / {label}: {ratio:.1f}x")
    return 0


def scaling_overrides(n: int, duration: float) -> dict[str, Any]:
    """Parameter overrides that turn a scenario into an n-robot one for ``bench --robots``.

    The robots sit on a regular n-gon (``formation.shape: polygon``) whose circumradius keeps
    neighbours about 0.6 m apart (at least 0.5 m): 0.5 m for 3 robots, 0.97 m for 10, so the
    formation fits the paper's 4 m circle with every slot moving forward. The trajectory and
    everything else stay the scenario's: only the number of robots changes the cost of a step.
    """
    if n < 1:
        raise ValueError(f"need at least one robot, got {n}")
    size = 0.5 if n < 3 else max(0.5, 0.3 / math.sin(math.pi / n))
    return {
        "scenario.duration": duration,
        "formation.robots": [f"robot{i}" for i in range(1, n + 1)],
        "formation.shape": "polygon",
        "formation.size": size,
    }


def run_scaling(args: argparse.Namespace) -> int:
    """``bench --robots 3,5,10``: real-time factor and per-step cost against the team size.

    For each n: offline numerics, offline ``simulate`` and (unless ``--offline-only``) the
    lockstep graph with the recorder, one process per node and composed; ``--runs`` runs each
    (median). Per-step cost is the control period divided by the real-time factor (wall ms per
    step), also per robot; a least-squares line cost = a + b n summarizes the growth.
    """
    counts = sorted({int(c) for c in str(args.robots).split(",") if c.strip()})
    if not counts or counts[0] < 1:
        raise ValueError(f"--robots wants robot counts >= 1 such as 3,5,10, got {args.robots!r}")
    modes = ["offline, numerics only", "offline, simulate (bag written)"]
    if not args.offline_only:
        modes += ["graph, one process per node", "graph, composed"]
    rtf: dict[tuple[str, int], list[float]] = {}
    drops: dict[tuple[str, int], list[int]] = {}
    period = 0.0
    with tempfile.TemporaryDirectory(prefix="ddmr-bench-robots-") as tmpdir:
        tmp = Path(tmpdir)
        for n in counts:
            overrides = scaling_overrides(n, args.duration)
            settings, params_file = load_settings(args.scenario, None, overrides)
            period = settings.scenario.control_period
            for i in range(args.runs):
                print(f"{n} robots, run {i + 1}/{args.runs} ...", flush=True)
                rtf.setdefault((modes[0], n), []).append(_offline_numerics(settings))
                rtf.setdefault((modes[1], n), []).append(
                    _offline_simulate(settings, tmp, n * 1000 + i)
                )
                for label in modes[2:]:
                    composed = label == "graph, composed"
                    value, dropped = _graph(settings, params_file.resolve(), overrides, tmp,
                                            f"n{n}{'c' if composed else 'p'}{i}", composed)
                    rtf.setdefault((label, n), []).append(value)
                    drops.setdefault((label, n), []).append(dropped)
    print()
    print(f"scenario {args.scenario} with n robots on a polygon, {args.duration:g} s simulated, "
          f"{period * 1e3:g} ms control period, {args.runs} run(s) per cell (median)")
    print(f"{'mode':<33} {'n':>3} {'RTF':>8} {'min':>7} {'max':>7} {'ms/step':>8} "
          f"{'ms/step/robot':>13} {'dropped':>7}")
    for label in modes:
        for n in counts:
            values = rtf[(label, n)]
            med = statistics.median(values)
            step_ms = 1e3 * period / med
            d = drops.get((label, n))
            print(f"{label:<33} {n:>3} {med:>8.2f} {min(values):>7.2f} {max(values):>7.2f} "
                  f"{step_ms:>8.3f} {step_ms / n:>13.3f} {max(d) if d else '-':>7}")
    if len(counts) > 1:
        print()
        print("growth, least squares over n: wall ms per step = a + b n")
        for label in modes:
            costs = [1e3 * period / statistics.median(rtf[(label, n)]) for n in counts]
            b, a = _line_fit([float(n) for n in counts], costs)
            print(f"  {label:<33} a = {a:7.3f} ms, b = {b:7.3f} ms per robot")
    return 0


def _line_fit(x: list[float], y: list[float]) -> tuple[float, float]:
    """Slope and intercept of the least-squares line through (x, y)."""
    mx, my = statistics.fmean(x), statistics.fmean(y)
    sxx = sum((a - mx) ** 2 for a in x)
    slope = sum((a - mx) * (b - my) for a, b in zip(x, y, strict=True)) / sxx if sxx else 0.0
    return slope, my - slope * mx
