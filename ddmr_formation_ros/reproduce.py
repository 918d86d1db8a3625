"""``ddmr-formation reproduce``: the paper's MSE table, from the ROS graph, byte for byte.

:func:`reproduce` runs each scenario through the real ROS 2 graph in lockstep with the recorder
on (:func:`ddmr_formation_ros.launcher.launch.launch`; composed by default), one bag each under
``OUT/bags/<scenario>``, draws the five ``plot`` figures of each bag under
``OUT/figures/<scenario>/`` and writes ``OUT/REPORT.md``: the MSE e_x and e_y of every robot
and scenario beside the paper's figures (docs/model.md section 4) and the targets, whether
each is met, how every figure was obtained (scenario file and its sha256, the parameters that
differ from the defaults, the seed, the package version, the commands) and the figures as
relative image links.

Seeds: with ``--seeds N`` the disturbed paper scenarios (circle_disturbed, eight_disturbed)
also run over the noise seeds 1..N through the offline core (``tuning.closed_loop``, by the
sweep machinery of :mod:`ddmr_formation_ros.sweep` in this process, not N graph runs), and the
report gains their mean and 95 % interval of every robot's MSE e_x, e_y beside the single-seed
graph figures and the paper's; the sweep's runs.csv, summary.json, summary.md and boxplot.png
are kept under ``OUT/seeds/<scenario>/``.

Scenarios: the paper's four (:data:`MAIN_SCENARIOS`) are mandatory when no selection is given;
the optional ones (:data:`OPTIONAL_SCENARIOS`: the push pair, the N-robot formations, morph,
lemniscate) are run and get their own sections when their file is shipped in ``config/``, and
are skipped silently otherwise.

Reproducible: two runs write the same bytes, in every file. The report holds no time stamp,
wall time, real-time factor, host name, absolute path or file size (the output directory
appears as ``<out>``). A lockstep run records the same messages every time, but the recorder
registers the topics in the order it discovers them and writes each step's messages in the
order they arrive, so its files differ from run to run; each recorded bag is therefore copied
in a canonical order (:func:`canonical_bag`: same messages, bytes, log times and QoS) and the
report gives that copy's content digest. A recording with fewer messages than a complete
lockstep run has (a recorder that fell behind loses messages) is run again, up to
:data:`ATTEMPTS` times. The PNG files are drawn at ``plot``'s fixed dpi and
stripped of their text and time chunks (:func:`normalize_png`: matplotlib writes its version
as ``Software``), so they hold pixels only.

Output directory: ``OUT`` must not exist, or be an empty directory, or be the output of an
earlier ``reproduce`` (it holds the marker file :data:`MARKER` and nothing but what reproduce
writes); in the last two cases it is replaced as a whole. Anything else is refused before
anything runs. Everything is written into a hidden temporary sibling that is renamed to ``OUT``
at the very end, so a failed or interrupted run leaves ``OUT`` as it was; the recorder's own
bags and the node logs go to a second hidden sibling, deleted at the end, except that the node
logs of a failed run are kept in ``OUT.failed-logs`` (those of a successful run hold wall-clock
times and are not part of the output).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import shutil
import struct
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .analysis import PushFigures
from .core.metrics import (
    EFFORT_COLUMNS,
    SMOOTH_AFTER,
    Metrics,
    RobotMetrics,
    format_length,
    format_mse,
    format_settling,
    format_value,
)
from .exit_codes import EXIT_FAILED
from .provenance import custom_data, package_version
from .scenarios import (
    MAIN_SCENARIOS,
    N_ROBOT_SCENARIOS,
    OPTIONAL_SCENARIOS,
    OTHER_SCENARIOS,
    PUSH_SCENARIOS,
)
from .settings import SPECS, Settings, check_type, config_dir, load_settings

if TYPE_CHECKING:
    from .sweep import SweepPlan

__all__ = [
    "MAIN_SCENARIOS",
    "MARKER",
    "OPTIONAL_SCENARIOS",
    "Options",
    "ReproduceError",
    "available_scenarios",
    "check_out",
    "command_line",
    "normalize_png",
    "render_report",
    "reproduce",
    "select_scenarios",
]

PAPER_BEST_UNDISTURBED = (4.5152e-10, 3.3945e-10)
"""The paper's best undisturbed (MSE e_x, MSE e_y) (m^2)."""
PAPER_WORST = (1.0e-5, 1.1e-5)
"""The paper's worst (MSE e_x, MSE e_y) (m^2): figure-eight with disturbance, R_F2."""
PAPER_WORST_ROW = ("eight_disturbed", "robot3")
TARGET_UNDISTURBED = 4.5e-10
"""Target for both MSE e_x and MSE e_y of every robot in an undisturbed scenario (m^2)."""
TARGET_DISTURBED = 1e-6
"""Target for both MSEs of every robot in a disturbed scenario (m^2)."""

