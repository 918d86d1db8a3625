"""The scenarios beyond the paper's four: five_wedge, ten_polygon, morph, lemniscate.

Each file loads through the one settings loader with the shape, size and trajectory its header
describes; its slots, sampled over the whole run, stay apart (robots of half-axle 0.1 m) and
keep moving forward (every slot's speed > 0, so a slot's heading is always defined); a 1 s
``simulate`` of each (all started at once in a module fixture) writes every robot's topics
with finite, small tracking and edge-length errors. ``bench --robots`` builds its n-robot
teams with :func:`~ddmr_formation_ros.jobs.bench.scaling_overrides`, checked here too.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ddmr_formation_ros import protocol
from ddmr_formation_ros.bag.reader import open_bag
from ddmr_formation_ros.core.trajectory import Lemniscate, Lissajous
from ddmr_formation_ros.jobs.bench import scaling_overrides
from ddmr_formation_ros.settings import Settings, load_settings

CLI = str(Path(sys.executable).with_name("ddmr-formation"))
NEW_SCENARIOS = ("five_wedge", "ten_polygon", "morph", "lemniscate")
ROBOT_COUNTS = {"five_wedge": 5, "ten_polygon": 10, "morph": 3, "lemniscate": 3}
DURATION = 1.0
MIN_SEPARATION = 0.4  # m: two robots of half-axle 0.1 m with room between them
SAMPLE_EVERY = 0.25  # s of structure time between sampled slots


def _slot_samples(settings: Settings) -> list[list[tuple[float, float, float]]]:
    """(x, y, speed) of every slot at every SAMPLE_EVERY s over the whole scenario."""
    vs = settings.virtual_structure()
    steps = int(settings.scenario.duration / SAMPLE_EVERY)
    out = []
    for k in range(steps + 1):
        _, refs = vs._slots(k * SAMPLE_EVERY, 1.0)
        out.append([(r.x, r.y, math.hypot(r.vx, r.vy)) for r in refs])
    return out


def _min_separation(samples: list[list[tuple[float, float, float]]]) -> float:
    return min(
        math.hypot(a[0] - b[0], a[1] - b[1])
        for slots in samples
        for i, a in enumerate(slots)
        for b in slots[i + 1:]
    )


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_scenario_loads_with_its_team(name: str) -> None:
    settings, path = load_settings(name)
    assert path.name == f"{name}.yaml"
    assert settings.scenario.name == name
    assert len(settings.robots) == ROBOT_COUNTS[name]
    assert settings.robots == tuple(f"robot{i}" for i in range(1, ROBOT_COUNTS[name] + 1))
    assert settings.scenario.control_period == 0.01
    assert settings.feedback_gain == 0.0
    assert settings.friction.coulomb == 0.0 and settings.friction.viscous == 0.0


def test_five_wedge_is_a_wedge_on_the_figure_eight() -> None:
    settings, _ = load_settings("five_wedge")
    assert isinstance(settings.trajectory, Lissajous)
    assert settings.trajectory.amplitude_x == 5.0 and settings.trajectory.amplitude_y == 10.0
    assert settings.formation.offsets == (
        (0.0, 0.0), (-0.5, 0.5), (-0.5, -0.5), (-1.0, 1.0), (-1.0, -1.0)
    )


def test_ten_polygon_is_a_decagon_on_a_larger_circle() -> None:
    settings, _ = load_settings("ten_polygon")
    assert isinstance(settings.trajectory, Lissajous)
    assert settings.trajectory.amplitude_x == settings.trajectory.amplitude_y == 8.0
    radii = [math.hypot(ox, oy) for ox, oy in settings.formation.offsets]
    assert radii == pytest.approx([1.0] * 10)
    assert settings.formation.offsets[0] == (1.0, 0.0)


def test_ten_polygon_slots_stay_apart_at_every_sampled_time() -> None:
    settings, _ = load_settings("ten_polygon")
    separation = _min_separation(_slot_samples(settings))
    assert separation >= MIN_SEPARATION
    assert separation == pytest.approx(2.0 * math.sin(math.pi / 10), abs=1e-9)  # neighbours


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_slots_stay_apart_and_move_forward(name: str) -> None:
    settings, _ = load_settings(name)
    samples = _slot_samples(settings)
    assert _min_separation(samples) >= MIN_SEPARATION
    slowest = min(speed for slots in samples for _, _, speed in slots)
    assert slowest > 0.05, f"{name}: a slot slows to {slowest:.3f} m/s"


def test_morph_turns_the_triangle_into_a_wider_column() -> None:
    settings, _ = load_settings("morph")
    formation = settings.formation
    assert formation.target is not None
    before = {(i, j): d for i, j, d in formation.desired_distances(0.0)}
    after = {(i, j): d for i, j, d in formation.desired_distances(settings.scenario.duration)}
    assert before == pytest.approx({(0, 1): math.sqrt(0.5), (0, 2): math.sqrt(0.5), (1, 2): 1.0})
    assert after == pytest.approx({(0, 1): 0.7, (0, 2): 1.4, (1, 2): 0.7})
    middle = {(i, j): d for i, j, d in formation.desired_distances(75.0)}
    assert middle != pytest.approx(before) and middle != pytest.approx(after)
    assert formation.morph_start + formation.morph_duration < settings.scenario.duration


def test_lemniscate_scenario_uses_the_lemniscate() -> None:
    settings, _ = load_settings("lemniscate")
    assert isinstance(settings.trajectory, Lemniscate)
    assert settings.trajectory.amplitude == 4.0
    assert settings.scenario.duration == pytest.approx(2 * math.pi * 20.0, abs=0.05)


def test_scaling_overrides_give_teams_that_fit() -> None:
    for n in (3, 5, 10):
        overrides = scaling_overrides(n, 2.0)
        settings, _ = load_settings("circle", None, overrides)
        assert len(settings.robots) == n
        assert settings.scenario.duration == 2.0
        samples = _slot_samples(settings)
        assert _min_separation(samples) >= 0.5
        assert min(speed for slots in samples for _, _, speed in slots) > 0.05


# -------------------------------------------------------------------- 1 s simulate of each
class Run:
    """One finished ``simulate`` and the ``metrics --json`` of its bag."""

    def __init__(self, bag: Path, proc: subprocess.Popen) -> None:
        self.bag = bag
        self.stdout, self.stderr = proc.communicate(timeout=120)
        self.returncode = proc.returncode
        self.metrics: dict = {}
        if self.returncode == 0:
            done = subprocess.run([CLI, "metrics", str(bag), "--json"], capture_output=True,
                                  text=True, env=_env(), timeout=60, check=False)
            assert done.returncode == 0, done.stderr
            self.metrics = json.loads(done.stdout)


def _env() -> dict[str, str]:
    return dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Run]:
    """A 1 s ``simulate`` of every new scenario, started together."""
    root = tmp_path_factory.mktemp("more_scenarios")
    procs = {
        name: subprocess.Popen(
            [CLI, "simulate", "--scenario", name, "--duration", str(DURATION), "--quiet",
             "--out", str(root / name)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        )
        for name in NEW_SCENARIOS
    }
    return {name: Run(root / name, proc) for name, proc in procs.items()}


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_one_second_simulate_tracks_every_robot(runs: dict[str, Run], name: str) -> None:
    run = runs[name]
    assert run.returncode == 0, run.stderr
    robots = [f"robot{i}" for i in range(1, ROBOT_COUNTS[name] + 1)]
    with open_bag(run.bag) as bag:
        assert set(bag.topics) == {topic for topic, _ in protocol.all_topics(robots)}
        steps = round(DURATION / 0.01) + 1
        for robot in robots:
            assert bag.message_counts[f"/{robot}/ground_truth"] == steps
    m = run.metrics
    assert sorted(m["robots"]) == sorted(robots)
    for robot, r in m["robots"].items():
        for key in ("mse_x", "mse_y", "max_abs_error"):
            assert r[key] is not None and math.isfinite(r[key]), f"{robot} {key}: {r[key]}"
        # 1 s is mostly the start transient (robots start at rest on moving slots): bounds
        # an order of magnitude above what the default gains give, so gain tuning keeps them.
        assert r["mse_x"] < 1e-5 and r["mse_y"] < 1e-5, f"{name} {robot}: {r}"
        assert r["max_abs_error"] < 0.01, f"{name} {robot}: {r}"
        assert r["samples"] == round(DURATION / 0.01) + 1
    formation = m["formation"]
    assert len(formation["edges"]) == len(robots) * (len(robots) - 1) // 2
    assert formation["max_edge_error"] is not None and formation["max_edge_error"] < 0.005
