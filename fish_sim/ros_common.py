"""What every node of the package shares: QoS, topic names, parameter descriptors, `main()`."""
from __future__ import annotations

import os
import signal
import sys
from types import FrameType
from typing import Callable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Reliable, keep-last 100 (DESIGN.md section 2): a recorder that falls behind for a moment
#: loses nothing.
DATA_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)

COMMAND_TOPIC = 'peduncle/command'
JOINT_STATES_TOPIC = 'joint_states'
WRENCH_TOPIC = 'fin/wrench'

#: [s] how long the spin loop may block before it looks at the stop-signal flag again.
SIGNAL_POLL_PERIOD = 0.1

#: Executor of the nodes: `events` (rclpy.experimental.EventsExecutor: 3-4x the message rate and
#: half the latency of the SingleThreadedExecutor on this stack, ENVIRONMENT.md and
#: bench/bench_latency.py) or `single`. Its spin() hangs in the Jazzy wheels: run_node only ever
#: calls spin_once(timeout).
EXECUTOR_ENV = 'FISH_SIM_EXECUTOR'


def make_executor():
    """The executor named by $FISH_SIM_EXECUTOR (default events)."""
    choice = os.environ.get(EXECUTOR_ENV, 'events')
    if choice == 'single':
        return SingleThreadedExecutor()
    if choice != 'events':
        raise StartupError(f'{EXECUTOR_ENV} must be events or single, got {choice!r}')
    return EventsExecutor()


def float_descriptor(description: str, low: float, high: float) -> ParameterDescriptor:
    """A double parameter with an inclusive range that rclpy enforces itself (NaN passes it)."""
    return ParameterDescriptor(
        description=description,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)])


def string_descriptor(description: str) -> ParameterDescriptor:
    return ParameterDescriptor(description=description)


class StartupError(ValueError):
    """A node cannot start with the parameters it was given; the message says why."""


class StopSignals:
    """Records SIGINT/SIGTERM instead of raising, so no exception can interrupt rclpy mid-call.

    Installed before `rclpy.init()`: rclpy's own handlers then chain to these (after shutting the
    context down). Python's default SIGINT handler raises KeyboardInterrupt wherever the main
    thread is; inside a pybind11 argument conversion that surfaces as a RuntimeError
    ("Unable to convert call argument") while the context is still up, which no `rclpy.ok()`
    check can tell from a real failure.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self.received = signum


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """The Jazzy `main()` body, made to exit 0 on every SIGINT/SIGTERM.

    rclpy's signal handler shuts the context down; a publish or the executor's wait set can then
    raise RCLError ("publisher's context is invalid", "failed to initialize wait set") before
    ExternalShutdownException arrives (ros2/ros2cli#854). An error once a stop signal arrived or
    the context is down is the shutdown itself, not a failure; otherwise it is re-raised. The
    spin loop also checks the signal flag, for a signal that came before rclpy's handlers were
    installed. A node that cannot start (a parameter file value out of range, bad --ros-args)
    prints one line and exits 2.
    """
    stop = StopSignals()
    node = None
    try:
        rclpy.init(args=args)
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        while stop.received is None and rclpy.ok():
            executor.spin_once(timeout_sec=SIGNAL_POLL_PERIOD)
    except ExternalShutdownException:
        pass
    except Exception as error:  # noqa: BLE001 - see the docstring
        if stop.received is None:
            if node is None:
                what = '' if isinstance(error, StartupError) else f'{type(error).__name__}: '
                print(f'error: cannot start: {what}{error}', file=sys.stderr)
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
