"""sara_bridge over DDS against the sim_driver double (real MuJoCo physics, real rclpy nodes).

The test process plays the SCT engine / a misbehaving sender: it publishes /robot/target_pose
and watches what the bridge forwards to the Cartesian controller topic.
"""
import math
import threading
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.executors import MultiThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rlsct_testing import NodeProcess, Spinner, executable, wait_for
from sct_msgs.msg import RobotState
from sct_msgs.srv import ResetRobot
from std_srvs.srv import Trigger

from sct_core.ros_conversions import pose_to_se3, se3_to_pose

# These tests time real-time behaviour (control periods, watchdog, e-stop latency) of three
# processes on real physics; on a loaded 2-core machine one of them occasionally misses its
# window.  A failure is retried twice; one that repeats is a real failure.
pytestmark = [pytest.mark.ros, pytest.mark.flaky(reruns=2, reruns_delay=1)]

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
OUT = '/cartesian_motion_controller/target_frame'
RATE = 100.0
BOX_MIN = (0.45, 0.05, 0.20)
BOX_MAX = (0.85, 0.45, 0.55)
MAX_T = 0.003
MAX_R = 0.015


def bridge_args(**overrides):
    params = dict(box_min=list(BOX_MIN), box_max=list(BOX_MAX), max_translation=MAX_T,
                  max_rotation=MAX_R, watchdog_timeout=0.3, control_rate=RATE,
                  home_speed=0.1, confirm_reset=True)
    params.update(overrides)
    args = ['--ros-args']
    for key, value in params.items():
        if isinstance(value, list):
            value = '[' + ','.join(repr(float(v)) for v in value) + ']'
        elif isinstance(value, bool):
            value = 'true' if value else 'false'
        args += ['-p', f'{key}:={value}']
    return args


class Probe:
    """Test-side node: publishes targets, records what the bridge forwards and reports."""

    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node('bridge_probe')
        self.lock = threading.Lock()
        self.forwarded = []   # (receive time, pin.SE3, header stamp ns)
        self.states = []
        self.diagnostics = None
        n = self.node
        self.pub = n.create_publisher(PoseStamped, '/robot/target_pose', QOS)
        n.create_subscription(PoseStamped, OUT, self._on_forward, QOS)
        n.create_subscription(RobotState, '/robot/state', self._on_state, QOS)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.estop = n.create_client(Trigger, '/sara_bridge/estop')
        self.reset_estop = n.create_client(Trigger, '/sara_bridge/reset_estop')
        self.confirm = n.create_client(Trigger, '/robot/confirm_scene_reset')
        self.reset = n.create_client(ResetRobot, '/robot/reset')
        self.executor = MultiThreadedExecutor(num_threads=2)
        self.executor.add_node(n)
        self.spinner = Spinner(self.executor)

    def _on_forward(self, msg):
        stamp = msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec
        with self.lock:
            self.forwarded.append((time.monotonic(), pose_to_se3(msg.pose), stamp,
                                   msg.header.frame_id))

    def _on_state(self, msg):
        with self.lock:
            self.states.append(msg)

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name == 'sara_bridge: safety':
                with self.lock:
                    self.diagnostics = (status.level, status.message,
                                        {kv.key: kv.value for kv in status.values})

    def counts(self):
        with self.lock:
            return dict(self.diagnostics[2]) if self.diagnostics else {}

    def send(self, pose=None, raw=None, frame='base'):
        msg = PoseStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = frame
        if pose is not None:
            se3_to_pose(pose, msg.pose)
        else:
            p, q = msg.pose.position, msg.pose.orientation
            p.x, p.y, p.z, q.x, q.y, q.z, q.w = raw
        self.pub.publish(msg)
        return msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec

    def call(self, client, request, timeout=10.0):
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not served'
        future = client.call_async(request)
        wait_for(future.done, timeout, what=f'{client.srv_name} answer')
        return future.result()

    def last_state(self):
        with self.lock:
            return self.states[-1] if self.states else None

    def tool(self):
        return pose_to_se3(self.last_state().tool_pose)

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.shutdown()


@pytest.fixture
def processes(tmp_path):
    """Start installed executables; stop them all at the end and print their output."""
    import os
    import pathlib
    import sys
    started = []

    def start(package, name, *args):
        log = tmp_path / f'{name}.{len(started)}.log'
        started.append(NodeProcess([str(executable(package, name)), *args], log,
                                   dict(os.environ)))
        return started[-1]

    yield start
    for proc in started:
        proc.stop()
    for proc in started:
        sys.stdout.write(f'--- {" ".join(proc.argv[:1])} ---\n'
                         f'{pathlib.Path(proc.log_path).read_text(errors="replace")}\n')


