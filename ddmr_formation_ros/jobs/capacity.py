"""``ddmr-formation bench --realtime-capacity``: how many robots the real-time graph serves.

For each team size N (``--robots``, the n-gon teams of ``bench --robots``) the graph runs in
real time (``scenario.time_mode: realtime``) for ``--duration`` s of wall clock, once without
and once with the recorder. What is measured, over the planner's run (from its first tick to its
last; start-up and shutdown left out):

* a probe node in the bench process subscribes to every robot's ``wheel_torque_cmd`` and to
  the leader's ``reference`` and notes when each message arrives (system clock, the clock the
  real-time nodes stamp with). The reference stamps are the planner's ticks; a command carries
  the stamp of the tick it answers, so the probe sees every robot's command interval, the
  periods without a command and the latency from that tick to the command's arrival;
* with the recorder, the bag also gives every plant's ticks (ground_truth stamps) and the
  commands the recorder lost (seen by the probe, missing in the bag);
* CPU: of every node process (sampled from /proc every 0.5 s), of the whole graph (children's
  CPU time over the wall time of the run, start-up included) and busy share of the machine.

A run *holds the period* D when the planner's tick interval and every robot's command interval
(at the probe) have a 99th percentile at most ``P99_MARGIN_MS`` above the machine floor's (a bare
sleep loop measured at the start of the same bench run; ``1.5 D`` when there is no floor) and
fewer than 1 % of the robot-periods are missed (planner ticks that never came, periods a robot's
command is missing for, commands the recorder lost). The bag gives a second view that does not
depend on the probe: the command intervals at the recorder (the log times of every robot's
wheel_torque_cmd), reported beside the probe's.

With ``--view`` the graph also runs the live view, watched by a Foxglove client in the bench
process (:class:`~ddmr_formation_ros.view.watch.Watcher`) subscribed to the shipped layout's
topics for the run's robots: what a person watching the run in Foxglove costs.

The report ends with the largest N that holds, with and without the recorder. The probe
costs CPU in the bench process (N + 1 deliveries per period), in both variants alike; the
zero-torque commands of the controllers' watchdog are counted apart.

The probe joins 2 s after the graph's first process started (see :class:`_LateProbe`); the
window is what it saw of the steady run (its length is in the report): use runs of 10 s or
more.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import messages
from .. import protocol as proto
from ..settings import load_settings
from .bench import scaling_overrides

P99_LIMIT = 1.5
"""Without a floor: the 99th percentile of an interval must stay under this many periods."""
P99_MARGIN_MS = 3.0
"""With a floor: the 99th percentile may exceed the floor's by at most this (ms)."""
MISSED_LIMIT = 0.01
"""Fraction of robot-periods that may be missed."""
_CLK_TCK = os.sysconf("SC_CLK_TCK")
_SAMPLE_EVERY = 0.5  # s between CPU samples


