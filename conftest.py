"""Test-wide settings shared by every package's tests.

DDS stays on this machine and on a ROS domain of this test run only, so test runs in parallel
(or a robot on the same network) never see each other's messages.  `make test` chooses the
domain; a bare `pytest` picks one from its process id.
"""
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent
INSTALL = ROOT / 'ros2_ws' / 'install'

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
if not os.environ.get('ROS_DOMAIN_ID'):
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 100)


class NodeProcess:
    """A ROS executable started in its own process group, with its output kept in a file."""

    def __init__(self, argv, log_path, env):
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=env, start_new_session=True)

    def output(self):
        self._log.flush()
        return pathlib.Path(self.log_path).read_text(errors='replace')

    def alive(self):
        return self.proc.poll() is None

    def stop(self, timeout=10.0):
        """SIGINT (what Ctrl-C sends), then SIGKILL for the whole group if it does not exit."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


def executable(package, name):
    """Path of an installed executable, found where `ros2 run` looks: <prefix>/lib/<pkg>/<exe>."""
    path = INSTALL / package / 'lib' / package / name
    if not path.exists():
        raise FileNotFoundError(f'{path} does not exist: run `make setup` to build the workspace')
    return path


@pytest.fixture
def ros_node(tmp_path):
    """Start installed ROS executables: ros_node('sct_core', 'sct_engine', '--ros-args', ...).

    Every process is stopped at the end of the test; its output is in the returned object's
    output() and is printed when the test fails.
    """
    started = []

    def start(package, name, *args, env=None):
        full_env = dict(os.environ)
        full_env.update(env or {})
        log = tmp_path / f'{package}.{name}.{len(started)}.log'
        node = NodeProcess([str(executable(package, name)), *args], log, full_env)
        started.append(node)
        return node

    yield start
    for node in started:
        node.stop()
        sys.stdout.write(f'--- output of {" ".join(node.argv)} ---\n{node.output()}\n')


def wait_for(predicate, timeout, interval=0.05, what='condition'):
    """Poll predicate() until it is true; raise AssertionError naming `what` on timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')
