"""The recorded plant is physically right: every recorded step re-integrates to the next one.

``ddmr-formation simulate`` runs circle and circle_disturbed for 3 s. For every control step k
the state recorded at t_k is integrated over D = 0.01 s with the torque recorded for that
period, by an independent model written here from docs/model.md section 1 (numpy Mbar and
Vbar, friction c_cu sgn(eta) + c_v eta, scipy DOP853 at rtol 1e-11, atol 1e-13), and compared
with the ground truth recorded at t_(k+1).

Where the data come from:

* pose (x, y, theta) at t_k: ground_truth (exact, never noisy);
* wheel speeds eta at t_k: recovered exactly from ground truth's body twist,
  eta = [(v + b omega) / r, (v - b omega) / r] (joint_states' speeds are noisy when disturbed);
* wheel angles at t_k: joint_states' positions (they do not enter the pose dynamics);
* torque over [t_k, t_(k+1)): joint_states' effort at t_(k+1), the torque the plant applied
  over the last period. It is checked equal, bit for bit, to wheel_torque_cmd at t_k (no
  saturation in these scenarios), so either source gives the same, exact, input.

Skipped: the first 0.1 s of the disturbed run (wheels break free from rest under Coulomb
friction) and every step in which a wheel speed is within 0.5 rad/s of zero at either end,
where sgn(eta) may switch inside the step.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.integrate import solve_ivp

CLI = str(Path(sys.executable).with_name("ddmr-formation"))
D = 0.01  # control period (s)
D_NS = 10_000_000
DURATION = 3.0
ROBOTS = ("robot1", "robot2", "robot3")

# docs/model.md section 1, defaults (the scenarios do not change them).
R, B, DCOM = 0.025, 0.1, 0.05
M_C, M_W = 3.0, 0.01
I_C, I_W, I_M = 0.0327, 3.125e-6, 1.575e-6
FRICTION = {"circle": (0.0, 0.0), "circle_disturbed": (0.1, 0.057)}

POS_TOL = 1e-9  # m
HEADING_TOL = 3e-9  # rad (RK4 at 1 ms substeps; the disturbed steps reach 1.0e-9)
SPEED_MARGIN = 0.5  # rad/s: steps with a wheel this close to rest are skipped
BREAKAWAY = 0.1  # s: skipped at the start of the disturbed run


def _matrices() -> tuple[np.ndarray, float]:
    """Mbar (kg m^2) and the coefficient c of Vbar = [[0, c thetadot], [-c thetadot, 0]]."""
    m = M_C + 2.0 * M_W
    inertia = I_C + M_C * DCOM**2 + 2.0 * M_W * B**2 + 2.0 * I_M
    k = R**2 / (4.0 * B**2)
    mbar = np.array(
        [
            [I_W + k * (m * B**2 + inertia), k * (m * B**2 - inertia)],
            [k * (m * B**2 - inertia), I_W + k * (m * B**2 + inertia)],
        ]
    )
    return mbar, R**2 / (2.0 * B) * M_C * DCOM


MBAR, VBAR_C = _matrices()
MBAR_INV = np.linalg.inv(MBAR)


def rhs(tau: np.ndarray, c_cu: float, c_v: float):
    """The ODE of state (x, y, theta, phi_r, phi_l, eta_r, eta_l) under constant torque tau."""

    def f(_t: float, s: np.ndarray) -> np.ndarray:
        theta, eta = s[2], s[5:7]
        v = R * (eta[0] + eta[1]) / 2.0
        omega = R * (eta[0] - eta[1]) / (2.0 * B)
        vbar = np.array([[0.0, VBAR_C * omega], [-VBAR_C * omega, 0.0]])
        tau_d = c_cu * np.sign(eta) + c_v * eta
        eta_dot = MBAR_INV @ (tau - tau_d - vbar @ eta)
        return np.array(
            [v * math.cos(theta), v * math.sin(theta), omega, eta[0], eta[1], *eta_dot]
        )

    return f


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _simulate(scenario: str, out: Path) -> None:
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    proc = subprocess.run(
        [CLI, "simulate", "--scenario", scenario, "--duration", str(DURATION), "--out", str(out),
         "--quiet"],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )
    assert proc.returncode == 0, proc.stderr


def _read(bag: Path) -> dict[str, dict[str, dict[int, object]]]:
    """robot -> kind -> stamp (ns) -> message, for ground_truth, joint_states, torque."""
    kinds = {"ground_truth": "gt", "joint_states": "js", "wheel_torque_cmd": "cmd"}
    out = {r: {k: {} for k in kinds.values()} for r in ROBOTS}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic.split("/")[-1] in kinds]
        for conn, log_ns, raw in reader.messages(connections=conns):
            _, robot, name = conn.topic.split("/")
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert stamp == log_ns
            out[robot][kinds[name]][stamp] = msg
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """scenario -> the bag's per-robot messages (both runs simulated once per module)."""
    root = tmp_path_factory.mktemp("physics")
    out = {}
    for scenario in FRICTION:
        _simulate(scenario, root / scenario)
        out[scenario] = _read(root / scenario)
    return out