MARKER = ".ddmr-reproduce"
"""File that marks a directory as reproduce output (so a later run may replace it)."""
MARKER_TEXT = "ddmr-formation reproduce output: the next reproduce run into it replaces it.\n"
OUTPUT_ENTRIES = frozenset({MARKER, "REPORT.md", "bags", "figures", "seeds"})
"""Everything reproduce writes at the top of the output directory."""
OUT_LABEL = "<out>"
"""How the report names the output directory (never by its path)."""
ATTEMPTS = 3
"""Runs of a scenario before an incomplete recording (the recorder lost messages) is a
failure: a complete lockstep recording is always the same, so running again is safe (it
then exits with EXIT_FAILED, as for a failed node)."""
SEED_FILES = ("runs.csv", "summary.json", "summary.md", "boxplot.png")
"""What reproduce keeps of a scenario's seed sweep, in OUT/seeds/<scenario>/."""
SETTLED_FIELDS = ("mse_x_settled", "mse_y_settled")
"""Optional RobotMetrics attributes: the MSEs after settling, shown when present."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_DROPPED_CHUNKS = frozenset({b"tEXt", b"zTXt", b"iTXt", b"tIME"})
"""Ancillary PNG chunks that carry text or time rather than pixels: removed."""


class ReproduceError(ValueError):
    """Bad input to ``reproduce`` (unknown scenario, unusable --out): one line, exit 2."""


@dataclass(frozen=True)
class Options:
    """What to reproduce and where.

    Attributes:
        out: output directory (see the module docstring for what may already be there).
        duration: overrides every scenario's ``scenario.duration`` (s); None: the files' own.
        composed: planner, controllers and plants in one process (else one process per node).
        scenarios: the scenarios asked for; None: the paper's four and every optional one
            shipped.
        show_progress: progress lines on stderr.
        seeds: also run the disturbed paper scenarios over the noise seeds 1..seeds on the
            offline core (see the module docstring); None: not.
    """

    out: Path
    duration: float | None = None
    composed: bool = True
    scenarios: tuple[str, ...] | None = None
    show_progress: bool = True
    seeds: int | None = None


@dataclass(frozen=True)
class Plan:
    """One scenario, validated before anything runs.

    Attributes:
        name: scenario name (file stem).
        params_file: its parameter file.
        settings: the validated settings the graph runs with.
        overrides: the parameter overrides reproduce passes to launch.
    """

    name: str
    params_file: Path
    settings: Settings
    overrides: Mapping[str, Any]


@dataclass(frozen=True)
class Outcome:
    """One scenario run: its plan, the metrics of its bag, the bag's message count and
    content digest (:func:`canonical_bag`)."""

    plan: Plan
    metrics: Metrics
    messages: int = 0
    bag_sha256: str = ""
    push: PushFigures | None = None
    seeds: Mapping[str, Any] | None = None
    """summary.json of the scenario's seed sweep (``--seeds``), or None."""


# ------------------------------------------------------------------------------ scenarios


def package_root() -> Path:
    """The folder holding package.xml and config/ (source tree or installed share/)."""
    return config_dir().parent


def available_scenarios() -> tuple[str, ...]:
    """The scenarios reproduce knows whose file is shipped: the paper's four (always listed)
    and the optional ones present, in report order."""
    cfg = config_dir()
    return MAIN_SCENARIOS + tuple(n for n in OPTIONAL_SCENARIOS if (cfg / f"{n}.yaml").is_file())


def select_scenarios(requested: Sequence[str] | None) -> tuple[str, ...]:
    """The scenarios to run, in report order, each once.

    Raises:
        ReproduceError: a requested name is not a known scenario (or its file is missing),
            or the selection is empty.
    """
    known = available_scenarios()
    if requested is None:
        return known
    names = [n.strip() for n in requested]
    if not names or any(not n for n in names):
        raise ReproduceError("--scenarios: give a comma-separated list of scenario names")
    for name in names:
        if name not in known:
            raise ReproduceError(f"--scenarios: unknown scenario {name!r}; known: "
                                 f"{', '.join(known)}")
    return tuple(n for n in known if n in names)


def plan_scenario(name: str, duration: float | None) -> Plan:
    """Load and validate one scenario (ParameterError names a bad value)."""
    overrides: dict[str, Any] = {"scenario.time_mode": "lockstep"}
    if duration is not None:
        overrides["scenario.duration"] = duration
    settings, path = load_settings(name, None, overrides)
    return Plan(name, path.resolve(), settings, overrides)


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_disturbed(settings: Settings) -> bool:
    """Friction, measurement noise or a push acts in this scenario."""
    n = settings.noise
    return bool(settings.friction.coulomb or settings.friction.viscous or n.position_stddev
                or n.heading_stddev or n.wheel_speed_stddev
                or (settings.push_robot and settings.push.duration))


def target_for(plan: Plan) -> float | None:
    """The MSE target (m^2) of a paper scenario's robots; None for the others."""
    if plan.name not in MAIN_SCENARIOS:
        return None
    return TARGET_DISTURBED if is_disturbed(plan.settings) else TARGET_UNDISTURBED


def seeded(plan: Plan, options: Options) -> bool:
    """This scenario also runs over ``options.seeds`` noise seeds: a disturbed paper
    scenario, when --seeds is given."""
    return (options.seeds is not None and plan.name in MAIN_SCENARIOS
            and is_disturbed(plan.settings))


def seed_plan(plan: Plan, options: Options) -> SweepPlan:
    """The sweep.SweepPlan of a scenario's seeds 1..N, with the graph run's parameters."""
    from .sweep import DURATION, SweepPlan

    fixed = {k: v for k, v in plan.overrides.items() if k != DURATION}
    return SweepPlan(plan.name, tuple(range(1, (options.seeds or 1) + 1)),
                     duration=options.duration, fixed=fixed)


def run_seeds(plan: Plan, options: Options, work: Path, dest: Path) -> dict[str, Any]:
    """Run a scenario's seed sweep in this process (work: its scratch directory) and keep
    :data:`SEED_FILES` in ``dest`` (the PNG normalized); its summary.json."""
    import json

    from .sweep import execute

    execute(seed_plan(plan, options), work, client=None, show_progress=options.show_progress)
    dest.mkdir(parents=True, exist_ok=True)
    for name in SEED_FILES:
        shutil.copyfile(work / name, dest / name)
        if name.endswith(".png"):
            normalize_png(dest / name)
    return json.loads((dest / "summary.json").read_text(encoding="utf-8"))