# ------------------------------------------------------------------------------ the probe
class _Probe:
    """Every robot's wheel_torque_cmd: (stamp ns, arrival ns, zero torque?) per robot, and the
    planner's ticks (the leader's reference stamps, ns).

    Runs its own executor in a thread of the bench process; ``close`` stops it.
    """

    def __init__(self, robots: Sequence[str]) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        self.received: dict[str, list[tuple[int, int, bool]]] = {r: [] for r in robots}
        self.ticks: list[int] = []
        self.node = rclpy.create_node(f"capacity_probe_{os.getpid()}")
        qos = proto.offered_qos("")
        for r in robots:
            self.node.create_subscription(
                JointState, proto.robot_topic(r, proto.TORQUE_CMD),
                lambda data, r=r: self._on_command(r, data), qos, raw=True,
            )
        self.node.create_subscription(  # the planner's ticks: one robot's reference stamps
            MultiDOFJointTrajectory, proto.robot_topic(robots[0], proto.REFERENCE),
            lambda data: self.ticks.append(messages.read_stamp(data)), qos, raw=True,
        )
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.cpu_s = 0.0
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_command(self, robot: str, data: bytes) -> None:
        arrival = time.time_ns()
        stamp, (tau_r, tau_l) = messages.decode_torque_command(data)
        self.received[robot].append((stamp, arrival, tau_r == 0.0 and tau_l == 0.0))

    def _spin(self) -> None:
        t0 = time.thread_time()
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)
        self.cpu_s = time.thread_time() - t0

    def close(self) -> None:
        """Stop the executor thread and destroy the node."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()


class _LateProbe:
    """Creates the probe in a thread once the graph's first process has run ``after`` s.

    rmw_fastrtps creates a process's DDS participant with its first node: a probe created
    after the graph's participants announces itself to them at once, whereas one created
    before waits to be found at its next periodic announcement (seconds, with localhost
    discovery), missing the start of a short run.
    """

    def __init__(self, robots: Sequence[str], sampler: _CpuSampler, after: float = 2.0) -> None:
        self.probe: _Probe | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(robots, sampler, after),
                                        daemon=True)
        self._thread.start()

    def _run(self, robots: Sequence[str], sampler: _CpuSampler, after: float) -> None:
        while not self._stop.is_set():
            first = sampler.first_seen()
            if first is not None and time.time_ns() - first >= after * 1e9:
                self.probe = _Probe(robots)
                return
            self._stop.wait(0.1)

    def close(self) -> _Probe | None:
        """Stop waiting (or stop the probe); returns the probe, if it was started."""
        self._stop.set()
        self._thread.join(timeout=10.0)
        if self.probe is not None:
            self.probe.close()
        return self.probe


# ---------------------------------------------------------------------------- CPU sampling
def _role(cmdline: list[str]) -> str:
    """'planner', 'controller', 'plant', 'recorder', 'view' or 'container' from a node's argv."""
    text = " ".join(cmdline)
    for module, role in (("plant_node", "plant"), ("ctc_controller_node", "controller"),
                         ("formation_planner_node", "planner"), ("bag_recorder_node", "recorder"),
                         ("nodes.container", "container"), ("view.node", "view")):
        if module in text:
            return role
    return "other"


