"""REPORT.md of ``ddmr-formation reproduce``: what a reproduction is made of and how it reads.

The data (:class:`Options`, :class:`Plan`, :class:`Outcome`), the paper's figures and the targets
they are held to, and the report itself: the MSE tables beside the paper's, the effort and
formation tables, the commands that reproduce each figure and the provenance of every number
(scenario file and its sha256, the parameters that differ from the defaults, seed, version).
:mod:`.reproduce` runs the scenarios and calls :func:`render_report`; nothing here runs
anything.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..analysis import PushFigures
from ..core.metrics import (
    EFFORT_COLUMNS,
    SMOOTH_AFTER,
    Metrics,
    RobotMetrics,
    format_length,
    format_mse,
    format_settling,
    format_value,
)
from ..scenarios import (
    MAIN_SCENARIOS,
    N_ROBOT_SCENARIOS,
    OTHER_SCENARIOS,
    PUSH_SCENARIOS,
)
from ..settings import SPECS, Settings, check_type, config_dir

if TYPE_CHECKING:
    pass


from ..scenarios import paper_name

PAPER_BEST_UNDISTURBED = (4.5152e-10, 3.3945e-10)
"""The paper's best undisturbed (MSE e_x, MSE e_y) (m^2)."""
PAPER_WORST = (1.0e-5, 1.1e-5)
"""The paper's worst (MSE e_x, MSE e_y) (m^2): figure-eight with disturbance, R_F2."""
PAPER_WORST_ROW = ("eight_disturbed", "robot3")
TARGET_UNDISTURBED = 4.5e-10
"""Target for both MSE e_x and MSE e_y of every robot in an undisturbed scenario (m^2)."""
TARGET_DISTURBED = 1e-6
"""Target for both MSEs of every robot in a disturbed scenario (m^2)."""
OUT_LABEL = "<out>"
"""How the report names the output directory (never by its path)."""
SETTLED_FIELDS = ("mse_x_settled", "mse_y_settled")
"""Optional RobotMetrics attributes: the MSEs after settling, shown when present."""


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


# ------------------------------------------------------------------------------ plans
def package_root() -> Path:
    """The folder holding package.xml and config/ (source tree or installed share/)."""
    return config_dir().parent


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


def _position_name(index: int) -> str:
    """The paper's name of a formation position (R_L, R_F1, ...); '-' for none (-1)."""
    return paper_name(index) if index >= 0 else "-"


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
    from ..settings import read_parameter_file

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
            row = [f"`{o.plan.name}`", f"{_position_name(index)} ({name})", format_mse(m.mse_x),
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
        ours = [f"`{o.plan.name}` {_position_name(i)} ({n})", format_mse(m.mse_x),
                format_mse(m.mse_y)]
    else:
        ours = ["not run", "-", "-"]
    rows.append(["best, undisturbed", f"{PAPER_BEST_UNDISTURBED[0]:.4e}",
                 f"{PAPER_BEST_UNDISTURBED[1]:.4e}", *ours])
    scenario, robot = PAPER_WORST_ROW
    worst = by_name.get(scenario)
    if worst is not None and robot in worst.metrics.robots:
        m = worst.metrics.robots[robot]
        index = list(worst.plan.settings.robots).index(robot)
        ours = [f"`{scenario}` {_position_name(index)} ({robot})", format_mse(m.mse_x),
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
            rows.append([f"`{o.plan.name}`, seeds 1..{n}", f"{_position_name(index)} ({name})",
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
    rows = [[f"{_position_name(i)} ({n})",
             *(format_value(getattr(m, key)) for key, _ in EFFORT_COLUMNS)]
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
    rows = [[f"{_position_name(i)} ({n})", format_mse(m.mse_x), format_mse(m.mse_y),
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
        from ..core import metrics as core_metrics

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
