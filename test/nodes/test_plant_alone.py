"""plant_node on its own, driven by this test as a stand-in for the planner and controller.

The test follows the four lockstep rules of docs/interfaces.md: it waits for the plant's
ground_truth, odom and joint_states stamped t_k, then publishes wheel_torque_cmd for t_k. The
torques come from the core's own TeamStepper, and every message the plant publishes must equal,
byte for byte, what the core says the plant publishes at that step.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
import rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from support import REPO, kill_all, unique_config, wait_gone

from ddmr_formation_ros import messages, protocol
from ddmr_formation_ros.settings import load_settings

pytestmark = pytest.mark.slow


def test_plant_node_alone_gives_the_core_numbers(tmp_path):
    cfg = unique_config(tmp_path, "circle_disturbed")
    duration = 0.5
    settings, _ = load_settings(None, cfg, {"scenario.duration": duration})
    core = settings.stepper(link=messages.WireLink())
    covariance = protocol.odom_covariance(settings.noise, settings.robot)
    plant = subprocess.Popen(
        [sys.executable, "-m", "ddmr_formation_ros.nodes.plant_node", "--ros-args",
         "-r", "__ns:=/robot1", "--params-file", str(cfg), "-p", f"scenario.duration:={duration}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
    )
    rclpy.init()
    node = rclpy.create_node("lockstep_driver")
    try:
        names = ("ground_truth", "odom", "joint_states")
        inbox: dict[str, dict[int, bytes]] = {n: {} for n in names}
        for name, cls in (("ground_truth", Odometry), ("odom", Odometry),
                          ("joint_states", JointState)):
            node.create_subscription(
                cls, f"/robot1/{name}",
                lambda data, name=name: inbox[name].__setitem__(messages.read_stamp(data), data),
                protocol.LOCKSTEP_QOS, raw=True,
            )
        cmd = node.create_publisher(JointState, "/robot1/wheel_torque_cmd", protocol.LOCKSTEP_QOS)
        deadline = time.monotonic() + 30
        while cmd.get_subscription_count() < 1:  # rule: start only when matched
            rclpy.spin_once(node, timeout_sec=0.05)
            assert time.monotonic() < deadline, "plant_node never subscribed"
        for step in core:
            stamp = step.k * settings.scenario.period_ns
            # Rule 1: the plant publishes its state for t_k; wait for all three messages.
            deadline = time.monotonic() + 10
            while not all(stamp in box for box in inbox.values()):
                rclpy.spin_once(node, timeout_sec=0.05)
                assert plant.poll() is None, plant.stdout.read()
                assert time.monotonic() < deadline, f"no plant state for t={stamp}"
            expected = dict(protocol.plant_messages(stamp, "robot1", step.robots[0], covariance))
            for name, box in inbox.items():
                assert box.pop(stamp) == expected[name], f"{name} differs at step {step.k}"
            # Rules 2-3 (here): the core's torque for t_k goes back to the plant.
            cmd.publish(protocol.controller_message(stamp, step.commands[0])[1])
        assert plant.wait(timeout=30) == 0
    finally:
        node.destroy_node()
        rclpy.shutdown()
        if plant.poll() is None:
            plant.kill()
        kill_all(str(cfg))
    assert not wait_gone(str(cfg))


def test_plant_node_alone_says_what_it_waits_for(tmp_path):
    """Started alone in lockstep, a node says at once (not only at its timeout) which peers it
    waits for: the subscribers of its outputs and the publishers of its inputs."""
    cfg = unique_config(tmp_path, "circle")
    plant = subprocess.run(
        [sys.executable, "-m", "ddmr_formation_ros.nodes.plant_node", "--ros-args",
         "-r", "__ns:=/robot1", "--params-file", str(cfg), "-p", "graph.start_timeout:=2.0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, timeout=60,
    )
    assert plant.returncode == 3, plant.stdout
    said = [line for line in plant.stdout.splitlines() if "lockstep: waiting up to 2 s" in line]
    assert len(said) == 1, plant.stdout
    for topic in ("/robot1/ground_truth", "/robot1/odom", "/robot1/wheel_torque_cmd"):
        assert topic in said[0], said[0]
    assert "timed out after 2 s" in plant.stdout
