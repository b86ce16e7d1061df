"""Echo node for the interface round-trip test: a real rclpy node in its own process.

For every sct_msgs message type T it subscribes to /roundtrip/T and republishes what it
received, unchanged, on /roundtrip/T/echo.  For every service S it serves /roundtrip/S and
answers with a response built from the request (see _respond).  It runs until SIGINT.
"""
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
import sct_msgs.msg
import sct_msgs.srv

MESSAGES = ('SctAction', 'RobotState', 'SctStatus', 'EpisodeOutcome')
SERVICES = ('ResetEpisode', 'ResetRobot')
QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def _respond(request, response):
    response.success = True
    response.message = f'episode {request.episode} seed {request.seed}'
    if hasattr(response, 'initial_status'):
        response.initial_status.episode = request.episode
        response.initial_status.template_name = 'echo'
    else:
        response.initial_state.episode = request.episode
        response.initial_state.event_detail = 'echo'
    return response


def main():
    rclpy.init(args=sys.argv)
    node = rclpy.create_node('roundtrip_echo')
    keep = []
    for name in MESSAGES:
        msg_type = getattr(sct_msgs.msg, name)
        pub = node.create_publisher(msg_type, f'/roundtrip/{name}/echo', QOS)
        keep.append(pub)
        keep.append(node.create_subscription(msg_type, f'/roundtrip/{name}',
                                             lambda msg, pub=pub: pub.publish(msg), QOS))
    for name in SERVICES:
        keep.append(node.create_service(getattr(sct_msgs.srv, name), f'/roundtrip/{name}',
                                        _respond))
    node.get_logger().info('echo ready')
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