def _busy_ticks() -> tuple[int, int]:
    """(busy, total) clock ticks of the whole machine since boot, from /proc/stat."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return sum(fields) - idle, sum(fields)


class _CpuSampler:
    """Samples, every 0.5 s, the CPU time of every process whose argv contains ``marker``
    (the run's unique parameter file) and the machine's busy time."""

    def __init__(self, marker: str) -> None:
        self.marker = marker
        self.procs: dict[int, tuple[str, list[tuple[int, float]]]] = {}
        self.machine: list[tuple[int, int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(_SAMPLE_EVERY)

    def sample(self) -> None:
        """One sample of every matching process and of the machine."""
        now = time.time_ns()
        self.machine.append((now, *_busy_ticks()))
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                argv = (entry / "cmdline").read_bytes().split(b"\0")
                if not any(self.marker.encode() in a for a in argv):
                    continue
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            cpu = (int(stat[11]) + int(stat[12])) / _CLK_TCK  # utime + stime (s)
            pid = int(entry.name)
            if pid not in self.procs:
                self.procs[pid] = (_role([a.decode(errors="replace") for a in argv]), [])
            self.procs[pid][1].append((now, cpu))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def first_seen(self) -> int | None:
        """When the first process of the graph was seen (ns), or None."""
        starts = [samples[0][0] for _, samples in list(self.procs.values()) if samples]
        return min(starts) if starts else None

    def per_role(self, t0: int, t1: int) -> dict[str, list[float]]:
        """CPU use of each process over [t0, t1] (fraction of one core), grouped by role."""
        out: dict[str, list[float]] = {}
        for role, samples in self.procs.values():
            inside = [(t, c) for t, c in samples if t0 <= t <= t1]
            if len(inside) >= 2 and inside[-1][0] > inside[0][0]:
                (ta, ca), (tb, cb) = inside[0], inside[-1]
                out.setdefault(role, []).append((cb - ca) / ((tb - ta) * 1e-9))
        return out

    def machine_busy(self, t0: int, t1: int) -> float:
        """Busy fraction of all cores over [t0, t1]."""
        inside = [s for s in self.machine if t0 <= s[0] <= t1]
        if len(inside) < 2:
            return float("nan")
        (_, b0, n0), (_, b1, n1) = inside[0], inside[-1]
        return (b1 - b0) / (n1 - n0) if n1 > n0 else float("nan")


# -------------------------------------------------------------------------------- analysis
def _stats_ms(intervals_ns: np.ndarray) -> tuple[float, float, float]:
    """(median, 99th percentile, max) of intervals, in ms; NaN when there are none."""
    if intervals_ns.size == 0:
        return (float("nan"),) * 3
    ms = intervals_ns * 1e-6
    return float(np.median(ms)), float(np.percentile(ms, 99)), float(ms.max())


def _pooled_intervals(series: Sequence[np.ndarray]) -> np.ndarray:
    """Consecutive differences within each sorted series, pooled."""
    parts = [np.diff(np.sort(s)) for s in series if s.size > 1]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


@dataclass
class RunResult:
    """What one real-time run measured (times in ms, fractions in [0, 1], CPU in cores)."""

    robots: int
    recorder: bool
    viewer: bool = False
    error: str = ""
    ticks: int = 0
    expected_ticks: int = 0
    planner_ms: tuple[float, float, float] = (float("nan"),) * 3
    command_ms: tuple[float, float, float] = (float("nan"),) * 3
    latency_ms: tuple[float, float] = (float("nan"),) * 2
    missed_ticks: int = 0
    missing_commands: int = 0
    zero_commands: int = 0
    start_ms: float = float("nan")
    window_s: float = 0.0
    plant_ms: tuple[float, float, float] | None = None
    recorder_lost: int | None = None
    bag_command_ms: tuple[float, float, float] | None = None
    view_received: int | None = None
    cpu_roles: dict[str, list[float]] = field(default_factory=dict)
    graph_cores: float = float("nan")
    machine_busy: float = float("nan")
    probe_cores: float = float("nan")

    @property
    def missed_fraction(self) -> float:
        """Missed robot-periods: absent planner ticks, absent commands, commands not recorded."""
        if not self.expected_ticks:
            return 1.0
        lost = self.robots * self.missed_ticks + self.missing_commands
        lost += self.recorder_lost or 0
        return lost / (self.robots * self.expected_ticks)

    def holds(self, limit_ms: float) -> bool:
        """The criterion of the module docstring, with the p99 limit (ms) of :func:`p99_limit`."""
        if self.error:
            return False
        limit = limit_ms
        return (self.planner_ms[1] < limit and self.command_ms[1] < limit
                and self.missed_fraction < MISSED_LIMIT)


def p99_limit(period_ms: float, floor: tuple[float, float, float] | None) -> float:
    """The p99 an interval must stay under (ms): the floor's p99 + P99_MARGIN_MS, else 1.5 D."""
    return floor[1] + P99_MARGIN_MS if floor is not None else P99_LIMIT * period_ms


def _expected(first: int, last: int, period_ns: int) -> int:
    """Periods from tick ``first`` to tick ``last`` (ns), both included."""
    return round((last - first) / period_ns) + 1


def analyse_probe(result: RunResult, probe: _Probe, period_ns: int) -> tuple[int, int] | None:
    """Fill the planner, command and latency figures from the probe; returns the window
    measured (ns), or None when the probe saw too little.

    The window is the steady run: from the moment every robot is under control (its first
    non-zero command; the delay after the planner's first tick is ``start_ms``) to the first
    of the last ticks. A command is stamped with the tick it answers (the planner's or the
    plant's, depending on what the controller acts on); each robot is due one per period, so
    its missing commands are the periods of the window without one."""
    control = {r: sorted({s for s, _, zero in cmds if not zero})
               for r, cmds in probe.received.items()}
    if len(probe.ticks) < 2 or not all(control.values()):
        return None
    ticks = np.unique(np.array(probe.ticks, dtype=np.int64))
    t0 = max(int(ticks[0]), *(c[0] for c in control.values()))
    t1 = min(int(ticks[-1]), *(c[-1] for c in control.values()))
    if t1 - t0 < 2 * period_ns:
        return None
    result.start_ms = (t0 - int(ticks[0])) * 1e-6
    result.window_s = (t1 - t0) * 1e-9
    ticks = ticks[(ticks >= t0) & (ticks <= t1)]
    result.ticks = ticks.size
    result.expected_ticks = _expected(t0, t1, period_ns)
    result.missed_ticks = max(0, result.expected_ticks - ticks.size)
    result.planner_ms = _stats_ms(np.diff(ticks))
    arrivals, latencies = [], []
    for r, cmds in probe.received.items():
        inside = [(s, a) for s, a, zero in cmds if not zero and t0 <= s <= t1]
        result.zero_commands += sum(1 for s, a, zero in cmds if zero and t0 <= a <= t1)
        stamps = {s for s, _ in inside}
        first, last = control[r][0], control[r][-1]
        due = _expected(max(first, t0), min(last, t1), period_ns)
        result.missing_commands += max(0, due - len(stamps))
        arrivals.append(np.array([a for _, a in inside], dtype=np.int64))
        latencies.extend(a - s for s, a in inside)
    result.command_ms = _stats_ms(_pooled_intervals(arrivals))
    lat = np.array(latencies, dtype=np.float64) * 1e-6
    result.latency_ms = (float(np.median(lat)), float(np.percentile(lat, 99)))
    return t0, t1


def analyse_bag(result: RunResult, bag: Path, robots: Sequence[str],
                received: dict[str, list[tuple[int, int, bool]]], window: tuple[int, int]) -> None:
    """From the bag: every plant's ticks (ground_truth stamps), the command intervals at the
    recorder (log times) and the commands the probe got but the recorder lost."""
    from ..bag.reader import open_bag

    t0, t1 = window
    truth = {proto.robot_topic(r, proto.GROUND_TRUTH): r for r in robots}
    torque = {proto.robot_topic(r, proto.TORQUE_CMD): r for r in robots}
    plant_ticks: dict[str, list[int]] = {r: [] for r in robots}
    recorded: dict[str, set[int]] = {r: set() for r in robots}
    logged: dict[str, list[int]] = {r: [] for r in robots}
    with open_bag(bag) as b:
        for topic, _, log_time, raw in b.raw_messages([*truth, *torque]):
            stamp = messages.read_stamp(bytes(raw))
            if not t0 <= stamp <= t1:
                continue
            if topic in truth:
                plant_ticks[truth[topic]].append(stamp)
            else:
                recorded[torque[topic]].add(stamp)
                logged[torque[topic]].append(log_time)
    result.bag_command_ms = _stats_ms(_pooled_intervals(
        [np.array(v, dtype=np.int64) for v in logged.values()]))
    result.plant_ms = _stats_ms(_pooled_intervals(
        [np.array(v, dtype=np.int64) for v in plant_ticks.values()]))
    seen = {r: {s for s, _, zero in received[r] if not zero and t0 <= s <= t1} for r in robots}
    result.recorder_lost = sum(len(seen[r] - recorded[r]) for r in robots)


# ------------------------------------------------------------------------------------ runs
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_once(scenario: str, n: int, duration: float, recorder: bool, composed: bool,
             tmp: Path, viewer: bool = False) -> RunResult:
    """One real-time run of n robots (with or without the recorder, the watched view),
    measured."""
    from ..launcher.launch import launch
    from ..view.layout import formation_layout, layout_topics
    from ..view.watch import Watcher

    overrides = {**scaling_overrides(n, duration), "scenario.time_mode": "realtime"}
    settings, shipped = load_settings(scenario, None, overrides)
    name = f"n{n}{'r' if recorder else ''}{'v' if viewer else ''}"
    params = tmp / f"{name}-{os.getpid()}-{time.monotonic_ns()}.yaml"  # a unique argv marker
    shutil.copy(shipped, params)
    period_ns = settings.scenario.period_ns
    result = RunResult(n, recorder, viewer)
    sampler = _CpuSampler(str(params))
    late = _LateProbe(settings.robots, sampler)
    view = f"127.0.0.1:{_free_port()}" if viewer else None
    watcher = (Watcher(f"ws://{view}", layout_topics(formation_layout(settings.robots)))
               if view else None)
    children0 = os.times()
    wall0 = time.monotonic()
    bag = tmp / name if recorder else None
    try:
        outcome = launch(settings, params, overrides, bag, show_progress=False,
                         log_dir=tmp / f"{name}-logs", composed=composed, view=view)
    finally:
        wall = time.monotonic() - wall0
        children = os.times()
        probe = late.close()
        sampler.close()
        if watcher is not None:
            result.view_received = sum(watcher.close().values())
    if outcome.code != 0:
        result.error = f"graph run: {outcome.reason}"
        return result
    if probe is None:
        result.error = "the run ended before the probe started"
        return result
    window = analyse_probe(result, probe, period_ns)
    if window is None:
        counts = ", ".join(f"{r} {sum(not z for _, _, z in c)}"
                           for r, c in probe.received.items())
        result.error = (f"too little reached the probe: {len(probe.ticks)} references, "
                        f"control commands {counts}")
        return result
    if bag is not None:
        analyse_bag(result, bag, settings.robots, probe.received, window)
    result.cpu_roles = sampler.per_role(*window)
    result.machine_busy = sampler.machine_busy(*window)
    used = (children.children_user - children0.children_user
            + children.children_system - children0.children_system)
    result.graph_cores = used / wall  # start-up and shutdown included
    result.probe_cores = probe.cpu_s / wall
    return result


def limit(result: RunResult) -> str:
    """What ran out first, from the CPU figures: the machine's cores, or one process's core."""
    busiest = max(((max(v), role) for role, v in result.cpu_roles.items()), default=(0.0, ""))
    if result.machine_busy >= 0.85:
        return f"the machine's cores ({100 * result.machine_busy:.0f} % busy, all processes)"
    if busiest[0] >= 0.9:
        return f"one {busiest[1]} process ({100 * busiest[0]:.0f} % of a core)"
    return "no core saturated (scheduling and wake-up latency)"


def _fmt3(v: tuple[float, float, float]) -> str:
    return "/".join(f"{x:.1f}" for x in v)


def timer_floor(period: float, seconds: float = 5.0) -> tuple[float, float, float]:
    """The machine's own wake-up jitter: intervals (ms; median, p99, max) of a bare Python
    loop sleeping to a ``period`` (s) grid for ``seconds`` s, no ROS. No graph can hold its
    period more tightly than this."""
    intervals = []
    last = next_tick = time.monotonic()
    for _ in range(max(2, round(seconds / period))):
        next_tick += period
        time.sleep(max(0.0, next_tick - time.monotonic()))
        now = time.monotonic()
        intervals.append(now - last)
        last = now
    ms = np.array(intervals) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 99)), float(ms.max())


