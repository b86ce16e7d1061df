"""Spinning a node until Ctrl-C, telling a shutdown apart from a failure (ROS side).

A SIGINT reaches a spinning node twice: rclpy's handler shuts the context down from its own
thread, and Python raises KeyboardInterrupt in the main thread wherever it is.  When that is
inside a binding call (taking a message, publishing), the interrupt comes out as some other
exception (e.g. ``RuntimeError: Unable to convert call argument``), and a callback that
publishes after the context went down raises ``RCLError``.  Both are a normal end, not an error:
a node must exit 0 on Ctrl-C.
"""
import time

import rclpy
from rclpy.executors import ExternalShutdownException, ShutdownException

#: Exceptions that always mean the node is being shut down.
SHUTDOWN = (KeyboardInterrupt, ExternalShutdownException, ShutdownException)


def shutting_down(exc: BaseException, context=None, wait: float = 1.0) -> bool:
    """Whether `exc`, raised by a spin, is part of a shutdown: one of SHUTDOWN, or any exception
    while the context goes down (checked for up to `wait` s: rclpy's signal thread shuts it down
    a moment after the interrupt)."""
    if isinstance(exc, SHUTDOWN):
        return True
    context = context or rclpy.get_default_context()
    deadline = time.monotonic() + wait
    while context.ok():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def spin_until_shutdown(spin, context=None) -> None:
    """Run `spin()` (an executor's spin or a loop of spin_once); returns at a shutdown and
    re-raises any other exception."""
    try:
        spin()
    except BaseException as exc:  # noqa: B902 - KeyboardInterrupt included, see the module doc
        if not shutting_down(exc, context):
            raise
