"""Benchmark: how many messages per second the bag recorder keeps, and how many it loses.

A publisher node in this process sends the five graph topics (/sct/action, /robot/target_pose,
/robot/state, /sct/status, /sct/episode_outcome) with graph-shaped messages
(sct_learner.bags.synthetic, pre-serialized, published as CDR bytes) to the installed recorder
(`ros2 run sct_learner record`, its own process).  Publishers are reliable, keep-last 1000,
like the recorder's subscriptions.

* paced: for each rate, messages are sent at that rate for --seconds; the recorder is then
  stopped (SIGINT) and its bag counted: sent, recorded, lost, and the recording rate.
* flood: --flood messages are sent as fast as this process can; the figure is the rate at
  which the recorder wrote them (messages / span of their receive stamps) and the loss.

* graph: when sct_engine and the sim are installed, the real lock-step graph (engine, sim,
  recorder) is driven by a scripted client as fast as it answers (random actions, no
  learning) for --graph-steps steps; the figures are the graph's steps/s and messages/s and
  what the recorder lost of them.

Run with `make bench-record` (or `python bench/bench_record.py` after `source tools/env.sh`).
The machine's cores are shared by the publisher and the recorder, so the figures are a floor.
"""
import argparse
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
RECORD = ROOT / 'ros2_ws' / 'install' / 'sct_learner' / 'lib' / 'sct_learner' / 'record'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rates', type=float, nargs='*', default=[2000, 5000, 10000, 20000],
                        help='paced publishing rates, messages per second')
    parser.add_argument('--seconds', type=float, default=2.0, help='seconds per paced rate')
    parser.add_argument('--flood', type=int, default=30000, help='messages in the flood')
    parser.add_argument('--executor', default='events', choices=('events', 'single'))
    parser.add_argument('--graph-steps', type=int, default=600,
                        help='steps of the lock-step graph run (0: skip it)')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from sct_learner.bags import GRAPH_TOPICS, iter_messages
    from sct_learner.bags.record_node import message_class
    from sct_learner.bags.synthetic import SyntheticParams, synthetic_run, to_cdr

    if not RECORD.exists():
        sys.exit(f'{RECORD} missing: run make setup')
    stream = [(m.topic, to_cdr(m)) for m in synthetic_run(
        np.random.default_rng(0), SyntheticParams(episodes=200, max_steps=40))]
    mean_bytes = sum(len(b) for _, b in stream) / len(stream)

    rclpy.init()
    node = rclpy.create_node('bench_record_publisher')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    pubs = {t: node.create_publisher(message_class(ty), t, qos) for t, ty in GRAPH_TOPICS.items()}
    tmp = pathlib.Path(tempfile.mkdtemp(prefix='bench_record_'))

    def run(label, count, rate):
        bag = tmp / label
        rec = subprocess.Popen([str(RECORD), '-o', str(bag), '--executor', args.executor],
                               start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while not all(p.get_subscription_count() for p in pubs.values()):
            if time.monotonic() > deadline or rec.poll() is not None:
                sys.exit('the recorder did not subscribe')
            time.sleep(0.05)
        messages = [stream[i % len(stream)] for i in range(count)]
        start = time.perf_counter()
        for i, (topic, data) in enumerate(messages):
            if rate:
                due = start + i / rate
                while time.perf_counter() < due:
                    pass
            pubs[topic].publish(data)
        sent_s = time.perf_counter() - start
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=30))
        os.killpg(rec.pid, signal.SIGINT)
        rec.wait(60)
        stamps = [m.stamp_ns for m in iter_messages(bag)]
        span = (stamps[-1] - stamps[0]) * 1e-9 if len(stamps) > 1 else float('nan')
        print(f'{label:>14}: sent {count:6d} at {count / sent_s:8.0f} msg/s, recorded '
              f'{len(stamps):6d} ({len(stamps) / span:8.0f} msg/s, '
              f'{len(stamps) * mean_bytes / span / 1e6:5.1f} MB/s), lost {count - len(stamps)}',
              flush=True)
        return count - len(stamps)

    print(f'recorder executor: {args.executor}; mean message {mean_bytes:.0f} B; '
          f'{os.cpu_count()} CPU cores shared by publisher and recorder', flush=True)
    for rate in args.rates:
        run(f'paced {rate:.0f}/s', int(rate * args.seconds), rate)
    if args.flood:
        run('flood', args.flood, 0.0)
    node.destroy_node()
    rclpy.shutdown()
    if args.graph_steps:
        graph(tmp / 'graph', args.graph_steps, args.executor)


def graph(bag, steps, executor_kind):
    """The real lock-step graph at full speed, recorded; prints its rate and the losses."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sct_msgs.msg import SctAction, SctStatus
    from sct_msgs.srv import ResetEpisode

    from sct_learner.bags import iter_decoded, topic_counts

    install = ROOT / 'ros2_ws' / 'install'
    exes = [install / 'sct_core/lib/sct_core/sct_engine', install / 'sct_sim/lib/sct_sim/sim']
    if not all(e.exists() for e in exes):
        print('graph: sct_engine or sim not installed; skipped')
        return
    procs = [subprocess.Popen([str(exes[0]), '--ros-args', '-p', 'template:=pouring'],
                              start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT),
             subprocess.Popen([str(exes[1]), '--ros-args', '-p', 'mode:=lockstep'],
                              start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT),
             subprocess.Popen([str(RECORD), '-o', str(bag), '--executor', executor_kind],
                              start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT)]
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    rclpy.init()
    node = rclpy.create_node('bench_record_client')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    statuses = {}
    node.create_subscription(SctStatus, '/sct/status',
                             lambda m: statuses.setdefault((m.episode, m.step), m), qos)
    pub = node.create_publisher(SctAction, '/sct/action', qos)
    reset = node.create_client(ResetEpisode, '/sct/reset_episode')
    rng = np.random.default_rng(0)
    try:
        if not reset.wait_for_service(timeout_sec=60):
            sys.exit('graph: /sct/reset_episode not served')
        time.sleep(3.0)  # discovery between the engine, the sim and the recorder
        done, episode, start = 0, 0, time.perf_counter()
        while done < steps:
            episode += 1
            future = reset.call_async(ResetEpisode.Request(episode=episode, seed=episode))
            ex.spin_until_future_complete(future, timeout_sec=60)
            for step in range(100000):
                pub.publish(SctAction(episode=episode, step=step,
                                      action=[float(a) for a in rng.uniform(-1, 1, 3)]))
                deadline = time.monotonic() + 30
                while (episode, step) not in statuses and time.monotonic() < deadline:
                    ex.spin_once(timeout_sec=0.01)
                status = statuses.get((episode, step))
                if status is None:
                    sys.exit(f'graph: no status for episode {episode} step {step}')
                done += 1
                if status.terminated or status.truncated or done >= steps:
                    break
        elapsed = time.perf_counter() - start
        for _ in range(50):
            ex.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGINT)
            p.wait(30)
    counts = topic_counts(bag)
    recorded_steps = sum(1 for _, _, m in iter_decoded(bag, ['/sct/status']))
    total = sum(counts.values())
    print(f'{"graph":>14}: {done} lock-step steps in {elapsed:.1f} s = {done / elapsed:.0f} '
          f'steps/s, {total / elapsed:.0f} msg/s recorded; statuses recorded {recorded_steps} '
          f'of {len(statuses)} received, actions {counts.get("/sct/action", 0)} of {done} sent, '
          f'lost {len(statuses) - recorded_steps + done - counts.get("/sct/action", 0)}')


if __name__ == '__main__':
    main()
