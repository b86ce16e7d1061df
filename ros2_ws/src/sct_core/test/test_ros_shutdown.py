"""A spin that ends by Ctrl-C returns quietly; a spin that fails re-raises."""
import threading

import pytest
import rclpy
from rclpy.context import Context

from sct_core.ros_shutdown import shutting_down, spin_until_shutdown


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_a_failure_while_the_context_runs_is_raised(context):
    def spin():
        raise RuntimeError('a callback failed')
    with pytest.raises(RuntimeError, match='a callback failed'):
        spin_until_shutdown(spin, context)
    assert not shutting_down(ValueError('bad'), context, wait=0.05)


def test_an_exception_while_the_context_goes_down_is_a_shutdown(context):
    # rclpy's signal thread shuts the context down a moment after the interrupt; the
    # interrupted binding call has already raised by then.
    def spin():
        threading.Timer(0.1, lambda: rclpy.shutdown(context=context)).start()
        raise RuntimeError('Unable to convert call argument')
    spin_until_shutdown(spin, context)
    assert not context.ok()


def test_keyboard_interrupt_is_always_a_shutdown(context):
    def spin():
        raise KeyboardInterrupt
    spin_until_shutdown(spin, context)
    assert context.ok()
