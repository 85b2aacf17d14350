"""sim_node: turns peduncle commands into the fin's deflection, wrench and joint states."""
from __future__ import annotations

import math
import sys
from dataclasses import replace

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from fish_sim.model import SMALL_DEFLECTION_LIMIT, FinParameters, fin_state
from fish_sim.ros_common import (COMMAND_TOPIC, DATA_QOS, JOINT_STATES_TOPIC, WRENCH_TOPIC,
                                 float_descriptor, run_node, string_descriptor)

#: Model parameters: ROS name == FinParameters field -> (description, upper bound). All are > 0.
MODEL_PARAMETERS = {
    'peduncle_length': ('l: peduncle length, joint axis to fin joint [m], > 0', 10.0),
    'fin_length': ('b: fin length (chord) [m], > 0', 10.0),
    'fin_height': ('h: fin height (span) [m], > 0', 10.0),
    'fin_mass': ('m: fin mass [kg], > 0', 1000.0),
    'water_density': ('rho: density of the water [kg/m^3], > 0', 20000.0),
    'drag_coefficient': ('C_D: drag coefficient of the fin [-], > 0 (plate: 1.5-1.95)', 10.0),
    'joint_stiffness': ('k: torsional stiffness of the fin joint [N*m/rad], > 0', 1.0e6),
}

NAME_PARAMETERS = {
    'frame_id': ('base_link', 'frame of fin/wrench (REP-103 body frame), non-empty'),
    'peduncle_joint': ('peduncle_joint', 'driven joint name expected in commands, non-empty'),
    'fin_joint': ('caudal_fin_joint', 'name of the passive fin joint in joint_states, non-empty'),
}


class CommandError(ValueError):
    """A command that cannot be used; the message says why."""


