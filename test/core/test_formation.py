"""The virtual structure: slot kinematics, shapes, morphing and formation feedback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.formation import Formation, VirtualStructure, shape_offsets
from ddmr_formation_ros.core.trajectory import make_trajectory, sample
from ddmr_formation_ros.core.types import SlotReference

ROBOTS = ("robot1", "robot2", "robot3")
TRIANGLE = ((0.0, 0.0), (-0.5, 0.5), (-0.5, -0.5))
CIRCLE = make_trajectory("circle", (4.0, 4.0), (30.0, 30.0))
EIGHT = make_trajectory("figure_eight", (5.0, 10.0), (10.0, 20.0))
LEMNISCATE = make_trajectory("lemniscate", (3.0, 0.0), (8.0, 0.0))


def refs_at(vs: VirtualStructure, s: float) -> list[SlotReference]:
    """The slots at structure time s (feedback off: s is set, step() reports it)."""
    vs.s = s
    return vs.step([(0.0, 0.0)] * len(vs.formation.robots))[1]


def make_vs(traj=EIGHT, offsets=TRIANGLE, **kw) -> VirtualStructure:
    robots = tuple(f"robot{i + 1}" for i in range(len(offsets)))
    return VirtualStructure(traj, Formation(robots, tuple(offsets), **kw), 0.01)


def unwrap_diff(a: float, b: float) -> float:
    return (a - b + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("traj", [CIRCLE, EIGHT, LEMNISCATE], ids=["circle", "eight", "lemn"])
@pytest.mark.parametrize("s", [0.0, 7.3, 31.4, 90.0])
def test_slot_rates_match_finite_differences(traj, s: float) -> None:
    vs = make_vs(traj)
    h = 1e-4
    rm, r0, rp = refs_at(vs, s - h), refs_at(vs, s), refs_at(vs, s + h)
    for a, b, c in zip(rm, r0, rp, strict=True):
        assert b.vx == pytest.approx((c.x - a.x) / (2 * h), abs=1e-7)
        assert b.vy == pytest.approx((c.y - a.y) / (2 * h), abs=1e-7)
        assert b.ax == pytest.approx((c.vx - a.vx) / (2 * h), abs=1e-7)
        assert b.ay == pytest.approx((c.vy - a.vy) / (2 * h), abs=1e-7)
        assert b.ax == pytest.approx((c.x - 2 * b.x + a.x) / h**2, abs=1e-4)
        assert b.theta == pytest.approx(math.atan2(b.vy, b.vx), abs=1e-14)
        assert b.omega == pytest.approx(unwrap_diff(c.theta, a.theta) / (2 * h), abs=1e-7)
        assert b.alpha == pytest.approx((c.omega - a.omega) / (2 * h), abs=1e-6)
        assert b.omega == pytest.approx(
            (b.vx * b.ay - b.vy * b.ax) / (b.vx**2 + b.vy**2), rel=1e-10, abs=1e-12
        )


@pytest.mark.parametrize("traj", [CIRCLE, EIGHT], ids=["circle", "eight"])
def test_structure_is_rigid_and_leader_on_trajectory(traj) -> None:
    vs = make_vs(traj)
    want = {(i, j): math.dist(TRIANGLE[i], TRIANGLE[j]) for i in range(3) for j in range(i + 1, 3)}
    for s in np.linspace(0.0, 130.0, 27):
        refs = refs_at(vs, float(s))
        for (i, j), dist in want.items():
            got = math.hypot(refs[i].x - refs[j].x, refs[i].y - refs[j].y)
            assert got == pytest.approx(dist, abs=1e-12)
        (cx, cy), (vx, vy) = sample(traj, float(s), 1)
        assert (refs[0].x, refs[0].y) == pytest.approx((cx, cy), abs=1e-14)
        assert (refs[0].vx, refs[0].vy) == pytest.approx((vx, vy), abs=1e-14)
        # follower 2 sits behind-left in the structure frame: heading psi = atan2(c')
        psi = math.atan2(vy, vx)
        dx, dy = refs[1].x - cx, refs[1].y - cy
        fwd = dx * math.cos(psi) + dy * math.sin(psi)
        left = -dx * math.sin(psi) + dy * math.cos(psi)
        assert (fwd, left) == pytest.approx((-0.5, 0.5), abs=1e-12)


def test_initial_heading_and_slots() -> None:
    vs = make_vs(CIRCLE)
    # circle c = (4 sin(t/30), 4 cos(t/30)): at t = 0 it moves along +x
    assert vs.initial_heading() == pytest.approx(0.0, abs=1e-15)
    slots = vs.initial_slots()
    np.testing.assert_allclose([(s.x, s.y) for s in slots], [(0, 4), (-0.5, 4.5), (-0.5, 3.5)],
                               atol=1e-15)
    assert vs.s == 0.0


def test_step_advances_s_exactly_without_feedback() -> None:
    vs = make_vs(CIRCLE)
    for k in range(5):
        state, refs = vs.step([(0.0, 0.0)] * 3)
        assert state.s == pytest.approx(k * 0.01, abs=1e-15)
        assert state.rate == 1.0
        assert len(refs) == 3
    assert vs.s == 5 * 0.01
    with pytest.raises(ValueError):
        vs.step([(0.0, 0.0)] * 2)


@pytest.mark.parametrize("shape", ["triangle", "line", "wedge", "diamond", "polygon"])
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_shape_offsets_small_n(shape: str, n: int) -> None:
    _check_shape(shape, n)


@pytest.mark.parametrize("shape", ["triangle", "line", "wedge", "polygon"])
@pytest.mark.parametrize("n", [5, 7, 9])
def test_shape_offsets_large_n(shape: str, n: int) -> None:
    _check_shape(shape, n)


@pytest.mark.parametrize("n", [5, 8])
def test_diamond_offsets_distinct_for_more_than_four(n: int) -> None:
    _check_shape("diamond", n)


def _check_shape(shape: str, n: int) -> None:
    size = 0.7
    offs = shape_offsets(shape, n, size)
    assert len(offs) == n
    pairs = [math.dist(a, b) for i, a in enumerate(offs) for b in offs[i + 1:]]
    assert all(d > 0.1 * size for d in pairs), offs
    if shape == "polygon":
        assert offs[0] == pytest.approx((size, 0.0))
        assert all(math.hypot(*o) == pytest.approx(size) for o in offs)
    else:
        assert offs[0] == (0.0, 0.0)
        assert all(o[0] <= 0 for o in offs)  # everyone behind the leader


def test_named_shapes_values() -> None:
    assert shape_offsets("triangle", 3, 0.5) == [(0.0, 0.0), (-0.5, 0.5), (-0.5, -0.5)]
    assert shape_offsets("line", 3, 1.0) == [(0.0, 0.0), (-1.0, 0.0), (-2.0, 0.0)]
    assert shape_offsets("diamond", 4, 1.0) == [(0, 0), (-1, 1), (-1, -1), (-2, 0)]


@pytest.mark.parametrize(("args", "name"), [(("hexagon", 3, 1.0), "formation.shape"),
                                            (("line", 0, 1.0), "formation.robots"),
                                            (("line", 3, 0.0), "formation.size"),
                                            (("line", 3, math.nan), "formation.size")])
def test_shape_offsets_rejects(args, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        shape_offsets(*args)
    assert info.value.name == name


def test_morph_goes_smoothly_between_shapes() -> None:
    start = tuple(shape_offsets("triangle", 3, 0.5))
    target = tuple(shape_offsets("line", 3, 0.8))
    form = Formation(ROBOTS, start, target, morph_start=10.0, morph_duration=5.0)

    def offs(s: float) -> np.ndarray:
        from ddmr_formation_ros.core.jet import Jet

        return np.array([(ox.c[0], oy.c[0]) for ox, oy in form.offset_jets(Jet.variable(s))])

    def rates(s: float) -> np.ndarray:
        from ddmr_formation_ros.core.jet import Jet

        return np.array([(ox.c[1], oy.c[1]) for ox, oy in form.offset_jets(Jet.variable(s))])

    for s in (0.0, 5.0, 9.999):
        np.testing.assert_array_equal(offs(s), np.array(start))
        np.testing.assert_array_equal(rates(s), 0.0)
    for s in (15.0, 15.001, 40.0):
        np.testing.assert_array_equal(offs(s), np.array(target))
    np.testing.assert_allclose(offs(12.5), (np.array(start) + np.array(target)) / 2, atol=1e-15)
    # continuous with continuous rate at both ends, monotone in between
    prev = offs(10.0)
    for s in np.linspace(10.0, 15.0, 51)[1:]:
        cur = offs(float(s))
        assert np.all(np.abs(cur - prev) < 0.05)
        prev = cur
    np.testing.assert_allclose(rates(10.0 + 1e-6), 0.0, atol=1e-9)
    np.testing.assert_allclose(rates(15.0 - 1e-6), 0.0, atol=1e-9)
    h = 1e-5
    np.testing.assert_allclose(rates(12.0), (offs(12.0 + h) - offs(12.0 - h)) / (2 * h),
                               atol=1e-8)
    # slot kinematics stay consistent while morphing
    vs = VirtualStructure(EIGHT, form, 0.01)
    hh = 1e-4
    for s in (11.0, 13.7):
        rm, r0, rp = refs_at(vs, s - hh), refs_at(vs, s), refs_at(vs, s + hh)
        for a, b, c in zip(rm, r0, rp, strict=True):
            assert b.vx == pytest.approx((c.x - a.x) / (2 * hh), abs=1e-7)
            assert b.ay == pytest.approx((c.vy - a.vy) / (2 * hh), abs=1e-6)
    assert form.desired_distances(0.0)[0] == (0, 1, pytest.approx(math.sqrt(0.5)))
    assert form.desired_distances(20.0)[0] == (0, 1, pytest.approx(0.8))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"robots": ()}, "formation.robots"),
     ({"robots": ("a", "a", "b")}, "formation.robots"),
     ({"robots": ("a", "b c", "d")}, "formation.robots"),
     ({"offsets": ((0.0, 0.0),)}, "formation.offsets"),
     ({"offsets": ((0.0, 0.0), (math.nan, 0.0), (1.0, 1.0))}, "formation.offsets"),
     ({"target": ((0.0, 0.0),)}, "formation.morph"),
     ({"target": TRIANGLE, "morph_duration": 0.0}, "formation.morph_duration")],
)
def test_formation_rejects(kwargs: dict, name: str) -> None:
    args = {"robots": ROBOTS, "offsets": TRIANGLE, **kwargs}
    with pytest.raises(ParameterError) as info:
        Formation(**args)
    assert info.value.name == name


def test_feedback_gain_validation() -> None:
    form = Formation(ROBOTS, TRIANGLE)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ParameterError, match=r"formation\.feedback_gain"):
            VirtualStructure(CIRCLE, form, 0.01, bad)


def test_feedback_slows_the_structure_for_a_lagging_robot() -> None:
    form = Formation(ROBOTS, TRIANGLE)
    vs = VirtualStructure(EIGHT, form, 0.01, feedback_gain=5.0)
    slots = vs.initial_slots()
    on_slot = [(s.x, s.y) for s in slots]
    # everyone on their slots: s advances at rate 1
    for k in range(3):
        state, refs = vs.step(on_slot)
        assert state.rate == 1.0
        on_slot = [(r.x, r.y) for r in _slots_now(vs)]
        assert vs.s == pytest.approx((k + 1) * 0.01, abs=1e-15)
    # robot 3 half a metre off: E = 0.5, rate = 1 / (1 + 5 * 0.5)
    far = list(on_slot)
    far[2] = (far[2][0] + 0.3, far[2][1] - 0.4)
    s_before = vs.s
    state, refs = vs.step(far)
    assert state.rate == pytest.approx(1 / 3.5, rel=1e-12)
    assert vs.s - s_before == pytest.approx(0.01 / 3.5, rel=1e-12)
    assert vs.rate == state.rate
    # the published slot velocities are d/dt = rate * d/ds
    ref_rate1 = make_vs(EIGHT)
    r1 = refs_at(ref_rate1, s_before)
    for a, b in zip(refs, r1, strict=True):
        assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=1e-14)
        assert a.vx == pytest.approx(b.vx * state.rate, rel=1e-12, abs=1e-15)
        assert a.omega == pytest.approx(b.omega * state.rate, rel=1e-12, abs=1e-15)
        assert a.ax == pytest.approx(b.ax * state.rate**2, rel=1e-12, abs=1e-15)


def _slots_now(vs: VirtualStructure) -> list[SlotReference]:
    """The slots at the structure's current s, without advancing it."""
    probe = VirtualStructure(vs.trajectory, vs.formation, vs.period)
    return refs_at(probe, vs.s)
