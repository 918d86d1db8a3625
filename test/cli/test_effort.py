"""The effort and smoothness figures, from bags written by ``simulate`` and read back.

A 2 s ``circle_disturbed`` bag gives, through read_run and the metrics, exactly the figures that
:func:`effort_figures` computes from the core's own step data (torques, eta_d, yaw rates, the
measured wheel speeds); ``metrics --json`` has every field, the table an effort block, ``--compare``
a row per figure; a copy of the bag whose commands carry no velocity (an older controller) gives
NaN / null where eta_d is needed and nothing else changes, and one without wheel_torque_cmd gives
None; ``plot`` draws the wheel speeds against eta_d, or the slot ideal without it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from support import run_ok

from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.analysis import metrics_from_bag
from ddmr_formation_ros.bag.reader import open_bag, read_run
from ddmr_formation_ros.bag.writer import BagWriter
from ddmr_formation_ros.core.metrics import EFFORT_FIELDS, effort_figures
from ddmr_formation_ros.settings import load_settings

SCENARIO = "circle_disturbed"
DURATION = 2.0
ROBOTS = ("robot1", "robot2", "robot3")
SPEED_REF_FIELDS = ("wheel_speed_error_rms",)
"""The figures that need the controller's eta_d."""


def copy_bag(src: Path, dst: Path, keep_velocity: bool = True, skip: str | None = None) -> None:
    """Rewrite bag ``src`` at ``dst`` (same topics, log times, payloads), dropping topics that
    end with ``skip`` and, without ``keep_velocity``, the wheel-speed reference of every
    wheel_torque_cmd (as an older controller wrote them)."""
    with open_bag(src) as bag, BagWriter(dst) as out:
        handles = {t: out.add_topic(t, m) for t, m in bag.topics.items()
                   if skip is None or not t.endswith(skip)}
        for topic, _, log_time, raw in bag.raw_messages(handles):
            if not keep_velocity and topic.endswith("/" + protocol.TORQUE_CMD):
                stamp, tau = messages.decode_torque_command(raw)
                raw = messages.encode_torque_command(stamp, *tau)
            out.write(handles[topic], log_time, raw)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("effort")
    out = {"new": root / "new", "old": root / "old", "bare": root / "bare"}
    run_ok("simulate", "--scenario", SCENARIO, "--duration", str(DURATION), "--out",
       str(out["new"]), "--quiet")
    copy_bag(out["new"], out["old"], keep_velocity=False)
    copy_bag(out["new"], out["bare"], skip="/" + protocol.TORQUE_CMD)
    return out


def core_figures() -> dict[str, dict[str, float]]:
    """Per robot the effort figures of the core's own steps (no bag): the stepper's torques
    and eta_d, true and slot yaw rates, measured wheel speeds, at t_k = k D."""
    settings, _ = load_settings(SCENARIO, None, {"scenario.duration": DURATION})
    clock = protocol.StepClock.from_periods(settings.scenario.control_period,
                                            settings.scenario.marker_period)
    rows: dict[str, list[list[float]]] = {r: [] for r in settings.robots}
    t = []
    for step in settings.stepper(link=messages.WireLink()):
        t.append(clock.stamp(step.k) * 1e-9)
        for name, sample, ref, cmd in zip(settings.robots, step.robots, step.references,
                                          step.commands, strict=True):
            rows[name].append([cmd.tau_r, cmd.tau_l, sample.ground_truth.omega, ref.omega,
                               sample.wheels.speed_r, sample.wheels.speed_l, cmd.eta_d_r,
                               cmd.eta_d_l])
    out = {}
    for name, values in rows.items():
        a = np.array(values)
        out[name] = effort_figures(np.array(t), torque=a[:, 0:2], yaw_rate=a[:, 2],
                                   yaw_rate_d=a[:, 3], wheel_speed=a[:, 4:6],
                                   speed_ref=a[:, 6:8])
    return out


def test_bag_figures_equal_the_cores(bags: dict[str, Path]) -> None:
    want = core_figures()
    got = metrics_from_bag(bags["new"])
    assert set(got.robots) == set(want) == set(ROBOTS)
    for name, figures in want.items():
        for key in EFFORT_FIELDS:
            assert math.isfinite(figures[key]), (name, key)
            assert getattr(got.robots[name], key) == figures[key], (name, key)


