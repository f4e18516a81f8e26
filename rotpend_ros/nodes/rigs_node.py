"""rigs_node: several simulated rigs (simulator_node + controller_node per namespace) in one
process, one executor and one DDS participant.

    ros2 run rotpend_ros rigs_node /rig0 /rig1 --ros-args --params-file config/furuta.yaml

Each rig's two nodes are exactly SimulatorNode and ControllerNode in its namespace, with the
process's parameters (a params file's ``/**`` keys reach every node); the topics per namespace
are those of the two executables.
"""
from __future__ import annotations

import argparse
import sys

from rclpy.exceptions import InvalidNamespaceException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from rclpy.validate_namespace import validate_namespace

from rotpend_ros.nodes.controller_node import ControllerNode
from rotpend_ros.nodes.simulator_node import SimulatorNode
from rotpend_ros.ros.runtime import run_nodes


def namespaces_of(argv: list[str]) -> list[str]:
    """The rigs' namespaces from the command line (ROS arguments removed); exit 2 with a
    message naming a bad or repeated one."""
    ap = argparse.ArgumentParser(prog='rigs_node', description=__doc__.splitlines()[0])
    ap.add_argument('namespaces', nargs='+', metavar='NAMESPACE',
                    help='one rig per namespace, e.g. /rig0 /rig1')
    given = ap.parse_args(remove_ros_args(argv)[1:]).namespaces
    namespaces = ['/' + ns.strip('/') for ns in given]
    for text, ns in zip(given, namespaces):
        try:
            validate_namespace(ns)
        except InvalidNamespaceException as err:
            ap.error(f'namespace {text!r}: {err}')
    repeated = sorted({ns for ns in namespaces if namespaces.count(ns) > 1})
    if repeated:
        ap.error(f'namespace {repeated[0]!r} given twice: one rig per namespace')
    return namespaces


def main(args: list[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros rigs_node NAMESPACE ...)."""
    namespaces = namespaces_of(list(sys.argv if args is None else args))

    def make_nodes() -> list[Node]:
        return [kind(namespace=ns) for ns in namespaces
                for kind in (SimulatorNode, ControllerNode)]
    return run_nodes(make_nodes, args,
                     executor_kind=lambda nodes: nodes[1].cfg.controller().executor)


if __name__ == '__main__':
    raise SystemExit(main())
