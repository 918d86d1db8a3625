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
sweep machinery of :mod:`ddmr_formation_ros.jobs.sweep` in this process, not N graph runs), and the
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
import hashlib
import os
import shutil
import struct
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..exit_codes import EXIT_FAILED
from ..provenance import custom_data, package_version
from ..scenarios import (
    MAIN_SCENARIOS,
    OPTIONAL_SCENARIOS,
    PUSH_SCENARIOS,
)
from ..settings import Settings, config_dir, load_settings

if TYPE_CHECKING:
    from .sweep import SweepPlan


from .reproduce_report import (
    Options,
    Outcome,
    Plan,
    command_line,
    is_disturbed,
    render_report,
)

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


MARKER = ".ddmr-reproduce"
"""File that marks a directory as reproduce output (so a later run may replace it)."""
MARKER_TEXT = "ddmr-formation reproduce output: the next reproduce run into it replaces it.\n"
OUTPUT_ENTRIES = frozenset({MARKER, "REPORT.md", "bags", "figures", "seeds"})
"""Everything reproduce writes at the top of the output directory."""
ATTEMPTS = 3
"""Runs of a scenario before an incomplete recording (the recorder lost messages) is a
failure: a complete lockstep recording is always the same, so running again is safe (it
then exits with EXIT_FAILED, as for a failed node)."""
SEED_FILES = ("runs.csv", "summary.json", "summary.md", "boxplot.png")
"""What reproduce keeps of a scenario's seed sweep, in OUT/seeds/<scenario>/."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_DROPPED_CHUNKS = frozenset({b"tEXt", b"zTXt", b"iTXt", b"tIME"})
"""Ancillary PNG chunks that carry text or time rather than pixels: removed."""


class ReproduceError(ValueError):
    """Bad input to ``reproduce`` (unknown scenario, unusable --out): one line, exit 2."""


# ------------------------------------------------------------------------------ scenarios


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
    from ..bag.player import offered_qos_profiles
    from ..bag.reader import open_bag
    from ..bag.writer import BagWriter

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
    from .. import protocol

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
    from ..analysis import metrics_from_run, push_figures
    from ..bag.reader import read_run
    from .plot import FIGURES, plot_run

    if run_launch is None:
        from ..launcher.launch import launch as run_launch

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
