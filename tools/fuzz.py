"""Fuzz the real nodes: bad action streams through sct_engine + sim, bad targets into sara_bridge.

    python tools/fuzz.py --episodes 40 --bridge-targets 2000      # or: make fuzz

Engine + sim (lock-step): hypothesis generates each episode's message stream: actions inside
and outside [-1, 1], NaN, inf, huge values and wrong lengths sent with the right ids, and junk
around them that must never be applied: stale and duplicate steps, steps ahead, other
episodes' ids and bursts while a step is in progress.  Every target the engine publishes is
checked against the template's declared limits: the active constraints of the state that
planned it (workspace box, table and mug clearances, upright, tilt bounds, ...) and the step
limit from the measured pose it was planned from.  Every message must be applied (answered by
one status) or counted in the engine's messages_dropped.

Bridge (sara_bridge + sim_driver): a stream of targets (NaN, inf, huge, zero quaternions,
far outside the box, wrong or no frame, genuine motion) at about the control rate; every
forwarded command must lie in the workspace box and within the per-period limits of the
previous one, and every target must be counted in the bridge's diagnostics.

Prints the steps fuzzed and the violations found, and exits 1 if there was any.  Needs
`source tools/env.sh`, a ROS_DOMAIN_ID of its own and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
import tempfile
import threading
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from rlsct_testing import NodeProcess, Spinner, executable, wait_for  # noqa: E402

TOL_M = 1e-6      # targets travel as float64 positions and normalised quaternions
TOL_RAD = 1e-6
ENGINE_MAX_STEPS = 60


# ---------------------------------------------------------------------------- checks (no ROS)
def target_violations(template, state_name, target, scene, planned_from, exceptions=None):
    """Why `target`, planned in `state_name` from the measured pose `planned_from`, breaks the
    template's declared limits (empty list: it does not).  Steps beyond the step limit that
    the documented exception allows are appended to `exceptions` as (mm, deg)."""
    import pinocchio as pin
    out = []
    state = template.states[state_name]
    for name, v in state.violations(target, scene).items():
        if name == 'pour_ceiling' and v > TOL_M:
            # The ceiling yields to the lifts after it (sct_core README): allowed only as high
            # as a lift needs, so slightly lower a lift must be violated.
            lower = pin.SE3(target.rotation, target.translation - (0.0, 0.0, 1e-4))
            if max(c.violation(lower, scene) for c in state.constraints if c.primitive.lift) > 0:
                continue
        if v > (TOL_RAD if name in ('upright', 'tilt_with_distance', 'tilt_bound') else TOL_M):
            out.append(f'{state_name}: {name} violated by {v:.3g}')
    limit = template.step_limit
    if limit is not None and planned_from is not None:
        move = float(np.linalg.norm(target.translation - planned_from.translation))
        turn = float(np.linalg.norm(pin.log3(planned_from.rotation.T @ target.rotation)))
        if move > limit[0] + TOL_M or turn > limit[1] + TOL_RAD:
            # Documented exception (sct_core README, step_limit): when the measured pose itself
            # violates a constraint, the zero action's constrained target is used.
            measured_bad = max(state.violations(planned_from, scene).values(), default=0.0)
            if measured_bad > TOL_M and exceptions is not None:
                exceptions.append((move * 1000, math.degrees(turn)))
            if measured_bad <= TOL_M:
                out.append(f'{state_name}: step of {move * 1000:.1f} mm / '
                           f'{math.degrees(turn):.1f} deg beyond the step limit from a pose '
                           'that meets every constraint')
    return out


def command_violations(previous, command, box_min, box_max, max_t, max_r):
    """Why a forwarded bridge command breaks the box or the per-period limits."""
    import pinocchio as pin
    out = []
    p = command.translation
    if np.any(p < np.asarray(box_min) - 1e-9) or np.any(p > np.asarray(box_max) + 1e-9):
        out.append(f'command {p.round(4).tolist()} outside the box')
    if previous is not None:
        move = float(np.linalg.norm(p - previous.translation))
        turn = float(np.linalg.norm(pin.log3(previous.rotation.T @ command.rotation)))
        if move > max_t + 1e-9 or turn > max_r + 1e-6:
            out.append(f'command moved {move * 1000:.2f} mm / {turn:.4f} rad in one period')
    return out


# ---------------------------------------------------------------------------- engine + sim
def episode_strategy(n_inputs):
    """hypothesis strategy of one episode's stream: a list of (kind, payload)."""
    from hypothesis import strategies as st
    unit = st.floats(-1.0, 1.0, allow_nan=False)
    wide = st.floats(-1e300, 1e300, allow_nan=False)
    good = st.one_of(st.tuples(*[unit] * n_inputs), st.tuples(*[st.sampled_from(
        [-1.0, 1.0])] * n_inputs), st.tuples(*[st.floats(-3.0, 3.0)] * n_inputs))
    bad = st.one_of(
        st.tuples(*[st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.5])]
                  * n_inputs),
        st.lists(unit, max_size=n_inputs + 3).filter(lambda v: len(v) != n_inputs),
        st.tuples(*[wide] * n_inputs))
    junk = st.lists(st.sampled_from(['stale', 'duplicate', 'ahead', 'foreign', 'burst']),
                    max_size=4)
    step = st.tuples(st.one_of(good, bad), junk, junk)
    return st.lists(step, min_size=ENGINE_MAX_STEPS // 2, max_size=ENGINE_MAX_STEPS + 5)


class EngineProbe:
    """The learner's side of the graph, in this process: sends streams, watches everything."""

    def __init__(self):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sct_msgs.msg import RobotState, SctAction, SctStatus
        from sct_msgs.srv import ResetEpisode
        self.rclpy = rclpy
        self.SctAction, self.ResetEpisode = SctAction, ResetEpisode
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('fuzzer', context=self.ctx)
        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                              reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.arrived = threading.Condition(self.lock)
        self.targets, self.statuses, self.state = [], {}, None
        self.pub = self.node.create_publisher(SctAction, '/sct/action', keep_all)
        self.node.create_subscription(PoseStamped, '/robot/target_pose', self._on_target,
                                      keep_all)
        self.node.create_subscription(SctStatus, '/sct/status', self._on_status, keep_all)
        self.node.create_subscription(RobotState, '/robot/state', self._on_state, keep_all)
        self.reset_client = self.node.create_client(ResetEpisode, '/sct/reset_episode')
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def _on_target(self, msg):
        from sct_core.ros_conversions import pose_to_se3
        with self.lock:
            self.targets.append((msg.header.stamp, pose_to_se3(msg.pose),
                                 self.state))

    def _on_status(self, msg):
        with self.lock:
            self.statuses[(msg.episode, msg.step)] = msg
            self.arrived.notify_all()

    def wait_status(self, key, timeout=30.0):
        with self.lock:
            if not self.arrived.wait_for(lambda: key in self.statuses, timeout):
                raise AssertionError(f'timed out after {timeout} s waiting for status of {key}')
            return self.statuses[key]

    def _on_state(self, msg):
        with self.lock:
            self.state = msg

    def reset(self, episode, seed):
        assert self.reset_client.wait_for_service(timeout_sec=20), '/sct/reset_episode'
        future = self.reset_client.call_async(self.ResetEpisode.Request(episode=episode,
                                                                         seed=seed))
        wait_for(future.done, 30, what=f'reset of episode {episode}')
        response = future.result()
        assert response.success, response.message
        return response.initial_status

    def send(self, episode, step, values):
        self.pub.publish(self.SctAction(episode=episode, step=step,
                                        action=[float(v) for v in values]))

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


def fuzz_engine(episodes: int, seed: int, log_dir: str, report, progress_every=100) -> dict:
    """Run `episodes` hypothesis-generated episodes through sct_engine + sim."""
    from hypothesis import HealthCheck, Phase, given, settings
    from sct_core.engine_node import scene_from_state
    from sct_core.loader import load_template
    from sct_core.ros_conversions import pose_to_se3
    from sct_msgs.msg import EpisodeOutcome

    COLLISION = EpisodeOutcome.OUTCOME_COLLISION
    template = load_template('pouring')
    env = dict(os.environ)
    procs = [NodeProcess([str(executable('sct_core', 'sct_engine')), '--ros-args', '-p',
                          f'max_steps:={ENGINE_MAX_STEPS}'], f'{log_dir}/engine.log', env),
             NodeProcess([str(executable('sct_sim', 'sim')), '--ros-args', '-p',
                          'mode:=lockstep', '-p', f'seed:={seed}'], f'{log_dir}/sim.log', env)]
    probe = EngineProbe()
    totals = {'steps': 0, 'targets': 0, 'junk': 0, 'violations': [], 'episodes': 0,
              'collisions': 0, 'exceptions': []}
    episode_ids = iter(range(1, 10 ** 9))
    junk_ids = {'stale': -1, 'duplicate': 0, 'ahead': 2, 'foreign': 0, 'burst': 0}

    def run_episode(stream):
        episode = next(episode_ids)
        first = probe.reset(episode, seed * 1000 + episode)
        with probe.lock:
            probe.targets.clear()
        dropped0 = first.messages_dropped
        junk = 0
        ended = False
        for step, (values, before, after) in enumerate(stream):
            def send_junk(kinds):
                nonlocal junk
                for kind in kinds:
                    if kind == 'foreign':
                        probe.send(episode + 10 ** 6, step, values)
                    elif kind == 'burst':
                        for _ in range(5):
                            probe.send(episode, max(step - 1, 0) if step else 10 ** 6, values)
                        junk += 4
                    elif kind == 'stale' and step == 0:
                        probe.send(episode, 10 ** 6, values)
                    else:
                        probe.send(episode, step + junk_ids[kind], values)
                    junk += 1
            if ended:
                probe.send(episode, step, values)  # after the end: must be dropped
                junk += 1
                continue
            send_junk(k for k in before if not (k == 'duplicate'))
            probe.send(episode, step, values)
            send_junk(after)
            status = probe.wait_status((episode, step))
            totals['steps'] += 1
            ended = status.terminated or status.truncated
            totals['collisions'] += int(status.outcome == COLLISION)
        # Every message was processed once the next reset is answered (same executor order).
        time.sleep(0.2)
        with probe.lock:
            targets = list(probe.targets)
        answered = sum(1 for s in range(len(stream)) if (episode, s) in probe.statuses)
        totals['episodes'] += 1
        totals['targets'] += len(targets)
        totals['junk'] += junk
        for i, (stamp, target, state) in enumerate(targets):
            status = probe.statuses.get((episode, i))
            if status is None or state is None:
                totals['violations'].append(f'episode {episode} target {i}: no '
                                            f'{"status" if status is None else "state"}')
                continue
            scene = scene_from_state(state)
            for why in target_violations(template, status.previous_state, target, scene,
                                         pose_to_se3(state.tool_pose), totals['exceptions']):
                totals['violations'].append(f'episode {episode} step {i}: {why}')
        if len(targets) != answered:
            totals['violations'].append(f'episode {episode}: {len(targets)} targets for '
                                        f'{answered} answered steps')
        return episode, dropped0, junk

    pending = []

    @settings(max_examples=episodes, deadline=None, derandomize=True, database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(episode_strategy(template.n_inputs))
    def property_(stream):
        pending.append(run_episode(stream))
        if len(pending) % progress_every == 0:
            print(f'  ... {len(pending)} episodes, {totals["steps"]} steps, '
                  f'{len(totals["violations"])} violations', file=sys.stderr, flush=True)

    try:
        wait_for(lambda: probe.reset_client.service_is_ready(), 60, what='sct_engine')
        n = probe.node
        wait_for(lambda: n.count_publishers('/sct/status') and n.count_publishers(
            '/robot/target_pose') and n.count_publishers('/robot/state') and
            probe.pub.get_subscription_count(), 30, what='the graph matching the fuzzer')
        property_()
        # Accounting: all junk of all episodes dropped and counted, nothing else dropped.
        last = probe.reset(next(episode_ids), 0)
        first_dropped = pending[0][1] if pending else last.messages_dropped
        counted = last.messages_dropped - first_dropped
        expected = sum(j for _, _, j in pending)
        totals['dropped_counted'] = counted
        if counted != expected:
            totals['violations'].append(f'{expected} messages should have been dropped, '
                                        f'{counted} counted in messages_dropped')
    finally:
        probe.close()
        for p in procs:
            code = p.stop()
            if code != 0:
                totals['violations'].append(f'{p.argv[0]} exited {code} on SIGINT; its last '
                                            f'output: {p.output()[-1500:]}')
    report(f'engine+sim: {totals["steps"]} steps fuzzed in {totals["episodes"]} episodes, '
           f'{totals["targets"]} targets checked, {totals["junk"]} junk messages '
           f'({totals.get("dropped_counted", 0)} counted as dropped), '
           f'{totals["collisions"]} collisions reported by the sim, '
           f'{len(totals["exceptions"])} steps beyond the step limit from a measured pose that '
           f'violated a constraint (largest '
           f'{max((e[0] for e in totals["exceptions"]), default=0):.1f} mm), '
           f'{len(totals["violations"])} violations')
    return totals


# ---------------------------------------------------------------------------- bridge
def fuzz_bridge(n_targets: int, seed: int, log_dir: str, report) -> dict:
    import pinocchio as pin
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sct_core.ros_conversions import pose_to_se3, se3_to_pose
    from sct_msgs.msg import RobotState
    from sct_sim.bridge.bridge_safety import SafetyParams

    limits = SafetyParams()
    env = dict(os.environ)
    procs = [NodeProcess([str(executable('sct_sim', 'sim_driver')), '--ros-args', '-p',
                          f'seed:={seed}'], f'{log_dir}/driver.log', env),
             NodeProcess([str(executable('sct_sim', 'sara_bridge'))], f'{log_dir}/bridge.log',
                         env)]
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bridge_fuzzer', context=ctx)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    lock = threading.Lock()
    seen = {'commands': [], 'state': None, 'diag': {}}

    def on_command(msg):
        with lock:
            seen['commands'].append((msg.header.frame_id, pose_to_se3(msg.pose)))

    def on_state(msg):
        with lock:
            seen['state'] = msg

    def on_diag(msg):
        for status in msg.status:
            if status.name == 'sara_bridge: safety':
                with lock:
                    seen['diag'] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(PoseStamped, '/cartesian_motion_controller/target_frame',
                             on_command, qos)
    node.create_subscription(RobotState, '/robot/state', on_state, qos)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos)
    pub = node.create_publisher(PoseStamped, '/robot/target_pose', qos)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = Spinner(executor)
    rng = np.random.default_rng(seed)
    totals = {'targets': 0, 'commands': 0, 'violations': []}
    specials = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e200, 0.0]
    try:
        wait_for(lambda: seen['state'] is not None and len(seen['commands']) > 5, 60,
                 what='the bridge forwarding')
        wait_for(lambda: pub.get_subscription_count() > 0, 20, what='the bridge subscribing')
        start = pose_to_se3(seen['state'].tool_pose)
        for i in range(n_targets):
            msg = PoseStamped()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'base'
            kind = rng.integers(6)
            if kind == 0:
                p, q = msg.pose.position, msg.pose.orientation
                raw = [float(rng.choice(specials)) if rng.random() < 0.5 else rng.normal()
                       for _ in range(7)]
                p.x, p.y, p.z, q.x, q.y, q.z, q.w = raw
            elif kind == 1:
                q = pin.Quaternion(*rng.normal(size=4)).normalized()
                se3_to_pose(pin.SE3(q.matrix(), rng.uniform(-3, 3, 3)), msg.pose)
            elif kind == 2:
                msg.header.frame_id = str(rng.choice(['world', '', 'base_link']))
                se3_to_pose(start, msg.pose)
            else:
                axis = rng.normal(size=3)
                rot = start.rotation @ pin.exp3(axis / np.linalg.norm(axis) * rng.uniform(0, 0.3))
                se3_to_pose(pin.SE3(rot, start.translation + rng.uniform(-0.15, 0.15, 3)),
                            msg.pose)
            pub.publish(msg)
            totals['targets'] += 1
            time.sleep(0.008)
        time.sleep(1.0)
        try:
            wait_for(lambda: int(seen['diag'].get('targets_offered', -1)) == n_targets, 10,
                     what='the count')
        except AssertionError:
            raise AssertionError(f'the bridge counted {seen["diag"].get("targets_offered")} of '
                                 f'{n_targets} targets') from None
    except AssertionError as exc:
        totals['violations'].append(str(exc))
    finally:
        with lock:
            commands = list(seen['commands'])
        spinner.stop()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        for p in procs:
            code = p.stop()
            if code != 0:
                totals['violations'].append(f'{p.argv[0]} exited {code} on SIGINT; its last '
                                            f'output: {p.output()[-1500:]}')
    previous = None
    for frame, command in commands:
        if frame != 'base':
            totals['violations'].append(f'command in frame {frame!r}')
        totals['violations'] += command_violations(previous, command, limits.box_min,
                                                   limits.box_max, limits.max_translation,
                                                   limits.max_rotation)
        previous = command
    totals['commands'] = len(commands)
    report(f'bridge: {totals["targets"]} targets fuzzed, {totals["commands"]} forwarded '
           f'commands checked, {len(totals["violations"])} violations')
    return totals


def main(argv=None):
    p = argparse.ArgumentParser(prog='python tools/fuzz.py', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--episodes', type=int, default=40, help='engine + sim episodes')
    p.add_argument('--bridge-targets', type=int, default=2000)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--show', type=int, default=20, help='violations to print')
    args = p.parse_args(argv)
    violations = []
    with tempfile.TemporaryDirectory() as logs:
        if args.episodes:
            violations += fuzz_engine(args.episodes, args.seed, logs, print)['violations']
        if args.bridge_targets:
            violations += fuzz_bridge(args.bridge_targets, args.seed, logs,
                                      print)['violations']
    for v in violations[:args.show]:
        print('  ' + v)
    print(f'violations: {len(violations)}')
    return 1 if violations else 0


if __name__ == '__main__':
    sys.exit(main())