def role(index: int) -> str:
    """The paper's name of the robot at a formation position: R_L, then R_F1, R_F2, ..."""
    return "R_L" if index == 0 else f"R_F{index}"


# --------------------------------------------------------------------------- output folder


def check_out(out: Path) -> str:
    """What ``out`` is now: 'new' (absent), 'empty' or 'previous' (an earlier reproduce output).

    Raises:
        ReproduceError: it is a file, or a directory holding anything else.
    """
    if not out.exists() and not out.is_symlink():
        return "new"
    if out.is_symlink() or not out.is_dir():
        raise ReproduceError(f"--out {out}: exists and is not a directory")
    try:
        entries = {e.name for e in out.iterdir()}
    except OSError as err:
        raise ReproduceError(f"--out {out}: cannot read it ({err.strerror})") from None
    if not entries:
        return "empty"
    if MARKER in entries and entries <= OUTPUT_ENTRIES:
        return "previous"
    raise ReproduceError(f"--out {out}: exists, is not empty and is not an earlier reproduce "
                         "output; choose a new directory")


def normalize_png(path: Path) -> None:
    """Rewrite a PNG without its text and time chunks (tEXt, zTXt, iTXt, tIME), in place.

    What is left (IHDR, pHYs from the fixed dpi, IDAT, IEND, ...) depends on the pixels only.

    Raises:
        ReproduceError: not a well-formed PNG.
    """
    data = path.read_bytes()
    if data[:8] != PNG_SIGNATURE:
        raise ReproduceError(f"{path}: not a PNG file")
    kept = [data[:8]]
    pos = 8
    while True:
        if pos + 12 > len(data):
            raise ReproduceError(f"{path}: truncated PNG chunk at byte {pos}")
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        end = pos + 12 + length
        if end > len(data):
            raise ReproduceError(f"{path}: truncated PNG chunk {kind!r} at byte {pos}")
        if kind not in PNG_DROPPED_CHUNKS:
            kept.append(data[pos:end])
        pos = end
        if kind == b"IEND":
            break
    clean = b"".join(kept)
    if clean != data:
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_bytes(clean)
        os.replace(tmp, path)


def canonical_bag(src: Path, dst: Path, custom: Mapping[str, str] | None = None
                  ) -> tuple[dict[str, int], str]:
    """Copy the bag ``src`` to ``dst`` in a canonical order; return (messages per topic,
    content sha256). ``custom``: the copy's metadata custom_data.

    The recorder registers topics in the order it discovers them and writes each step's
    messages in the order they arrive, both of which vary from run to run; the copy registers
    the topics sorted by name and writes the messages by log time, then topic (then recorded
    order). Every message keeps its bytes and log time, every topic its type and offered QoS
    profiles, so the copy holds the same messages, and two lockstep runs give the same bytes.
    The digest covers (topic, log time, bytes) of every message in that order.

    Raises:
        BagError: ``src`` cannot be read or ``dst`` written.
        ReproduceError: the messages do not come in log-time order.
    """
    from .bag.player import offered_qos_profiles
    from .bag.reader import open_bag
    from .bag.writer import BagWriter

    digest = hashlib.sha256()
    counts: dict[str, int] = {}
    profiles = offered_qos_profiles(src)
    with open_bag(src) as bag, BagWriter(dst, custom_data=custom) as out:
        handles = {}
        for topic, msgtype in sorted(bag.topics.items()):
            handles[topic] = out.add_topic(topic, msgtype, profiles.get(topic))
        group: list[tuple[str, bytes]] = []
        group_time: int | None = None

        def flush() -> None:
            for topic, raw in sorted(group, key=lambda item: item[0]):
                out.write(handles[topic], group_time, raw)
                name = topic.encode()
                digest.update(struct.pack(">IQI", len(name), group_time, len(raw)))
                digest.update(name)
                digest.update(raw)
                counts[topic] = counts.get(topic, 0) + 1
            group.clear()

        for topic, _, log_time, raw in bag.raw_messages():
            if group_time is not None and log_time < group_time:
                raise ReproduceError(f"{src}: messages out of log-time order on {topic}")
            if log_time != group_time:
                flush()
                group_time = log_time
            group.append((topic, bytes(raw)))
        flush()
    return counts, digest.hexdigest()


def expected_counts(settings: Settings) -> dict[str, int]:
    """Messages per topic of a complete lockstep recording: every topic of the graph at each
    of the steps + 1 stamps, the markers every ``formation.marker_period``, /tf every
    ``formation.tf_period``, /tf_static once."""
    from . import protocol

    clock = protocol.StepClock.of(settings.scenario)
    return protocol.topic_counts(settings.robots, clock, settings.scenario.steps)


def missing_messages(counts: Mapping[str, int], settings: Settings) -> str:
    """'' when ``counts`` is a complete recording, else what is missing (one line)."""
    expected = expected_counts(settings)
    short = {t: n - counts.get(t, 0) for t, n in expected.items() if counts.get(t, 0) != n}
    if not short:
        return ""
    total = sum(expected.values()) - sum(counts.get(t, 0) for t in expected)
    worst = sorted(short.items(), key=lambda item: (-abs(item[1]), item[0]))[:3]
    return (f"{total} of {sum(expected.values())} messages missing ("
            + ", ".join(f"{t}: {n}" for t, n in worst) + (", ..." if len(short) > 3 else "")
            + ")")


