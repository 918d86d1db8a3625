"""Live tuning of a running graph through ~/set_parameters, as ``ros2 param set`` does it.

Real rclpy, real DDS, real bags: a client node of the test's own asks the running controller
(rclpy's AsyncParameterClient, the services ros2cli calls) to describe and set parameters.
In real time a new wheel-speed gain changes the torque pattern from the change on, bad
values and fixed parameters are refused with the settings loader's line, and the change is in
the bag's /parameter_events. In lockstep a change mid-run takes effect at a step boundary:
the run equals ``simulate`` up to a step, and from that step on the controller runs the new
gain.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from support import (
    LOGS,
    launch_graph,
    payloads,
    run_cli,
    wait_progress,
    wait_recorded,
    wait_started,
)

from ddmr_formation_ros.bag.reader import parameter_changes, read_run
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.settings import load_settings

pytestmark = pytest.mark.slow

CONTROLLER = "/robot1/ctc_controller_node"
NEW_KD = 90.0  # 1/s: three times the real-time set's 30, near the one-period-delay limit


@contextlib.contextmanager
def _client(target: str) -> Iterator[tuple[Executor, AsyncParameterClient]]:
    """A node of the test's own (in its own context and executor) with a parameter client of
    ``target``, services ready."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("live_tuning_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = AsyncParameterClient(node, target)
        assert client.wait_for_services(timeout_sec=30.0), f"{target}: no parameter services"
        yield executor, client
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def _call(node: Executor, future):
    """Spin the client's executor until the service answers."""
    node.spin_until_future_complete(future, timeout_sec=30.0)
    assert future.done(), "no answer from the parameter service"
    return future.result()


def _set(node: Executor, client: AsyncParameterClient, name: str, value) -> tuple[bool, str]:
    """``ros2 param set``: (successful, reason) of one parameter."""
    result = _call(node, client.set_parameters([Parameter(name, value=value)])).results[0]
    return result.successful, result.reason


def _loader_says(cfg: Path, name: str, value) -> str:
    """The settings loader's line for ``name`` = ``value`` in the scenario ``cfg``."""
    settings, _ = load_settings(None, cfg, {"scenario.time_mode": "realtime"})
    with pytest.raises(ParameterError) as refused:
        settings.changed({name: value})
    return str(refused.value)


def _measured_kd(bag: Path, start: float, end: float) -> float:
    """The wheel-speed gain K_d robot1's controller ran over start <= t < end (system time,
    s), measured in the bag: tick to tick, the summed wheel torques change by
    (M11 + M12) K_d times the change of the summed wheel-speed errors eta_d - eta (plus the
    slower K_p and feed-forward terms), so the least-squares slope of one over the other,
    divided by M11 + M12, is K_d."""
    run = read_run(bag).robots["robot1"]
    settings, _ = load_settings("circle")
    m11, m12 = settings.robot.mass_entries
    t = run.stamp_ns * 1e-9
    rows = (t >= start) & (t < end)
    d_err = np.diff((run.speed_ref - run.wheel_speed)[rows].sum(axis=1))
    d_tau = np.diff(run.torque[rows].sum(axis=1))
    ok = np.isfinite(d_err) & np.isfinite(d_tau)
    assert ok.sum() > 50, (start, end, ok.sum())
    fit = np.vstack([d_err[ok], np.ones(ok.sum())]).T
    slope = np.linalg.lstsq(fit, d_tau[ok], rcond=None)[0][0]
    return float(slope / (m11 + m12))