def _state(data: dict, k: int) -> np.ndarray:
    """The full state at t_k: pose from ground truth, speeds from its twist, angles from js."""
    g, j = data["gt"][k * D_NS], data["js"][k * D_NS]
    v, omega = g.twist.twist.linear.x, g.twist.twist.angular.z
    p = g.pose.pose.position
    return np.array([p.x, p.y, _yaw(g.pose.pose.orientation), j.position[0], j.position[1],
                     (v + B * omega) / R, (v - B * omega) / R])


def _step(s0: np.ndarray, tau: np.ndarray, c_cu: float, c_v: float) -> np.ndarray:
    sol = solve_ivp(rhs(tau, c_cu, c_v), (0.0, D), s0, method="DOP853", rtol=1e-11, atol=1e-13)
    assert sol.success, sol.message
    return sol.y[:, -1]


@pytest.mark.parametrize("scenario", sorted(FRICTION))
def test_recorded_steps_reintegrate(runs: dict[str, dict], scenario: str) -> None:
    c_cu, c_v = FRICTION[scenario]
    steps = round(DURATION / D)
    start = round(BREAKAWAY / D) if c_cu > 0 else 0
    checked = 0
    worst_pos = worst_head = 0.0
    for robot in ROBOTS:
        data = runs[scenario][robot]
        gt, js, cmd = data["gt"], data["js"], data["cmd"]
        assert sorted(gt) == [k * D_NS for k in range(steps + 1)]
        assert sorted(js) == sorted(gt)
        assert sorted(cmd) == sorted(gt)
        for k in range(start, steps):
            applied = np.asarray(js[(k + 1) * D_NS].effort, dtype=float)
            commanded = np.asarray(cmd[k * D_NS].effort, dtype=float)
            assert list(js[(k + 1) * D_NS].name) == ["right_wheel_joint", "left_wheel_joint"]
            assert np.array_equal(applied, commanded), (robot, k, applied, commanded)
            s0, s1 = _state(data, k), _state(data, k + 1)
            if c_cu > 0 and min(np.min(np.abs(s0[5:])), np.min(np.abs(s1[5:]))) < SPEED_MARGIN:
                continue
            end = _step(s0, applied, c_cu, c_v)
            pos = math.hypot(end[0] - s1[0], end[1] - s1[1])
            head = abs(_wrap(end[2] - s1[2]))
            worst_pos, worst_head = max(worst_pos, pos), max(worst_head, head)
            assert pos < POS_TOL, (robot, k, pos)
            assert head < HEADING_TOL, (robot, k, head)
            checked += 1
    # Nearly every step is checked (the robots move at ~0.13 m/s: wheels spin at ~5 rad/s).
    assert checked >= 0.9 * len(ROBOTS) * (steps - start), checked
    print(f"{scenario}: {checked} steps, worst position {worst_pos:.2e} m, "
          f"heading {worst_head:.2e} rad")


@pytest.mark.parametrize(
    "change",
    ["torque +1 %", "no friction", "no Coriolis", "paper's literal I_w"],
)
def test_the_check_can_fail(runs: dict[str, dict], change: str, monkeypatch) -> None:
    """The same comparison with a slightly wrong model or input misses by far more than 1e-9."""
    data = runs["circle_disturbed"]["robot2"]
    c_cu, c_v = FRICTION["circle_disturbed"]
    k = 150
    s0, s1 = _state(data, k), _state(data, k + 1)
    assert np.min(np.abs(s0[5:])) > SPEED_MARGIN
    tau = np.asarray(data["js"][(k + 1) * D_NS].effort, dtype=float)
    if change == "torque +1 %":
        tau = tau * 1.01
    elif change == "no friction":
        c_cu = c_v = 0.0
    elif change == "no Coriolis":
        monkeypatch.setattr(sys.modules[__name__], "VBAR_C", 0.0)
    else:
        mbar = MBAR + np.eye(2) * (3.125 - I_W)
        monkeypatch.setattr(sys.modules[__name__], "MBAR_INV", np.linalg.inv(mbar))
    end = _step(s0, tau, c_cu, c_v)
    miss = max(math.hypot(end[0] - s1[0], end[1] - s1[1]), abs(_wrap(end[2] - s1[2])))
    assert miss > 10 * POS_TOL, miss