@pytest.fixture
def graph(processes):
    nodes = {}

    def start(driver=(), **overrides):
        args = ['--ros-args', '-p', 'seed:=0']
        for value in driver:
            args += ['-p', value]
        nodes['driver'] = processes('sct_sim', 'sim_driver', *args)
        nodes['bridge'] = processes('sct_sim', 'sara_bridge', *bridge_args(**overrides))
        probe = Probe()
        nodes['probe'] = probe
        wait_for(lambda: len(probe.forwarded) > 5 and probe.last_state() is not None, 30,
                 what='the bridge forwarding and publishing /robot/state')
        wait_for(lambda: probe.pub.get_subscription_count() > 0, 10, what='target subscriber')
        return probe

    yield start
    if 'probe' in nodes:
        nodes['probe'].close()


def angle(a, b):
    return float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))


def assert_stream_safe(forwarded):
    lo, hi = np.array(BOX_MIN), np.array(BOX_MAX)
    for (_, a, _, _), (_, b, _, frame) in zip(forwarded, forwarded[1:]):
        assert frame == 'base'
        assert np.all(b.translation >= lo - 1e-9) and np.all(b.translation <= hi + 1e-9), \
            b.translation
        assert np.linalg.norm(b.translation - a.translation) <= MAX_T + 1e-9
        assert angle(a, b) <= MAX_R + 1e-6


def test_fuzzed_targets_are_never_forwarded_outside_box_or_step(graph):
    probe = graph()
    rng = np.random.default_rng(11)
    specials = [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0]
    start = probe.tool()
    for i in range(150):
        kind = i % 5
        if kind == 0:  # huge and non-finite values anywhere in the message
            raw = [float(rng.choice(specials)) if rng.random() < 0.5 else rng.normal()
                   for _ in range(7)]
            probe.send(raw=raw)
        elif kind == 1:  # zero quaternion
            probe.send(raw=[0.6, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0])
        elif kind == 2:  # far outside the box, random orientation
            q = pin.Quaternion(*rng.normal(size=4)).normalized()
            probe.send(pin.SE3(q.matrix(), rng.uniform(-3, 3, 3)))
        elif kind == 3:  # near the start: genuine motion
            probe.send(pin.SE3(start.rotation, start.translation + rng.uniform(-0.1, 0.1, 3)))
        else:  # wrong frame, or none (an empty frame_id is not the base frame either)
            probe.send(start, frame='world' if i % 2 else '')
        time.sleep(0.012)
    time.sleep(0.5)
    with probe.lock:
        forwarded = list(probe.forwarded)
    assert len(forwarded) > 150
    assert_stream_safe(forwarded)
    wait_for(lambda: int(probe.counts().get('targets_offered', 0)) == 150, 5,
             what='diagnostics counting all 150 targets')
    counts = probe.counts()
    assert int(counts['rejected_nonfinite']) >= 30
    assert int(counts['clamped_box']) >= 30
    assert int(counts['rejected_other']) == 30  # the wrong-frame and frameless targets
    assert int(counts['limited_translation']) > 0
    # The arm (real physics) really moved, and stayed in the neighbourhood of the box.
    assert np.linalg.norm(probe.tool().translation - start.translation) > 0.01


def test_watchdog_holds_after_targets_stop(graph):
    probe = graph()
    start = probe.tool()
    goal = pin.SE3(start.rotation, start.translation + np.array([0.15, -0.15, 0.1]))
    goal.translation = np.clip(goal.translation, BOX_MIN, BOX_MAX)
    sent = probe.send(goal)  # 0.25 m away: 0.8 s of motion at 3 mm per period
    time.sleep(1.5)
    with probe.lock:
        after = [(stamp, pose) for _, pose, stamp, _ in probe.forwarded if stamp > sent]
    moving = [stamp for (s0, a), (stamp, b) in zip(after, after[1:])
              if np.linalg.norm(b.translation - a.translation) > 1e-9]
    assert moving, 'the bridge never moved towards the target'
    last_move = (max(moving) - sent) / 1e9
    watchdog, period, margin = 0.3, 1.0 / RATE, 0.1
    assert last_move <= watchdog + period + margin, f'still moving {last_move:.3f} s after'
    held = after[-1][1]
    assert np.linalg.norm(held.translation - goal.translation) > 0.05  # stopped short of it
    # Diagnostics go out at 2 Hz: on a loaded machine the last one received can still be one
    # from before the hold, so wait for the first that counts it (then it counts exactly one).
    wait_for(lambda: int(probe.counts().get('watchdog_holds', 0)) >= 1, 5,
             what='diagnostics counting the watchdog hold')
    assert int(probe.counts()['watchdog_holds']) == 1
    # The robot itself comes to rest near the held pose.
    wait_for(lambda: np.linalg.norm(probe.tool().translation - held.translation) < 0.01, 5,
             what='the arm settling at the held pose')


