"""Minimal reproduction: a node spun by rclpy's EventsExecutor.spin() does not answer.

    source tools/env.sh; export ROS_DOMAIN_ID=<free domain>
    python bench/repro/events_executor_spin.py echo spin &      # EventsExecutor.spin()
    python bench/repro/events_executor_spin.py ping             # times out after 20 s
    python bench/repro/events_executor_spin.py echo spin_once & # spin_once(0.1) in a loop
    python bench/repro/events_executor_spin.py ping             # prints the round trip

The echo node republishes every SctAction of /ping on /pong.  Seen with rclpy 7.1.6 (Jazzy
wheels, Fast DDS): with spin() the echo never answers and uses about half a core; with
spin_once in a loop it answers.  The sim's /robot/reset had the same symptom.
"""
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sct_msgs.msg import SctAction

role = sys.argv[1]
rclpy.init()
node = rclpy.create_node('repro_' + role)
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
executor = EventsExecutor()
executor.add_node(node)
if role == 'echo':
    pub = node.create_publisher(SctAction, '/pong', qos)
    node.create_subscription(SctAction, '/ping', pub.publish, qos)
    try:
        if sys.argv[2] == 'spin':
            executor.spin()
        else:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
else:
    pub = node.create_publisher(SctAction, '/ping', qos)
    got = []
    node.create_subscription(SctAction, '/pong', got.append, qos)
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    t0, n = time.perf_counter(), 200
    for i in range(n):
        pub.publish(SctAction(step=i, action=[0.1, 0.2, 0.3]))
        while not got:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                sys.exit('no answer within 20 s')
        got.clear()
    print(f'round trip {(time.perf_counter() - t0) / n * 1e6:.0f} us')
