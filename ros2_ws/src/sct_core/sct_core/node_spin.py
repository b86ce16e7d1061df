"""How the stepping nodes (sct_engine, sim) spin: the stepping path on rclpy's C++ events
executor, a blocking reset service on a second node with a thread of its own.

The events executor dispatches a message for a fraction of the Python work of
SingleThreadedExecutor.  It is driven by ``spin_once`` in a loop: with rclpy 7.1.6 (Jazzy) its
``spin()`` never ran our callbacks: a node spun with it did not answer a service or a
subscription and used half a core (bench/repro/events_executor_spin.py reproduces it).
A service whose callback waits for another service (the engine's reset forwards to
/robot/reset) must not block the stepping path, hence the second node and thread.
"""
from __future__ import annotations

import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor

from .ros_shutdown import spin_until_shutdown


def _spin_quietly(executor):
    spin_until_shutdown(executor.spin, executor.context)


def spin_with_reset_thread(node, reset_node, poll: float = 0.1):
    """Spin ``node`` on an events executor in this thread and ``reset_node`` on a
    SingleThreadedExecutor in its own, until the context shuts down (Ctrl-C or a shutdown)
    or KeyboardInterrupt; the reset thread is stopped and joined before returning."""
    resets = SingleThreadedExecutor(context=node.context)
    resets.add_node(reset_node)
    thread = threading.Thread(target=_spin_quietly, args=(resets,), name='reset',
                              daemon=False)
    thread.start()
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    def loop():
        while rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=poll)
    try:
        # Ctrl-C may land inside a binding call and come out as another exception.
        spin_until_shutdown(loop, node.context)
    finally:
        # A thread still inside its executor's wait at interpreter exit aborts the process
        # (std::terminate, exit 134): stop and join it before the nodes and the context go.
        resets.shutdown(timeout_sec=5.0)
        thread.join(timeout=5.0)
        executor.shutdown()