def test_json_table_and_compare_carry_the_figures(bags: dict[str, Path]) -> None:
    doc = json.loads(run_ok("metrics", str(bags["new"]), "--json"))
    for name in ROBOTS:
        m = doc["robots"][name]
        for key in EFFORT_FIELDS:
            assert isinstance(m[key], float), (name, key, m[key])
    table = run_ok("metrics", str(bags["new"]))
    assert "\neffort (after 1 s)\n" in table
    assert "torque RMS (N m)" in table and "RMS eta-eta_d (rad/s)" in table
    both = json.loads(run_ok("metrics", str(bags["old"]), "--compare", str(bags["new"]), "--json"))
    ratio = both["ratio"]["robots"]["robot2"]
    assert ratio["torque_rms"] == pytest.approx(1.0, rel=1e-12)  # the same torques
    assert ratio["wheel_speed_error_rms"] is None  # no eta_d in A
    text = run_ok("metrics", str(bags["old"]), "--compare", str(bags["new"]))
    row = next(x for x in text.splitlines() if x.startswith("robot2     eta-eta_d (rad/s)"))
    want = doc["robots"]["robot2"]["wheel_speed_error_rms"]
    assert row.split()[-3:] == ["-", f"{want:.4e}", "-"], row
    for label in ("torque RMS (N m)", "d torque RMS (N m)", "torque flips", "std w-w_d (rad/s)",
                  "max w-w_d (rad/s)", "min eta (rad/s)"):
        assert f"robot3     {label}" in text, label


def test_bag_without_eta_d_gives_nan_and_no_crash(bags: dict[str, Path]) -> None:
    new, old = read_run(bags["new"]), read_run(bags["old"])
    for name in ROBOTS:
        assert old.robots[name].speed_ref is not None
        assert np.isnan(old.robots[name].speed_ref).all()
        assert old.robots[name].torque.tobytes() == new.robots[name].torque.tobytes()
    doc = json.loads(run_ok("metrics", str(bags["old"]), "--json"))
    full = json.loads(run_ok("metrics", str(bags["new"]), "--json"))
    for name in ROBOTS:
        for key in EFFORT_FIELDS:
            want = None if key in SPEED_REF_FIELDS else full["robots"][name][key]
            assert doc["robots"][name][key] == want, (name, key)
    bare = read_run(bags["bare"])
    doc = json.loads(run_ok("metrics", str(bags["bare"]), "--json"))
    for name in ROBOTS:
        r = bare.robots[name]
        assert r.torque is None and r.speed_ref is None and r.wheel_speed is not None
        m = doc["robots"][name]
        assert m["torque_rms"] is None and m["wheel_speed_error_rms"] is None
        assert m["yaw_rate_error_std"] == full["robots"][name]["yaw_rate_error_std"]
    lines = run_ok("metrics", str(bags["bare"])).split("\neffort (after 1 s)\n", 1)[1].splitlines()
    cells = next(x for x in lines if x.startswith("robot1 ")).split()
    assert cells[1:3] == ["-", "-"] and cells[5] == "-", cells  # torques and eta_d: '-'


def test_plot_draws_wheel_speeds_against_eta_d(bags: dict[str, Path], tmp_path: Path) -> None:
    from ddmr_formation_ros.jobs.plot import figure_wheel_speeds, load_plot_data, split_run

    for kind, reference in (("new", "η_d"), ("old", "slot ideal")):
        data = load_plot_data(bags[kind])
        assert all(r.has_speed_ref == (kind == "new") for r in data.robots)
        fig = figure_wheel_speeds(data, split_run(data))
        left = fig.axes[0]
        labels = [line.get_label() for line in left.get_lines()]
        assert f"right {reference}" in labels and f"left {reference}" in labels, labels
        dashed = next(line for line in left.get_lines() if line.get_label() == "right η_d") \
            if kind == "new" else None
        if dashed is not None:  # the drawn reference is the bag's eta_d
            np.testing.assert_array_equal(dashed.get_ydata(), data.robots[0].speed_ref[:, 0])
        out = tmp_path / kind
        printed = run_ok("plot", str(bags[kind]), "-o", str(out), "--quiet").split()
        assert str(out / "wheel_speeds.png") in printed and str(out / "torques.png") in printed
        assert (out / "torques.png").stat().st_size > 20_000