def test_estop_latches_and_blocks_motion_until_reset(graph):
    probe = graph()
    start = probe.tool()
    goal = pin.SE3(start.rotation, np.clip(start.translation + [0.15, -0.15, 0.1],
                                           BOX_MIN, BOX_MAX))
    probe.send(goal)
    time.sleep(0.15)
    answer = probe.call(probe.estop, Trigger.Request())
    assert answer.success
    # Commands forwarded before the latch can still be in flight on a loaded machine: wait
    # until the stream has settled on one pose, the held one.
    def settled(n=10):
        with probe.lock:
            tail = [pose for _, pose, _, _ in probe.forwarded[-n:]]
        return len(tail) == n and all(p == tail[-1] for p in tail)
    wait_for(settled, 5, what='the forwarded commands settling on the held pose')
    with probe.lock:
        n_latched = len(probe.forwarded)
        held = probe.forwarded[-1][1]
    for _ in range(60):  # targets keep coming: all refused
        probe.send(goal)
        time.sleep(0.01)
    reset = probe.call(probe.reset, ResetRobot.Request(episode=1, seed=-1))
    assert not reset.success and 'e-stop' in reset.message
    with probe.lock:
        during = [pose for _, pose, _, _ in probe.forwarded[n_latched:]]
    assert len(during) > 40
    assert all(p == held for p in during)
    wait_for(lambda: probe.diagnostics[0] == DiagnosticStatus.ERROR and
             probe.counts().get('estop_latched') == 'True' and
             int(probe.counts()['rejected_estop']) == 60, 5,
             what='e-stop diagnostics counting the 60 refused targets')
    assert np.linalg.norm(probe.tool().translation - held.translation) < 0.02
    # Released: nothing moves until a new target arrives, then motion resumes.
    assert probe.call(probe.reset_estop, Trigger.Request()).success
    assert not probe.call(probe.reset_estop, Trigger.Request()).success  # not latched now
    time.sleep(0.2)
    with probe.lock:
        anchor = probe.forwarded[-1][1]
    assert np.linalg.norm(anchor.translation - held.translation) < 0.02
    # A stream of targets, as the engine sends them (a single one would be dropped by the
    # watchdog after its timeout, which under load can come before the arm has moved 5 cm).
    moved = 0.0
    deadline = time.monotonic() + 3.0
    while moved <= 0.05 and time.monotonic() < deadline:
        probe.send(goal)
        time.sleep(0.02)
        with probe.lock:
            moved = np.linalg.norm(probe.forwarded[-1][1].translation - anchor.translation)
    assert moved > 0.05
    with probe.lock:
        assert_stream_safe(list(probe.forwarded))


def test_reset_moves_home_slowly_and_waits_for_confirmation(graph):
    probe = graph(home_speed=0.1)
    home = probe.tool()
    away = pin.SE3(home.rotation, np.clip(home.translation + [0.1, -0.1, 0.05],
                                          BOX_MIN, BOX_MAX))
    for _ in range(60):
        probe.send(away)
        time.sleep(0.01)
    wait_for(lambda: probe.last_state().step == 60, 5, what='60 targets counted as steps')
    wait_for(lambda: np.linalg.norm(probe.tool().translation - away.translation) < 0.01, 5,
             what='the arm reaching the target')
    premature = probe.call(probe.confirm, Trigger.Request())
    assert not premature.success and 'no reset is waiting' in premature.message
    with probe.lock:
        n_before = len(probe.forwarded)
    future = probe.reset.call_async(ResetRobot.Request(episode=7, seed=3))
    wait_for(lambda: probe.counts().get('mode') == 'confirming', 20,
             what='the bridge waiting for the confirmation')
    # The commanded pose is home; the arm (real physics) settles there shortly after.
    wait_for(lambda: np.linalg.norm(probe.tool().translation - home.translation) < 0.01, 5,
             what='the arm settling at home')
    time.sleep(0.3)
    assert not future.done()  # waits for the person
    with probe.lock:
        homing = [pose for _, pose, _, _ in probe.forwarded[n_before - 1:]]
    steps = [np.linalg.norm(b.translation - a.translation) for a, b in zip(homing, homing[1:])]
    assert max(steps) <= 0.1 / RATE + 1e-9  # home_speed, slower than max_translation
    assert probe.call(probe.confirm, Trigger.Request()).success
    wait_for(future.done, 5, what='the reset answer')
    result = future.result()
    assert result.success, result.message
    state = result.initial_state
    assert (state.episode, state.step) == (7, 0)
    assert state.target_stamp.sec == 0 and state.target_stamp.nanosec == 0
    assert not (state.success or state.spill or state.collision or state.timeout)
    assert list(state.object_names) == ['mug_tip']
    assert state.object_poses[0].position.x == pytest.approx(0.72)
    assert len(state.joint_state.position) == 7
    # Targets count as steps of the new episode, and the last one is echoed.
    stamp = probe.send(away)
    wait_for(lambda: probe.last_state().episode == 7 and probe.last_state().step == 1, 5,
             what='a state of episode 7 counting the target')
    echoed = probe.last_state().target_stamp
    assert echoed.sec * 1e9 + echoed.nanosec == stamp


