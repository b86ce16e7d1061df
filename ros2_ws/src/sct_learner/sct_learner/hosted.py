"""The robot side of a lock-step sim run inside the learner's process (`train --compose`).

``HostedNodes`` builds sct_engine's and the sim's nodes (the same classes their executables
run) from the specs of ``sct_learner.graph.robot_nodes``, each with its own command-line
parameters and no global ROS arguments, and starts their reset threads
(``sct_core.node_spin.ResetThread``).  ``add_to`` puts the stepping nodes on the learner's
executor: the learner spins it while it waits for a step, so each message of the step is
dispatched by that one thread, with no hop between processes.  The messages are the same
messages on the same topics; a recorder or a watcher elsewhere sees the same graph.
"""
from __future__ import annotations

import dataclasses
import importlib

from sct_core.node_spin import ResetThread

from sct_learner.graph import GraphOptions, robot_nodes

#: (package, executable) -> the node class that executable runs.
NODE_CLASSES = {('sct_core', 'sct_engine'): 'sct_core.engine_node:SctEngineNode',
                ('sct_sim', 'sim'): 'sct_sim.sim_node:SimNode'}


def node_class(spec):
    try:
        where = NODE_CLASSES[spec.package, spec.executable]
    except KeyError:
        raise ValueError(f'{spec.package} {spec.executable} cannot be hosted in the learner '
                         f'(hosted: {", ".join(e for _, e in NODE_CLASSES)})') from None
    module, _, name = where.partition(':')
    return getattr(importlib.import_module(module), name)


class HostedNodes:
    """The nodes of ``specs`` in ``context``, their reset threads running, until ``close()``."""

    def __init__(self, specs, context):
        self.nodes, self._resets = [], []
        try:
            for spec in specs:
                cls = node_class(spec)
                argv = [spec.executable, *spec.ros_arguments()]
                ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
                node = cls(argv, context=context, cli_args=ros_args,
                           use_global_arguments=False)
                self.nodes.append(node)
                self._resets.append(ResetThread(node.reset_node))
        except BaseException:
            self.close()
            raise

    def add_to(self, executor):
        for node in self.nodes:
            executor.add_node(node)

    def close(self):
        for resets in self._resets:
            resets.stop()
        for node in self.nodes:
            node.reset_node.destroy_node()
            node.destroy_node()
        self.nodes, self._resets = [], []


def host_robot_side(opts: GraphOptions, context, executor) -> HostedNodes:
    """sct_engine and the lock-step sim of ``opts`` (its condition, seed and feedback; the
    specs bringup would start as processes) in ``context``, their stepping nodes on
    ``executor``."""
    hosted = HostedNodes(robot_nodes(dataclasses.replace(opts, compose=True).validate()),
                         context)
    hosted.add_to(executor)
    return hosted