def format_report(results: Sequence[RunResult], period_ms: float, duration: float,
                  composed: bool, scenario: str,
                  floor: tuple[float, float, float] | None = None) -> str:
    """The report: one row per run, CPU per role, then the largest N that holds."""
    layout = "composed" if composed else "one process per node"
    limit_ms = p99_limit(period_ms, floor)
    bound = (f"<= floor p99 + {P99_MARGIN_MS:g} ms = {limit_ms:.1f} ms" if floor is not None
             else f"< {P99_LIMIT:g} D")
    lines = [
        f"real-time capacity: scenario {scenario} with N robots on a polygon, D = "
        f"{period_ms:g} ms, {duration:g} s per run, {layout}, {os.cpu_count()} cores",
        f"holds = p99 of planner and command intervals {bound} and missed < "
        f"{100 * MISSED_LIMIT:g} % of robot-periods",
    ]
    if floor is not None:
        lines.append(f"machine floor: a bare Python loop sleeping to the {period_ms:g} ms grid "
                     f"(no ROS), intervals med/p99/max {_fmt3(floor)} ms")
    lines += [
        "",
        f"{'N':>3} {'rec':>3} {'view':>4} {'planner ms med/p99/max':>23} "
        f"{'command ms med/p99/max':>23} {'bag cmd ms med/p99/max':>23} "
        f"{'latency ms':>11} {'missed %':>8} {'zero cmd':>8} {'plant ms med/p99/max':>21} "
        f"{'graph cores':>11} {'busy %':>6} {'holds':>5}",
    ]
    for r in results:
        rec = "yes" if r.recorder else "no"
        view = "yes" if r.viewer else "no"
        if r.error:
            lines.append(f"{r.robots:>3} {rec:>3} {view:>4} failed: {r.error}")
            continue
        plant = _fmt3(r.plant_ms) if r.plant_ms is not None else "-"
        bag_cmd = _fmt3(r.bag_command_ms) if r.bag_command_ms is not None else "-"
        lat = f"{r.latency_ms[0]:.1f}/{r.latency_ms[1]:.1f}"
        lines.append(
            f"{r.robots:>3} {rec:>3} {view:>4} {_fmt3(r.planner_ms):>23} "
            f"{_fmt3(r.command_ms):>23} {bag_cmd:>23} "
            f"{lat:>11} {100 * r.missed_fraction:>8.2f} {r.zero_commands:>8} {plant:>21} "
            f"{r.graph_cores:>11.2f} {100 * r.machine_busy:>6.0f} "
            f"{'yes' if r.holds(limit_ms) else 'NO':>5}"
        )
    lines += ["", "CPU per node process over the planner's run (% of one core; mean, max):"]
    for r in results:
        if r.error:
            continue
        roles = ", ".join(f"{role} {100 * np.mean(v):.0f}/{100 * max(v):.0f}"
                          for role, v in sorted(r.cpu_roles.items())) or "(window too short)"
        extra = ""
        if r.recorder_lost is not None:
            extra = f"; recorder lost {r.recorder_lost} commands"
        if r.view_received is not None:
            extra += f"; the view's client got {r.view_received} messages"
        lines.append(f"  N={r.robots:<3} rec {'yes' if r.recorder else 'no ':<3} {roles}; "
                     f"probe {100 * r.probe_cores:.0f}{extra}; planner ticks {r.ticks}/"
                     f"{r.expected_ticks}, missing commands {r.missing_commands}; control "
                     f"{r.start_ms:.0f} ms after the first tick; window {r.window_s:.1f} s; "
                     f"limit: {limit(r)}")
    lines.append("")
    for recorder in (False, True):
        runs = [r for r in results if r.recorder == recorder]
        held = [r.robots for r in runs if r.holds(limit_ms)]
        counts = sorted(r.robots for r in runs)
        best = max(held) if held else None
        gap = [n for n in counts if best is not None and n < best and n not in held]
        note = f" (but not {', '.join(map(str, gap))})" if gap else ""
        lines.append(f"largest N that holds the {period_ms:g} ms period "
                     f"{'with' if recorder else 'without'} the recorder: "
                     f"{best if best is not None else f'none of {counts}'}{note}")
    return "\n".join(lines)