class SimNode(Node):
    """One model evaluation (eqs. 2-9) per command; outputs carry the command's stamp."""

    def __init__(self) -> None:
        super().__init__('sim_node')
        defaults = FinParameters()
        for name, (description, high) in MODEL_PARAMETERS.items():
            self.declare_parameter(name, float(getattr(defaults, name)),
                                   float_descriptor(description, 0.0, high))
        for name, (default, description) in NAME_PARAMETERS.items():
            self.declare_parameter(name, default, string_descriptor(description))
        self.declare_parameter('command_timeout', 0.5, float_descriptor(
            'warn once when no command arrived for this long [s], > 0', 0.0, 3600.0))
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self._read_parameters()

        self._previous: tuple[int, float, float, float] | None = None  # (t_ns, theta, dot, phi)
        self._last_command_time: Time | None = None
        self._timeout_warned = False

        self._joint_states = self.create_publisher(JointState, JOINT_STATES_TOPIC, DATA_QOS)
        self._wrench = self.create_publisher(WrenchStamped, WRENCH_TOPIC, DATA_QOS)
        self.create_subscription(JointTrajectory, COMMAND_TOPIC, self.on_command, DATA_QOS)
        self._watchdog = self.create_timer(self._timeout / 4.0, self.on_watchdog)

    # --- parameters ------------------------------------------------------------------------

    def _read_parameters(self) -> None:
        self._fin = FinParameters(
            **{name: self.get_parameter(name).value for name in MODEL_PARAMETERS})
        self._frame_id = self.get_parameter('frame_id').value
        self._peduncle_joint = self.get_parameter('peduncle_joint').value
        self._fin_joint = self.get_parameter('fin_joint').value
        self._timeout = self.get_parameter('command_timeout').value

    def on_set_parameters(self, parameters) -> SetParametersResult:
        """Rejects what the descriptors' inclusive ranges let through: zero, NaN, empty names."""
        changes = {}
        for parameter in parameters:
            if parameter.name in MODEL_PARAMETERS:
                changes[parameter.name] = parameter.value
            elif parameter.name in NAME_PARAMETERS and not str(parameter.value).strip():
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} must not be empty')
            elif parameter.name == 'command_timeout' and not parameter.value > 0.0:
                return SetParametersResult(
                    successful=False, reason=f'command_timeout must be > 0 s, got {parameter.value}')
        try:
            replace(self._fin, **changes)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_parameters_set(self, parameters) -> None:
        old_timeout = self._timeout
        self._read_parameters()
        if self._timeout != old_timeout:
            self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(self._timeout / 4.0, self.on_watchdog)
        changed = ', '.join(f'{p.name}={p.value}' for p in parameters)
        self.get_logger().info(f'parameters set: {changed}')

    # --- commands --------------------------------------------------------------------------

    def _parse(self, message: JointTrajectory) -> tuple[int, float, float | None, float | None]:
        """(stamp [ns], theta, theta_dot or None, theta_ddot or None) of the peduncle joint."""
        if not message.points:
            raise CommandError('command has no trajectory point')
        try:
            index = list(message.joint_names).index(self._peduncle_joint)
        except ValueError:
            raise CommandError(f'command has no joint {self._peduncle_joint!r} '
                               f'(joint_names: {list(message.joint_names)})') from None
        point = message.points[0]
        joints = len(message.joint_names)
        if len(point.positions) != joints:
            raise CommandError(f'{len(point.positions)} positions for {joints} joint names')
        values = [point.positions[index]]
        for field_name in ('velocities', 'accelerations'):
            array = getattr(point, field_name)
            if len(array) not in (0, joints):
                raise CommandError(f'{len(array)} {field_name} for {joints} joint names')
            values.append(array[index] if len(array) else None)
        if any(value is not None and not math.isfinite(value) for value in values):
            raise CommandError(f'command holds a non-finite value: {values}')
        stamp = Time.from_msg(message.header.stamp).nanoseconds
        if stamp == 0:  # an unstamped command (e.g. typed by hand): use the time of receipt
            stamp = self.get_clock().now().nanoseconds
        return stamp, values[0], values[1], values[2]

    def on_command(self, message: JointTrajectory) -> None:
        try:
            stamp, theta, theta_dot, theta_ddot = self._parse(message)
        except CommandError as error:
            self.get_logger().warning(f'dropped command: {error}', throttle_duration_sec=1.0)
            return
        self._last_command_time = self.get_clock().now()
        if self._timeout_warned:
            self.get_logger().info('commands resumed')
            self._timeout_warned = False

        previous = self._previous
        gap_ns = stamp - previous[0] if previous is not None else 0
        continuous = previous is not None and 0 < gap_ns <= self._timeout * 1e9
        dt = gap_ns * 1e-9
        # Missing derivatives: backward differences of successive samples (msg_docs/).
        if theta_dot is None:
            theta_dot = (theta - previous[1]) / dt if continuous else 0.0
        if theta_ddot is None:
            theta_ddot = (theta_dot - previous[2]) / dt if continuous else 0.0
        try:
            state = fin_state(self._fin, theta, theta_dot, theta_ddot)
        except (ValueError, ArithmeticError) as error:
            self.get_logger().warning(f'dropped command: {error}', throttle_duration_sec=1.0)
            return
        phi_dot = (state.phi - previous[3]) / dt if continuous else 0.0
        self._previous = (stamp, theta, theta_dot, state.phi)
        if state.large_deflection or state.multiple_roots:
            self.get_logger().warning(
                f'|phi| = {abs(state.phi):.3f} rad > {SMALL_DEFLECTION_LIMIT} rad or eq. (8) has '
                'several roots: outside the small-deformation model', throttle_duration_sec=5.0)
        self._publish(Time(nanoseconds=stamp).to_msg(), theta, theta_dot, state, phi_dot)

    def _publish(self, stamp, theta: float, theta_dot: float, state, phi_dot: float) -> None:
        joints = JointState()
        joints.header.stamp = stamp
        joints.name = [self._peduncle_joint, self._fin_joint]
        joints.position = [theta, state.phi]
        joints.velocity = [theta_dot, phi_dot]
        joints.effort = [state.drive_torque, state.joint_torque]
        wrench = WrenchStamped()
        wrench.header.stamp = stamp
        wrench.header.frame_id = self._frame_id
        wrench.wrench.force.x = state.thrust  # F_T, + forward
        wrench.wrench.force.y = -state.resistance  # F_D acts along e_theta ~ -y
        wrench.wrench.torque.z = self._fin.lever_arm * state.resistance  # r*F_D about +z
        self._joint_states.publish(joints)
        self._wrench.publish(wrench)

    def on_watchdog(self) -> None:
        if self._last_command_time is None or self._timeout_warned:
            return
        silent = (self.get_clock().now() - self._last_command_time).nanoseconds * 1e-9
        if silent > self._timeout:
            self.get_logger().warning(f'no command for {silent:.2f} s (command_timeout '
                                      f'{self._timeout} s)')
            self._timeout_warned = True


def main(args=None) -> None:
    sys.exit(run_node(SimNode, args))


if __name__ == '__main__':
    main()
