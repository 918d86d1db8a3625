"""The offline simulation: the lockstep graph's steps in one process, written to a bag.

Runs the scenario with the core's TeamStepper and writes every message the graph would publish
(same topics, types, stamps and payloads, built by ``protocol``) into a rosbag2 MCAP bag with
log time = sim time.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .. import messages, protocol, provenance
from ..bag.writer import BagWriter, qos_yaml
from ..progress import Progress
from ..settings import Settings


def simulate(
    settings: Settings,
    out: str | Path,
    show_progress: bool = True,
    bag_options: Mapping[str, Any] | None = None,
    command: str | None = None,
) -> Path:
    """Run the scenario to its end and write the bag at ``out`` (a new directory).

    ``bag_options`` are :class:`~ddmr_formation_ros.bag.writer.BagWriter` keywords
    (``max_bag_size`` bytes, ``max_bag_duration`` s, ``chunk_size`` bytes, ``compression``).
    ``command``: what started the run, recorded in the bag's custom_data with the scenario,
    the resolved parameters, the seed and the version (:mod:`~ddmr_formation_ros.provenance`;
    default: this process's command line).
    On KeyboardInterrupt the bag written so far is closed (readable) and the interrupt re-raised.
    Returns the bag directory as written (absolute, its parent resolved: see
    :func:`~ddmr_formation_ros.bag.writer.bag_directory`).
    """
    robots = settings.robots
    clock = protocol.StepClock.of(settings.scenario)
    link = messages.WireLink()
    stepper = settings.stepper(link=link)
    planner = protocol.PlannerMessages(settings)
    covariance = protocol.odom_covariance(settings.noise, settings.robot)
    progress = Progress(
        f"simulate {settings.scenario.name}", settings.scenario.duration, enabled=show_progress
    )
    custom = provenance.custom_data(
        settings, provenance.command_line(sys.argv[1:], sys.argv[0]) if command is None else command
    )
    with BagWriter(out, **(bag_options or {}), custom_data=custom) as bag:
        handles = {
            topic: bag.add_topic(topic, msgtype, qos_yaml(protocol.offered_qos_spec(topic)))
            for topic, msgtype in protocol.all_topics(robots)
        }
        write = bag.write
        per_robot = [
            {name: handles[protocol.robot_topic(r, name)] for name in protocol.ROBOT_TOPICS}
            for r in robots
        ]
        try:
            for topic, msg in planner.static(0):
                write(handles[topic], 0, msg)
            for step in stepper:
                stamp = clock.stamp(step.k)
                for robot, hs, sample in zip(robots, per_robot, step.robots, strict=True):
                    for name, msg in protocol.plant_messages(stamp, robot, sample, covariance):
                        write(hs[name], stamp, msg)
                # The planner's ground truths as it decodes them (the yaw via its quaternion).
                truth = [(stamp, link.pose(s.ground_truth)) for s in step.robots]
                for topic, msg in planner.step(
                    step.k, stamp, step.structure, step.references, truth
                ):
                    write(handles[topic], stamp, msg)
                for hs, cmd in zip(per_robot, step.commands, strict=True):
                    name, msg = protocol.controller_message(stamp, cmd)
                    write(hs[name], stamp, msg)
                if step.k % 100 == 0:
                    progress.update(step.t)
            progress.update(settings.scenario.duration)
        finally:
            progress.done()
    return bag.path