def run_capacity(args: argparse.Namespace) -> int:
    """``bench --realtime-capacity``: run every N with and without the recorder, report."""
    import rclpy

    from ..launcher.launch import ros_environment
    from ..ros_env import apply_ros_defaults

    counts = sorted({int(c) for c in str(args.robots or "3,5,10,15,20").split(",") if c.strip()})
    if not counts or counts[0] < 1:
        raise ValueError(f"--robots wants robot counts >= 1 such as 3,5,10, got {args.robots!r}")
    variants = {"both": (False, True), "on": (True,), "off": (False,)}[args.recorder]
    apply_ros_defaults()
    results: list[RunResult] = []
    period_ms = load_settings(args.scenario, None, {})[0].scenario.control_period * 1e3
    print("machine floor: 5 s of a bare sleep loop ...", flush=True)
    floor = timer_floor(period_ms * 1e-3)
    with ros_environment() as env, tempfile.TemporaryDirectory(prefix="ddmr-capacity-") as tmpd:
        os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]  # the probe joins the graph's domain
        rclpy.init()
        try:
            for n in counts:
                for recorder in variants:
                    print(f"{n} robots, recorder {'on' if recorder else 'off'}"
                          f"{', view watched' if args.view else ''}: "
                          f"{args.duration:g} s in real time ...", flush=True)
                    results.append(run_once(args.scenario, n, args.duration, recorder,
                                            args.composed, Path(tmpd), args.view))
        finally:
            rclpy.shutdown()
    print()
    print(format_report(results, period_ms, args.duration, args.composed, args.scenario,
                        floor))
    return 0