def _rmtree(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        with contextlib.suppress(OSError):
            path.unlink()


def _publish(staging: Path, out: Path) -> None:
    """Put the finished ``staging`` in the place of ``out`` (absent, empty or an old output)."""
    state = check_out(out)  # again: something may have appeared while the scenarios ran
    if state == "new":
        os.replace(staging, out)
        return
    trash = out.parent / f".{out.name}.reproduce-old-{os.getpid()}"
    os.replace(out, trash)
    try:
        os.replace(staging, out)
    except OSError:
        os.replace(trash, out)
        raise
    _rmtree(trash)


# ------------------------------------------------------------------------------- commands


def _fmt_float(value: float) -> str:
    return repr(float(value))


def command_line(options: Options) -> str:
    """The reproduce command, with the output directory as ``<out>``."""
    argv = ["ddmr-formation", "reproduce", "--out", OUT_LABEL]
    if options.duration is not None:
        argv += ["--duration", _fmt_float(options.duration)]
    argv.append("--composed" if options.composed else "--processes")
    if options.scenarios is not None:
        argv += ["--scenarios", ",".join(options.scenarios)]
    if options.seeds is not None:
        argv += ["--seeds", str(options.seeds)]
    return " ".join(argv)


def seed_command(plan: Plan, options: Options) -> str:
    """The sweep command that gives a scenario's seed sweep alone."""
    argv = ["ddmr-formation", "sweep", "--scenario", plan.name, "--seeds", str(options.seeds)]
    if options.duration is not None:
        argv += ["--duration", _fmt_float(options.duration)]
    return " ".join([*argv, "--out", f"{OUT_LABEL}/seeds/{plan.name}"])


def scenario_commands(plan: Plan, options: Options) -> list[str]:
    """The launch and plot commands that give this scenario's bag and figures alone."""
    bag = f"{OUT_LABEL}/bags/{plan.name}"
    argv = ["ddmr-formation", "launch", "--scenario", plan.name]
    if options.duration is not None:
        argv += ["--duration", _fmt_float(options.duration)]
    file_mode = _file_values(plan).get("scenario.time_mode", SPECS["scenario.time_mode"].default)
    if file_mode != "lockstep":
        argv += ["-p", "scenario.time_mode:=lockstep"]
    if options.composed:
        argv.append("--composed")
    argv += ["--bag", bag]
    plot = ["ddmr-formation", "plot", bag, "-o", f"{OUT_LABEL}/figures/{plan.name}"]
    return [" ".join(argv), " ".join(plot)]


# ------------------------------------------------------------------------------- provenance


def _file_values(plan: Plan) -> dict[str, Any]:
    from .settings import read_parameter_file

    return read_parameter_file(plan.params_file)


def _value_text(value: Any) -> str:
    """A parameter value as in a parameter file / ``-p`` (YAML flow style)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value) if value == "" or value.strip() != value else value
    return str(value)


def effective_values(plan: Plan) -> dict[str, Any]:
    """Every parameter as the nodes get it: the settings plus what the launcher sets
    (``graph.record``: the recorder takes part)."""
    values = dict(plan.settings.values)
    values["graph.record"] = True
    return values


def differing_parameters(plan: Plan) -> list[tuple[str, str, str, str]]:
    """(name, value, default, set by) of every parameter that differs from its default."""
    file_values = _file_values(plan)
    rows = []
    for name, value in effective_values(plan).items():
        spec = SPECS[name]
        default = check_type(spec, spec.default)
        if value == default:
            continue
        if name == "graph.record":
            source = "launcher (recorder on)"
        elif name == "scenario.duration" and "scenario.duration" in plan.overrides:
            source = "--duration"
        elif name in plan.overrides and file_values.get(name) != value:
            source = "reproduce"
        else:
            source = "scenario file"
        rows.append((name, _value_text(value), _value_text(default), source))
    return sorted(rows)


# ----------------------------------------------------------------------------------- report


def settled_fields() -> tuple[str, ...]:
    """The after-settling MSE attributes RobotMetrics has (none, or both)."""
    names = {f.name for f in dataclasses.fields(RobotMetrics)}
    return SETTLED_FIELDS if all(n in names for n in SETTLED_FIELDS) else ()


def _row_met(m: RobotMetrics, target: float | None, fields: Sequence[str] = ("mse_x", "mse_y")
             ) -> str:
    """'yes' when both MSEs (``fields`` of ``m``) are finite and within target, else 'no'."""
    if target is None:
        return "-"
    values = [getattr(m, f) for f in fields]
    if not all(v is not None and math.isfinite(v) for v in values):
        return "-"
    ok = all(v <= target for v in values)
    return "yes" if ok else "no"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _robots(outcome: Outcome) -> list[tuple[int, str, RobotMetrics]]:
    order = list(outcome.plan.settings.robots)
    names = sorted(outcome.metrics.robots, key=lambda n: (order.index(n) if n in order
                                                          else len(order), n))
    return [(order.index(n) if n in order else -1, n, outcome.metrics.robots[n]) for n in names]


def _role(index: int) -> str:
    return role(index) if index >= 0 else "-"


def _paper_cells(scenario: str, robot: str, disturbed: bool) -> tuple[str, str]:
    if (scenario, robot) == PAPER_WORST_ROW:
        return f"{PAPER_WORST[0]:.1e} (worst)", f"{PAPER_WORST[1]:.1e} (worst)"
    if not disturbed and scenario in MAIN_SCENARIOS:
        return (f"{PAPER_BEST_UNDISTURBED[0]:.4e} (best)",
                f"{PAPER_BEST_UNDISTURBED[1]:.4e} (best)")
    return "-", "-"


def _mse_table(outcomes: Sequence[Outcome]) -> list[str]:
    settled = settled_fields()
    head = ["scenario", "robot", "MSE e_x (m²)", "MSE e_y (m²)"]
    if settled:
        head += ["MSE e_x settled (m²)", "MSE e_y settled (m²)"]
    head += ["paper MSE e_x", "paper MSE e_y", "target (m²)", "met"]
    if settled:
        head.append("met settled")
    rows = []
    for o in outcomes:
        target = target_for(o.plan)
        disturbed = is_disturbed(o.plan.settings)
        for index, name, m in _robots(o):
            row = [f"`{o.plan.name}`", f"{_role(index)} ({name})", format_mse(m.mse_x),
                   format_mse(m.mse_y)]
            if settled:
                row += [format_mse(getattr(m, f)) for f in settled]
            row += [*_paper_cells(o.plan.name, name, disturbed),
                    "-" if target is None else f"≤ {target:.1e}", _row_met(m, target)]
            if settled:
                row.append(_row_met(m, target, settled))
            rows.append(row)
    return _table(head, rows)


def _comparison(outcomes: Sequence[Outcome]) -> list[str]:
    by_name = {o.plan.name: o for o in outcomes}
    undisturbed = [(o, i, n, m) for o in outcomes if o.plan.name in MAIN_SCENARIOS
                   and not is_disturbed(o.plan.settings) for i, n, m in _robots(o)]
    rows = []
    if undisturbed:
        o, i, n, m = min(undisturbed, key=lambda r: (r[3].mse_x + r[3].mse_y, r[0].plan.name,
                                                     r[2]))
        ours = [f"`{o.plan.name}` {_role(i)} ({n})", format_mse(m.mse_x), format_mse(m.mse_y)]
    else:
        ours = ["not run", "-", "-"]
    rows.append(["best, undisturbed", f"{PAPER_BEST_UNDISTURBED[0]:.4e}",
                 f"{PAPER_BEST_UNDISTURBED[1]:.4e}", *ours])
    scenario, robot = PAPER_WORST_ROW
    worst = by_name.get(scenario)
    if worst is not None and robot in worst.metrics.robots:
        m = worst.metrics.robots[robot]
        index = list(worst.plan.settings.robots).index(robot)
        ours = [f"`{scenario}` {_role(index)} ({robot})", format_mse(m.mse_x),
                format_mse(m.mse_y)]
    else:
        ours = ["not run", "-", "-"]
    rows.append(["worst, figure-eight disturbed, R_F2", f"{PAPER_WORST[0]:.1e}",
                 f"{PAPER_WORST[1]:.1e}", *ours])
    return _table(["figure", "paper MSE e_x (m²)", "paper MSE e_y (m²)", "this run",
                   "MSE e_x (m²)", "MSE e_y (m²)"], rows)


def _seeds_section(outcomes: Sequence[Outcome], options: Options) -> list[str]:
    """The disturbed scenarios over the noise seeds: per robot the mean and 95 % interval of
    MSE e_x and e_y, beside the graph run's (one seed) and the paper's figures."""
    from .sweep import interval, number

    seeded_runs = [o for o in outcomes if o.seeds is not None]
    n = options.seeds
    lines = [f"## Over {n} noise seeds", "",
             f"The disturbed scenarios again over the noise seeds `noise.seed` = 1..{n}, through "
             "the offline core (`tuning.closed_loop`, the TeamStepper the graph's nodes run) by "
             "the sweep machinery of `ddmr-formation sweep`, in this process: these are not "
             f"{n} graph runs. Mean and 95 % interval of the mean (Student's t, n - 1 degrees "
             "of freedom; '-' with fewer than 2 seeds) over the seeds of every robot's "
             "whole-run MSE, beside the graph run above (the scenario file's seed) and the "
             "paper's figures (m²).", ""]
    rows = []
    for o in seeded_runs:
        robots = o.seeds["points"][0]["robots"]
        disturbed = is_disturbed(o.plan.settings)
        for index, name, m in _robots(o):
            sx, sy = robots[name]["mse_x"], robots[name]["mse_y"]
            rows.append([f"`{o.plan.name}`, seeds 1..{n}", f"{_role(index)} ({name})",
                         number(sx["mean"]),
                         interval(sx["ci95"]), number(sy["mean"]), interval(sy["ci95"]),
                         str(sx["n"]), format_mse(m.mse_x), format_mse(m.mse_y),
                         *_paper_cells(o.plan.name, name, disturbed)])
    lines += _table(["scenario", "robot", "mean MSE e_x", "95 % interval e_x", "mean MSE e_y",
                     "95 % interval e_y", "n", "graph e_x", "graph e_y", "paper e_x",
                     "paper e_y"], rows)
    for o in seeded_runs:
        name = o.plan.name
        lines += ["", f"`{name}`: the sweep's files are `seeds/{name}/` (runs.csv: a row per "
                      "seed and robot; summary.json; summary.md: mean, std, interval, min, max, "
                      "n); alone:", "", "```sh", seed_command(o.plan, options), "```", "",
                  f"![{name}: MSE over the seeds](seeds/{name}/boxplot.png)"]
    return lines


def _targets_summary(outcomes: Sequence[Outcome]) -> list[str]:
    rows = [(o, m) for o in outcomes for _, _, m in _robots(o) if target_for(o.plan) is not None]
    met = sum(_row_met(m, target_for(o.plan)) == "yes" for o, m in rows)
    after = ""
    if settled := settled_fields():
        met_settled = sum(_row_met(m, target_for(o.plan), settled) == "yes" for o, m in rows)
        after = f" ({met_settled} after settling)"
    return [
        f"Targets, on both MSE e_x and MSE e_y of every robot: undisturbed ≤ "
        f"{TARGET_UNDISTURBED:.1e} m², disturbed ≤ {TARGET_DISTURBED:.1e} m² (the paper's "
        "scenarios only). MSEs are means over the whole run from t = 0, from ground truth "
        "against each robot's slot (docs/model.md section 4).",
        "",
        f"**{met} of {len(rows)} robot rows meet their target{after}.**",
    ]


def _formation_table(outcomes: Sequence[Outcome]) -> list[str]:
    rows = [[f"`{o.plan.name}`", format_length(o.metrics.rms_edge_error),
             format_length(o.metrics.max_edge_error)]
            for o in outcomes]
    return _table(["scenario", "RMS edge-length error (m)", "max edge-length error (m)"], rows)


def _effort_table(outcome: Outcome) -> list[str]:
    """One scenario's effort and smoothness figures, a row per robot (EFFORT_COLUMNS)."""
    head = ["robot", *(label for _, label in EFFORT_COLUMNS)]
    rows = [[f"{_role(i)} ({n})", *(format_value(getattr(m, key)) for key, _ in EFFORT_COLUMNS)]
            for i, n, m in _robots(outcome)]
    return _table(head, rows)


def _effort_section(outcomes: Sequence[Outcome]) -> list[str]:
    """Per scenario the effort table beside the MSE table's rows."""
    lines = [f"From the same bags, over the samples at least {SMOOTH_AFTER:g} s after the start "
             "(the RMS heading error over the whole run): commanded wheel torques "
             "(wheel_torque_cmd) and their step-to-step change, the true yaw rate w against the "
             "slot's w_d, the measured wheel speeds eta (joint_states) against the controller's "
             "own reference eta_d (wheel_torque_cmd velocity), the smallest measured wheel "
             "speed; '-' where the bag lacks what a figure needs.", ""]
    for o in outcomes:
        lines += [f"`{o.plan.name}`:", "", *_effort_table(o), ""]
    return lines


def _metrics_table(outcome: Outcome) -> list[str]:
    head = ["robot", "MSE e_x (m²)", "MSE e_y (m²)", "RMSE (m)", "max abs e (m)",
            "settling (s)"]
    rows = [[f"{_role(i)} ({n})", format_mse(m.mse_x), format_mse(m.mse_y),
             format_length(m.rmse), format_length(m.max_abs_error),
             format_settling(m.settling_time)] for i, n, m in _robots(outcome)]
    out = _table(head, rows)
    out += ["", "Formation: RMS edge-length error "
                f"{format_length(outcome.metrics.rms_edge_error)} m, "
                f"max {format_length(outcome.metrics.max_edge_error)} m."]
    return out


def _provenance(outcome: Outcome, options: Options, version: str) -> list[str]:
    plan = outcome.plan
    rel = plan.params_file.relative_to(package_root()).as_posix()
    n = plan.settings.noise
    noise_on = bool(n.position_stddev or n.heading_stddev or n.wheel_speed_stddev)
    samples = sorted({m.samples for m in outcome.metrics.robots.values()})
    lines = [
        f"- scenario file: `{rel}` (sha256 `{file_sha256(plan.params_file)}`)",
        f"- seed: `noise.seed` = {n.seed} ("
        + ("measurement noise on" if noise_on else "no measurement noise: the seed draws nothing")
        + ")",
        f"- package: ddmr_formation_ros {version} (package.xml)",
        "- graph: lockstep, recorder on, "
        + ("composed (planner, controllers and plants in one process)" if options.composed
           else "one process per node"),
        f"- bag: `bags/{plan.name}` ({plan.settings.scenario.steps} steps of "
        f"{plan.settings.scenario.control_period} s, "
        f"{', '.join(str(s) for s in samples)} samples per robot; {outcome.messages} "
        f"messages, content sha256 `{outcome.bag_sha256}`)",
        "- commands (the same bag and figures alone):",
        "",
        "  ```sh",
        *(f"  {c}" for c in scenario_commands(plan, options)),
        "  ```",
        "",
        "  Parameters that differ from the defaults:",
        "",
    ]
    rows = [[f"`{name}`", f"`{value}`", f"`{default}`", source]
            for name, value, default, source in differing_parameters(plan)]
    lines += ["  " + line for line in _table(["parameter", "value", "default", "set by"], rows)]
    return lines


def _images(name: str, figures: Sequence[str]) -> list[str]:
    return [f"![{name}: {f.removesuffix('.png')}](figures/{name}/{f})" for f in figures]


def _links(name: str, figures: Sequence[str]) -> str:
    return "Other figures: " + ", ".join(f"[{f.removesuffix('.png')}](figures/{name}/{f})"
                                         for f in figures) + "."


def _scenario_section(outcome: Outcome, options: Options, version: str, embed: Sequence[str],
                      level: str = "###") -> list[str]:
    from .plot import FIGURES

    name = outcome.plan.name
    title = f"`{name}`" if level == "###" else f"How `{name}` was obtained"
    lines = [f"{level} {title}", "", *_provenance(outcome, options, version), ""]
    lines += _images(name, embed)
    rest = [f for f in FIGURES if f not in embed]
    if rest:
        lines += ["", _links(name, rest)]
    return [*lines, ""]


def _push_summary(push: Sequence[Outcome]) -> list[str]:
    """One row per push scenario: edge errors, recovery, the cost in tracking time, and how
    many times smaller the virtual structure's maximum edge error is than leader-follower's."""
    sbc = [o for o in push if o.plan.settings.controller_mode == "leader_follower"]
    worst_sbc = sbc[0].metrics.max_edge_error if sbc else None
    rows = []
    for o in push:
        s = o.plan.settings
        fig = o.push or PushFigures(None, None)
        lag = (s.scenario.duration - fig.structure_time
               if fig.structure_time is not None else None)
        times = ("-" if worst_sbc is None or not o.metrics.max_edge_error
                 else f"{worst_sbc / o.metrics.max_edge_error:.2f}")
        rows.append([f"`{o.plan.name}`", f"`{s.controller_mode}`", f"{s.feedback_gain:g}",
                     format_length(o.metrics.max_edge_error),
                     format_length(o.metrics.rms_edge_error), format_settling(fig.recovery_time),
                     "-" if lag is None else f"{lag:.2f}", times])
    lines = _table(["scenario", "controller.mode", "K_F (1/m)", "max edge error (m)",
                    "RMS edge error (m)", "recovery (s)", "time lost (s)",
                    "leader-follower max / this max"], rows)
    lines += ["", "Recovery: from the push's start until the largest edge-length error stays "
              "under 1 cm for good. Time lost: the scenario's duration minus the structure's "
              "time s at the end (/formation/progress), what waiting for the pushed robot cost "
              "the trajectory. The last column is the claim to check: the virtual structure "
              "with formation feedback keeps the maximum edge-length error at least 3 times "
              "smaller than leader-follower control."]
    return lines


def _push_section(push: Sequence[Outcome], options: Options, version: str) -> list[str]:
    lines = ["## Push: one robot pushed off the circle", "", *_push_summary(push), "",
             "Edge-length errors (ground truth, every sample; an edge's desired length is the "
             "distance between its two slots):", ""]
    rows = []
    for o in push:
        s = o.plan.settings
        pushed = s.push_robot or "-"
        for e in o.metrics.edges:
            rows.append([f"`{o.plan.name}`", f"`{s.controller_mode}`", pushed, f"{e.a}–{e.b}",
                         format_length(e.rms_error), format_length(e.max_error)])
        rows.append([f"`{o.plan.name}`", f"`{s.controller_mode}`", pushed, "**formation**",
                     format_length(o.metrics.rms_edge_error),
                     format_length(o.metrics.max_edge_error)])
    lines += _table(["scenario", "controller.mode", "pushed", "edge", "RMS error (m)",
                     "max error (m)"], rows)
    lines.append("")
    for o in push:
        lines += [f"### `{o.plan.name}`", "", *_metrics_table(o), ""]
        lines += _scenario_section(o, options, version, ("formation.png",), "####")
    return lines


def _metrics_section(title: str, outcomes: Sequence[Outcome], options: Options,
                     version: str) -> list[str]:
    lines = [f"## {title}", ""]
    for o in outcomes:
        lines += [f"### `{o.plan.name}`", "", *_metrics_table(o), ""]
        lines += _scenario_section(o, options, version, ("paths.png", "formation.png"), "####")
    return lines


def render_report(outcomes: Sequence[Outcome], options: Options, version: str) -> str:
    """REPORT.md for these runs (a pure function of the inputs: no time, host or path)."""
    from .plot import FIGURES

    main = [o for o in outcomes if o.plan.name in MAIN_SCENARIOS]
    push = [o for o in outcomes if o.plan.name in PUSH_SCENARIOS]
    n_robot = [o for o in outcomes if o.plan.name in N_ROBOT_SCENARIOS]
    other = [o for o in outcomes if o.plan.name in OTHER_SCENARIOS]
    mode = "composed" if options.composed else "one process per node"
    lines = [
        "# Reproduction of the paper's MSE table",
        "",
        f"Written by `ddmr-formation reproduce` (ddmr_formation_ros {version}). Every scenario "
        f"ran through the ROS 2 graph in lockstep ({mode}) with the recorder on; the figures "
        "below come from the recorded bags (`ddmr-formation metrics`), the plots from "
        "`ddmr-formation plot`. Paths are relative to this file; `<out>` is its directory.",
        "",
        "```sh",
        command_line(options),
        "```",
        "",
        "## MSE per robot and scenario",
        "",
    ]
    lines += _mse_table(main + push + n_robot + other) if outcomes else ["(no scenario run)"]
    lines += ["", *_targets_summary(main), "", "## Against the paper's figures", ""]
    lines += _comparison(main)
    if settled_fields():
        from .core import metrics as core_metrics

        after = getattr(core_metrics, "SETTLED_AFTER", None)
        window = (f"over the samples at least {after} s after the start" if after is not None
                  else "after the start transient")
        lines += ["", f"The settled columns are the MSEs {window} (RobotMetrics.mse_x_settled, "
                      "mse_y_settled; '-' when the run is shorter); the targets apply to the "
                      "whole-run MSEs, as in the paper."]
    lines += ["", "MSEs below 1e-24 m² and lengths below 1e-12 m are the rounding of doubles, "
                  "not error: shown as `<1e-24` and `<1e-12`. A settling time is when |e| "
                  "stays within 2 % of its peak, or of its steady level under noise "
                  "(docs/model.md section 4)."]
    if any(o.seeds is not None for o in outcomes):
        lines += ["", *_seeds_section(main, options)]
    if outcomes:
        lines += ["", "## Effort and smoothness per robot and scenario", ""]
        lines += _effort_section(main + push + n_robot + other)[:-1]
    lines += ["", "## Formation shape", ""]
    lines += _formation_table(outcomes)
    lines += ["", "## The paper's scenarios", ""]
    for o in main:
        lines += _scenario_section(o, options, version, FIGURES)
    if push:
        lines += _push_section(push, options, version)
    if n_robot:
        lines += _metrics_section("More robots", n_robot, options, version)
    if other:
        lines += _metrics_section("Morph and lemniscate", other, options, version)
    while lines and lines[-1] == "":
        lines.pop()
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ run


def _say(enabled: bool, text: str) -> None:
    if enabled:
        print(f"reproduce: {text}", file=sys.stderr, flush=True)


def _failed_logs(out: Path) -> Path:
    return out.parent / f"{out.name}.failed-logs"


def _fail(name: str, why: str, code: int, logs: Path, out: Path, shown: Path) -> int:
    """Keep the node logs in OUT.failed-logs, say what failed (one line), return ``code``."""
    kept = _failed_logs(out)
    _rmtree(kept)
    with contextlib.suppress(OSError):
        os.replace(logs, kept)
    print(f"reproduce: {name} did not complete ({why}); nothing written to {shown}; node logs "
          f"in {kept}", file=sys.stderr, flush=True)
    return code


def reproduce(
    options: Options,
    run_launch: Callable[..., Any] | None = None,
) -> int:
    """Run the scenarios, draw the figures, write REPORT.md; return the exit status.

    0 when done; else nothing is written to ``options.out`` and the status is the launcher's
    (1 a node failed, 130 interrupted), or 1 when a scenario's recording was still incomplete
    (the recorder lost messages) after :data:`ATTEMPTS` runs.

    Args:
        options: what to run and where.
        run_launch: the launch function (tests may pass another); default
            :func:`ddmr_formation_ros.launcher.launch.launch`.

    Raises:
        ReproduceError: bad --scenarios or --out (before anything runs).
        ParameterError: a scenario file or --duration is invalid (before anything runs).
    """
    from .analysis import metrics_from_run, push_figures
    from .bag.reader import read_run
    from .plot import FIGURES, plot_run

    if run_launch is None:
        from .launcher.launch import launch as run_launch

    out = Path(os.path.abspath(options.out))
    if options.seeds is not None and options.seeds < 1:
        raise ReproduceError(f"--seeds {options.seeds}: must be at least 1")
    names = select_scenarios(options.scenarios)
    plans = [plan_scenario(name, options.duration) for name in names]
    check_out(out)
    version = package_version()
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = out.parent / f".{out.name}.reproduce-{os.getpid()}"
    work = out.parent / f".{out.name}.reproduce-work-{os.getpid()}"
    logs = work / "logs"
    _rmtree(staging)
    _rmtree(work)
    staging.mkdir()
    work.mkdir()
    show = options.show_progress
    done = False
    try:
        (staging / MARKER).write_text(MARKER_TEXT, encoding="utf-8")
        outcomes = []
        for k, plan in enumerate(plans, 1):
            label = f"[{k}/{len(plans)}] {plan.name}"
            bag = staging / "bags" / plan.name
            bag.parent.mkdir(parents=True, exist_ok=True)
            failure = ""
            for attempt in range(1, ATTEMPTS + 1):
                recorded = work / "recorded" / plan.name
                _rmtree(recorded)
                _rmtree(bag)
                _rmtree(logs / plan.name)
                recorded.parent.mkdir(parents=True, exist_ok=True)
                again = f", attempt {attempt}/{ATTEMPTS}" if attempt > 1 else ""
                _say(show, f"{label}: running the graph "
                           f"({'composed' if options.composed else 'one process per node'}, "
                           f"{plan.settings.scenario.duration} s of sim time{again})")
                result = run_launch(plan.settings, plan.params_file, dict(plan.overrides),
                                    recorded, show_progress=show, log_dir=logs / plan.name,
                                    composed=options.composed)
                if result.code != 0:
                    why = f": {result.reason}" if getattr(result, "reason", "") else ""
                    return _fail(plan.name, f"exit {result.code}{why}", int(result.code),
                                 logs, out, options.out)
                _say(show, f"{label}: bag in canonical order")
                counts, digest = canonical_bag(
                    recorded, bag, custom_data(plan.settings, command_line(options)))
                _rmtree(recorded)
                failure = missing_messages(counts, plan.settings)
                if not failure:
                    break
                _say(True, f"{label}: the recorder lost messages: {failure}"
                           + ("; running it again" if attempt < ATTEMPTS else ""))
            if failure:
                return _fail(plan.name, f"incomplete recording after {ATTEMPTS} attempts: "
                             f"{failure}", EXIT_FAILED, logs, out, options.out)
            messages = sum(counts.values())
            _say(show, f"{label}: metrics and figures")
            run = read_run(bag)
            metrics = metrics_from_run(run)
            push = None
            if plan.name in PUSH_SCENARIOS:
                push = push_figures(run, plan.settings.push.start)
            figures = staging / "figures" / plan.name
            for path in plot_run(run, figures):
                normalize_png(path)
            missing = [f for f in FIGURES if not (figures / f).is_file()]
            if missing:
                raise ReproduceError(f"{plan.name}: plot wrote no {', '.join(missing)}")
            seeds = None
            if seeded(plan, options):
                _say(show, f"{label}: {options.seeds} noise seeds on the offline core")
                seeds = run_seeds(plan, options, work / "seeds" / plan.name,
                                  staging / "seeds" / plan.name)
            outcomes.append(Outcome(plan, metrics, messages, digest, push, seeds))
        report = render_report(outcomes, options, version)
        with open(staging / "REPORT.md", "w", encoding="utf-8", newline="\n") as f:
            f.write(report)
        _publish(staging, out)
        done = True
    finally:
        if not done:
            _rmtree(staging)
        _rmtree(work)
    _say(show, f"wrote {options.out}/REPORT.md")
    return 0
