"""controller_node: publishes the peduncle angle of eq. (1) on `peduncle/command`."""
from __future__ import annotations

import math
import sys

from builtin_interfaces.msg import Duration
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from fish_controller.oscillator import Oscillator
from fish_sim.ros_common import (COMMAND_TOPIC, DATA_QOS, StartupError, float_descriptor,
                                 run_node, set_result, string_descriptor)

#: The oscillator's knobs: parameter name -> (description, low, high, default).
KNOBS = {
    'amplitude': ('A of eq. (1): peduncle oscillation amplitude [rad]', 0.0, math.pi / 2,
                  math.pi / 9),
    'frequency': ('f of eq. (1): oscillation frequency [Hz], > 0', 0.0, 20.0, 1.0),
    'neutral_angle': ('theta0 of eq. (1): neutral peduncle angle [rad]', -math.pi / 4,
                      math.pi / 4, 0.0),
}


class ControllerNode(Node):
    """Samples eq. (1) at `rate` Hz on the node clock (sim time too) and publishes it."""

    def __init__(self) -> None:
        super().__init__('controller_node')
        for name, (description, low, high, default) in KNOBS.items():
            self.declare_parameter(name, default, float_descriptor(description, low, high))
        self.declare_parameter('rate', 200.0, float_descriptor(
            'command rate [Hz] (node clock); a change restarts the timer', 1.0, 5000.0))
        self.declare_parameter('joint_name', 'peduncle_joint', string_descriptor(
            'name of the driven joint in the command [-], non-empty'))
        # Values from a params file or -p passed the descriptors only: check them like a set.
        reason = self._check_parameters({})
        if reason is not None:
            raise StartupError(reason)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)

        self._joint_name = self.get_parameter('joint_name').value
        self._oscillator = Oscillator(*(self.get_parameter(name).value for name in KNOBS))
        self._publisher = self.create_publisher(JointTrajectory, COMMAND_TOPIC, DATA_QOS)
        self._timer = self.create_timer(1.0 / self.get_parameter('rate').value, self.on_timer)

    def _check_parameters(self, changes: dict) -> str | None:
        """Why the current values updated with `changes` are unusable, or None.

        Catches what the descriptors' inclusive ranges cannot express: the open bound f > 0,
        NaN (it passes a FloatingPointRange) and an empty joint name.
        """
        names = (*KNOBS, 'rate', 'joint_name')
        values = {name: changes.get(name, self.get_parameter(name).value) for name in names}
        for name in (*KNOBS, 'rate'):
            if not math.isfinite(values[name]):
                return f'{name} must be finite, got {values[name]!r}'
        if not values['frequency'] > 0.0:
            return f'frequency must be > 0 Hz, got {values["frequency"]!r}'
        if not str(values['joint_name']).strip():
            return 'joint_name must not be empty'
        return None

    def on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        return set_result(self._check_parameters({p.name: p.value for p in parameters}))

    def on_parameters_set(self, parameters: list[Parameter]) -> None:
        """Applies accepted values: knobs ramp from the current theta (oscillator.py)."""
        names = {parameter.name for parameter in parameters}
        if names & KNOBS.keys():
            now = self._now()
            self._oscillator.set_targets(now, *(self.get_parameter(n).value for n in KNOBS))
        if 'joint_name' in names:
            self._joint_name = self.get_parameter('joint_name').value
        if 'rate' in names:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / self.get_parameter('rate').value, self.on_timer)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_timer(self) -> None:
        stamp = self.get_clock().now()
        t = stamp.nanoseconds * 1e-9
        try:
            theta, theta_dot, theta_ddot = self._oscillator.sample(t)
        except ValueError:  # time went backwards: a replayed /clock looped, or sim time reset
            self.get_logger().warning(
                f'clock jumped back to {t:.6f} s: eq. (1) restarts at phase 0')
            self._oscillator.reset()
            theta, theta_dot, theta_ddot = self._oscillator.sample(t)
        message = JointTrajectory()
        message.header.stamp = stamp.to_msg()
        message.joint_names = [self._joint_name]
        message.points = [JointTrajectoryPoint(
            positions=[theta], velocities=[theta_dot], accelerations=[theta_ddot],
            time_from_start=Duration())]
        self._publisher.publish(message)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
