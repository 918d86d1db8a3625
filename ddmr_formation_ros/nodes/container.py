"""formation_container: several nodes of the graph in one process and one executor.

The composed mode of the launcher (``launch --composed``). Nodes in one process share one DDS
participant, so FastDDS hands their messages over within the process, without waking another
process for every message: on a 2-core machine that is several times faster than one process
per node. Every node keeps its own name, namespace, parameters and services.

Usage: ``python -m ddmr_formation_ros.nodes.container PART [PART ...] --ros-args ...`` where a
PART is ``planner`` or a robot name (its controller and plant).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy

from .base import EXIT_BAD_INPUT, FormationNode, run_nodes
from .ctc_controller_node import CtcControllerNode
from .formation_planner_node import FormationPlannerNode
from .plant_node import PlantNode


def main(args: list[str] | None = None) -> None:
    """Entry point: the parts before --ros-args, ROS arguments after."""
    argv = list(sys.argv if args is None else args)
    ros_args = rclpy.utilities.remove_ros_args(argv)[1:]
    if not ros_args:
        print("usage: formation_container PART [PART ...] --ros-args ...", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    factories: list[Callable[[], FormationNode]] = []
    for part in ros_args:
        if part == "planner":
            factories.append(FormationPlannerNode)
        else:
            ns = f"/{part}"
            factories.append(lambda ns=ns: CtcControllerNode(namespace=ns))
            factories.append(lambda ns=ns: PlantNode(namespace=ns))
    sys.exit(run_nodes(factories, argv))


if __name__ == "__main__":
    main()