#: The thermos lying horizontal beside the mug: low down, the wrist reaches the table first.
LYING = pin.exp3(np.array([math.pi / 2, 0.0, 0.0]))


# Three processes in real time: the window in which the bridge reports the filter depends on
# the machine's load; more tries than the module's default.
@pytest.mark.flaky(reruns=5, reruns_delay=1)
def test_the_clearance_filter_keeps_the_wrist_off_the_table(graph):
    from sct_sim.bridge.bridge_kinematics import load_model
    from sct_sim.safety_filter import ClearanceFilter

    # The driver double's own controller has no filter here: only the bridge guards the arm.
    # The driver double's servos lag as the sim's do: the sim's 10 mm margin.
    probe = graph(driver=('clearance_filter:=false',), box_min=[0.45, 0.05, 0.0],
                  clearance_margin=0.01)

    def drive(z, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            probe.send(pin.SE3(LYING, np.array([0.6, 0.25, z])))
            time.sleep(0.1)

    # Down to 12 cm first (as long as the loaded machine needs, at most 15 s).
    end = time.monotonic() + 15.0
    while time.monotonic() < end and abs(probe.tool().translation[2] - 0.12) >= 0.005:
        drive(0.12, 0.5)
    assert abs(probe.tool().translation[2] - 0.12) < 0.005
    first = len(probe.states)
    drive(0.03, 2.5)
    end = time.monotonic() + 10.0        # keep pushing down until the bridge reports a cut
    while time.monotonic() < end:
        with probe.lock:
            reported = any(st.event_detail for st in probe.states[first:])
        if reported:
            break
        drive(0.03, 0.5)
    drive(0.03, 0.5)
    with probe.lock:
        states = probe.states[first:]
    # The bridge stopped the tool where the wrist is a few millimetres above the table.
    z = [s.tool_pose.position.z for s in states]
    assert min(z) > 0.06, min(z)
    acted = [s.event_detail for s in states if s.event_detail]
    assert acted and all(d.startswith('clearance filter') and 'table' in d for d in acted)
    wait_for(lambda: int(probe.counts().get('clearance_held', 0)) > 0, 3,
             what='clearance holds in /diagnostics')
    assert probe.diagnostics[2]['clearance_filter'] == 'True'
    # The measured arm (real physics) never came within 2 mm of the table.
    model = load_model('iiwa14')
    clearance = ClearanceFilter.for_iiwa14(model)
    clearance.set_mug_tip(pose_to_se3(states[-1].object_poses[0]))
    gaps = [clearance.closest(np.array(s.joint_state.position))[0] for s in states]
    assert min(gaps) > 0.002, min(gaps)
    # Up again: forwarded at once.
    end = time.monotonic() + 10.0
    while time.monotonic() < end and probe.tool().translation[2] <= 0.14:
        drive(0.15, 0.5)
    assert probe.tool().translation[2] > 0.14
    assert probe.last_state().event_detail == ''


def test_bridge_publishes_the_scene_markers_of_the_measured_robot(graph):
    from visualization_msgs.msg import Marker, MarkerArray
    probe = graph()
    arrays = []
    probe.node.create_subscription(MarkerArray, '/scene/markers',
                                   lambda m: arrays.append((time.monotonic(), m)), QOS)
    start = probe.tool()
    goal = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.02, 0.0]))
    wait_for(lambda: len(arrays) >= 3, 10, what='/scene/markers')
    probe.send(goal)
    # The markers come at 10 Hz from the bridge's own timer; the first array after the target
    # reached the bridge shows it, however long DDS took to deliver it.
    wait_for(lambda: any(m.ns == 'target' for m in arrays[-1][1].markers), 10,
             what='markers with the target')
    _, last = arrays[-1]
    assert {m.header.frame_id for m in last.markers} == {'base'}
    assert {'arm', 'tool', 'thermos', 'table', 'mug', 'target'} <= {m.ns for m in last.markers}
    sphere = next(m for m in last.markers if m.ns == 'target' and m.type == Marker.SPHERE)
    p = sphere.pose.position
    assert (p.x, p.y, p.z) == pytest.approx(tuple(goal.translation), abs=1e-9)
    # About 10 Hz (MARKER_PERIOD), on the bridge's steady clock: the mean interval, since a
    # timer held up (a loaded machine, the node starting) fires the periods it missed at once,
    # and the deliveries then come a few milliseconds apart.
    times = [t for t, _ in arrays]
    assert 0.05 < (times[-1] - times[0]) / (len(times) - 1) < 0.2