def test_real_time_gain_change_refusals_description_and_bag(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    with launch_graph(tmp_path, "circle", "--realtime", "--duration", "8") as (proc, cfg):
        wait_started(proc, bag / LOGS / "formation_planner_node.log")
        wait_recorded(["/parameter_events", "/robot1/wheel_torque_cmd"])
        with _client(CONTROLLER) as (node, client):
            # describe: the loader's ranges, read-only for the fixed ones, and the lockstep
            # gain says which parameter real time runs instead.
            described = _call(node, client.describe_parameters(
                ["controller.realtime.kd", "controller.kp", "robot.body_mass", "noise.seed"]
            )).descriptors
            kd, kp, mass, seed = described
            assert not kd.read_only and "Live" in kd.description
            assert (kd.floating_point_range[0].from_value,
                    kd.floating_point_range[0].to_value) == (0.0, math.inf)
            assert kp.read_only and "controller.realtime.kp" in kp.description
            assert mass.read_only and mass.floating_point_range[0].from_value == 0.0
            assert seed.integer_range[0].from_value == 0
            # Refused: the loader's own line for bad values, read-only for fixed parameters.
            for bad in ("abc", -5.0, [1.0, 2.0]):
                assert _set(node, client, "controller.realtime.kd", bad) == (
                    False, _loader_says(cfg, "controller.realtime.kd", bad))
            for fixed, value in (("robot.body_mass", 5.0), ("controller.kp", 100.0)):
                ok, reason = _set(node, client, fixed, value)
                assert not ok and f"'{fixed}'" in reason and "read-only" in reason, reason
            wait_progress(proc, bag / LOGS / "formation_planner_node.log", 3.0)
            assert _set(node, client, "controller.realtime.kd", NEW_KD) == (True, "")
            changed_at = time.time()
            got = _call(node, client.get_parameters(["controller.realtime.kd"])).values[0]
            assert (got.type, got.double_value) == (ParameterType.PARAMETER_DOUBLE, NEW_KD)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    # The bag holds exactly the accepted change, stamped with the node's time of it.
    changes = parameter_changes(bag)
    assert [(c.node, c.name, c.value) for c in changes] == [
        (CONTROLLER, "controller.realtime.kd", NEW_KD)]
    at = changes[0].stamp * 1e-9
    assert abs(at - changed_at) < 0.5, (at, changed_at)
    # ... and the robot's torques follow the new gain from the next tick on.
    before, after = _measured_kd(bag, at - 2.0, at), _measured_kd(bag, at + 0.05, at + 2.0)
    print(f"K_d measured in the bag: {before:.1f} 1/s before, {after:.1f} 1/s after the change "
          f"to {NEW_KD}")
    assert 0.6 * 30.0 < before < 1.5 * 30.0, before
    assert 0.6 * NEW_KD < after < 1.5 * NEW_KD and after > 2.0 * before, (before, after)


def test_lockstep_change_takes_effect_at_a_step_boundary(tmp_path: Path) -> None:
    """Lockstep, kd changed mid-run: every message before some step k equals simulate's, the
    first that differs is robot1's torque command of step k (the controller's next step ran
    the new gain), and the change is in /parameter_events, logged at a step up to k + 1."""
    bag = tmp_path / "run"
    # Paced at real time (same bytes as unpaced): an unpaced run may end before the client
    # has found the controller's parameter services.
    with launch_graph(tmp_path, "circle", "--duration", "4", "--pace", "1") as (proc, cfg):
        wait_progress(proc, bag / LOGS / "formation_planner_node.log", 1.0)
        with _client(CONTROLLER) as (node, client):
            ok, reason = _set(node, client, "controller.realtime.kd", 60.0)
            assert not ok and "read-only" in reason, reason  # lockstep runs controller.kd
            assert _set(node, client, "controller.kd", 60.0) == (True, "")
        _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err
    offline = tmp_path / "offline"
    r = run_cli("simulate", "--config", str(cfg), "--duration", "4", "--quiet", "--out",
                str(offline))
    assert r.returncode == 0, r.stderr
    got, expected = payloads(bag), payloads(offline)
    changes = parameter_changes(bag)
    assert [(c.node, c.name, c.value) for c in changes] == [(CONTROLLER, "controller.kd", 60.0)]
    events = {key for key in got if key[0] == "/parameter_events"}
    assert len(events) == 1
    per_step = {key: raw for key, raw in got.items() if key not in events}
    assert per_step.keys() == expected.keys()
    differ = sorted((log_time, topic) for (topic, log_time), raw in per_step.items()
                    if raw != expected[topic, log_time])
    assert differ, "the change had no effect"
    k_time, first = differ[0]
    assert first == "/robot1/wheel_torque_cmd", differ[:5]
    assert [d for d in differ if d[0] == k_time] == [(k_time, first)], differ[:5]
    assert changes[0].log_time <= k_time + 10_000_000, (changes[0].log_time, k_time)
    print(f"kd changed at step {k_time // 10_000_000}; the event logged at step "
          f"{changes[0].log_time // 10_000_000}")
