"""The main() of a terminal or helper node, as in the ROS 2 Jazzy demos (rclpy)."""
from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from sct_core.param_spec import ParamError
from sct_core.ros_shutdown import spin_until_shutdown


def node_main(executable: str, description: str, params, make_node, argv=None) -> int:
    """The main() of an sct_learner node: --help from its parameters, then ``spin_node``."""
    from rclpy.utilities import remove_ros_args
    from sct_core.param_spec import argument_parser
    argv = sys.argv if argv is None else argv
    argument_parser('sct_learner', executable, description, params).parse_args(
        remove_ros_args(argv)[1:])
    return spin_node(lambda: make_node(argv), argv)


def spin_node(make_node, argv) -> int:
    """rclpy.init, build the node, spin it until Ctrl-C or shutdown, close and destroy it.

    A ParamError while building (an unknown or wrong-typed parameter) prints its one line and
    returns 2, nothing runs; the node's ``close()``, if it has one, runs before destroy_node.
    """
    rclpy.init(args=argv)
    node = None
    try:
        node = make_node()
        spin_until_shutdown(lambda: rclpy.spin(node))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParamError as exc:
        print(exc, file=sys.stderr)
        return 2
    finally:
        if node is not None:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
