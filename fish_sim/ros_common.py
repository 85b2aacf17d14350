"""What every node of the package shares: QoS, topic names, parameter descriptors, `main()`."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Reliable, keep-last 100 (DESIGN.md section 2): a recorder that falls behind for a moment
#: loses nothing.
DATA_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)

COMMAND_TOPIC = 'peduncle/command'
JOINT_STATES_TOPIC = 'joint_states'
WRENCH_TOPIC = 'fin/wrench'


def float_descriptor(description: str, low: float, high: float,
                     read_only: bool = False) -> ParameterDescriptor:
    """A double parameter with an inclusive range that rclpy enforces itself."""
    return ParameterDescriptor(
        description=description,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
        read_only=read_only)


def int_descriptor(description: str, low: int, high: int) -> ParameterDescriptor:
    return ParameterDescriptor(
        description=description, integer_range=[IntegerRange(from_value=low, to_value=high, step=0)])


def string_descriptor(description: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=description)


def run_node(node_factory: Callable[[], Node], args=None) -> int:
    """The Jazzy `main()` body, made to exit 0 on every SIGINT/SIGTERM.

    rclpy's signal handler shuts the context down; a publish or the executor's wait set can then
    raise RCLError ("publisher's context is invalid", "failed to initialize wait set") before
    KeyboardInterrupt/ExternalShutdownException arrives (ros2/ros2cli#854). An error once the
    context is shut down is the shutdown itself, not a failure; while it is up, it is re-raised.
    A node that cannot start (e.g. a parameter file value out of range) prints one line, exits 2.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: BLE001 - see the docstring
        if node is None and rclpy.ok():
            print(f'error: cannot start: {error}', file=sys.stderr)
            return 2
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - the context may already be gone
                pass
        rclpy.try_shutdown()
    return 0
