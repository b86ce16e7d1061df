"""Test-wide settings shared by every package's tests.

DDS stays on this machine and on ROS domains of this test run, so a robot on the same network
never sees the tests' messages.  `make test` chooses the run's first domain (a bare `pytest`
picks one from its process id) and every test moves on to the next one.
"""
import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent
# Shared test utilities (rlsct_testing) live in tools/.
sys.path.insert(0, str(ROOT / 'tools'))

from rlsct_testing import NodeProcess, executable  # noqa: E402

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
# RLSCT_TEST_DOMAINS=LOW-HIGH keeps the tests inside that range of domains (for a machine
# shared with other users of ROS); default 1-100.
_LOW, _HIGH = (int(x) for x in os.environ.get('RLSCT_TEST_DOMAINS', '1-100').split('-'))
if not 0 <= _LOW <= _HIGH <= 232:
    raise ValueError(f'RLSCT_TEST_DOMAINS must be LOW-HIGH within 0-232, got '
                     f'{os.environ["RLSCT_TEST_DOMAINS"]!r}')
if not os.environ.get('ROS_DOMAIN_ID'):
    os.environ['ROS_DOMAIN_ID'] = str(_LOW + os.getpid() % (_HIGH - _LOW + 1))
_BASE_DOMAIN = int(os.environ['ROS_DOMAIN_ID'])
_tests_started = 0


@pytest.fixture(autouse=True)
def _ros_domain_per_test():
    """Each test on a ROS domain of its own (in RLSCT_TEST_DOMAINS, default 1..100, moving on
    from the run's domain).

    DDS remembers a participant of a process that just ended for a while; without this, the
    next test could count a node of the previous one as its peer and send to it.  Processes
    a test starts, and rclpy contexts it creates, inherit the domain from os.environ.
    """
    global _tests_started
    domain = _LOW + (_BASE_DOMAIN - _LOW + _tests_started) % (_HIGH - _LOW + 1)
    _tests_started += 1
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    yield domain
    os.environ['ROS_DOMAIN_ID'] = str(_BASE_DOMAIN)


@pytest.fixture(scope='session', autouse=True)
def _sb3_logs_under_pytest(tmp_path_factory):
    """A model whose test does not set its logger gets SB3's default one, which makes a new
    SB3-<date> folder in the system's temporary directory; the tests' go under pytest's."""
    os.environ['SB3_LOGDIR'] = str(tmp_path_factory.mktemp('sb3'))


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
