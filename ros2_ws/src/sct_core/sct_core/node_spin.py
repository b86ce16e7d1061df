"""How the stepping nodes (sct_engine, sim) spin: the stepping path on rclpy's C++ events
executor, a blocking reset service on a second node with a thread of its own.

The events executor dispatches a message for a fraction of the Python work of
SingleThreadedExecutor.  It is driven by ``spin_once`` in a loop: with rclpy 7.1.6 (Jazzy) its
``spin()`` never ran our callbacks: a node spun with it did not answer a service or a
subscription and used half a core (bench/repro/events_executor_spin.py reproduces it).
A service whose callback waits for another service (the engine's reset forwards to
/robot/reset) must not block the stepping path, hence the second node and thread
(``ResetThread``; the learner hosting the engine and the sim, sct_learner.hosted, starts the
same threads and spins the stepping nodes on its own executor).
"""
from __future__ import annotations

import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor

from .ros_shutdown import spin_until_shutdown


def _spin_quietly(executor):
    spin_until_shutdown(executor.spin, executor.context)


class ResetThread:
    """``reset_node`` spun by a SingleThreadedExecutor on a thread of its own, from now until
    ``stop()``: its blocking service never holds up the stepping path."""

    def __init__(self, reset_node):
        self.executor = SingleThreadedExecutor(context=reset_node.context)
        self.executor.add_node(reset_node)
        self.thread = threading.Thread(target=_spin_quietly, args=(self.executor,),
                                       name=reset_node.get_name(), daemon=False)
        self.thread.start()

    def stop(self, timeout: float = 5.0):
        """Stop and join the thread.  A thread still inside its executor's wait at interpreter
        exit aborts the process (std::terminate, exit 134): call this before the nodes and the
        context go."""
        self.executor.shutdown(timeout_sec=timeout)
        self.thread.join(timeout=timeout)


def spin_with_reset_thread(node, reset_node, poll: float = 0.1):
    """Spin ``node`` on an events executor in this thread and ``reset_node`` on a
    SingleThreadedExecutor in its own, until the context shuts down (Ctrl-C or a shutdown)
    or KeyboardInterrupt; the reset thread is stopped and joined before returning."""
    resets = ResetThread(reset_node)
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    def loop():
        while rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=poll)
    try:
        # Ctrl-C may land inside a binding call and come out as another exception.
        spin_until_shutdown(loop, node.context)
    finally:
        resets.stop()
        executor.shutdown()
