"""Read a fish_sim bag (rosbag2 directory, bare .mcap or .db3) into numpy arrays."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fish_sim.analysis import bag_reader
from fish_sim.analysis.bag_reader import one_line, open_bag
from fish_sim.bag.metadata import TopicInfo
from fish_sim.errors import FishSimError

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'
JOINT_STATES_SUFFIX = 'joint_states'
WRENCH_SUFFIX = 'fin/wrench'
PARAMETER_EVENTS_SUFFIX = 'parameter_events'

DEFAULT_PEDUNCLE_JOINT = 'peduncle_joint'
DEFAULT_FIN_JOINT = 'caudal_fin_joint'

#: rcl_interfaces/msg/ParameterType values that carry a number or a string.
_INTEGER_TYPE = 2
_DOUBLE_TYPE = 3
_STRING_TYPE = 4

#: sim_node's fin-joint models (fish_sim/sim_node.py JOINT_MODELS); quasi_static when no
#: /parameter_events says otherwise (sim_node's default).
QUASI_STATIC, DYNAMIC = 'quasi_static', 'dynamic'


@dataclass
class ParameterChange:
    """One value of a parameter, from /parameter_events."""

    t: float  # [s] on the recording's time axis (t = 0 at the first joint_states sample)
    value: float | str  # a number (double or integer parameter) or a string
    node: str  # fully qualified node name from the event, e.g. '/sim_node'
    declared: bool  # from new_parameters (the value at declaration), else changed_parameters


@dataclass
class Recording:
    """The matched joint_states + fin/wrench samples of a bag, as arrays in SI units.

    Sample i is the pair of messages whose header.stamp is stamp_ns[i]; t = (stamp_ns -
    t0_ns)*1e-9 [s]. Signs follow msg_docs/reference.md.
    """

    path: Path
    t0_ns: int  # header.stamp of the first sample [ns]
    stamp_ns: np.ndarray  # header.stamp of each sample [ns], strictly increasing
    t: np.ndarray  # [s] since the first sample
    theta: np.ndarray  # peduncle angle [rad]
    theta_dot: np.ndarray  # [rad/s]
    phi: np.ndarray  # fin-joint deflection [rad]
    phi_dot: np.ndarray  # [rad/s]
    drive_torque: np.ndarray  # tau_drive [N*m]
    joint_torque: np.ndarray  # T_k [N*m]
    thrust: np.ndarray  # F_T = force.x [N], + forward
    resistance: np.ndarray  # F_D = -force.y [N], along e_theta
    power: np.ndarray  # P_D [W] >= 0 with the velocity of the model in force (see dynamic)
    #: parameter name -> its values over time (sorted by t); numeric and string parameters.
    parameters: dict[str, list[ParameterChange]] = field(default_factory=dict)
    #: per sample: True where sim_node's joint_model was dynamic (None: all quasi_static)
    dynamic: np.ndarray | None = None
    #: P_c = c_j*phi_dot^2 [W] >= 0, the joint damper's power; 0 for quasi_static samples
    damper_power: np.ndarray | None = None
    joint_states_topic: str = ''
    wrench_topic: str = ''
    unmatched_joint_states: int = 0  # joint_states without a wrench of the same stamp
    unmatched_wrenches: int = 0
    skipped_joint_states: int = 0  # messages without the peduncle/fin joint or their values

    def __post_init__(self) -> None:
        if self.dynamic is None:
            self.dynamic = np.zeros(self.t.shape, dtype=bool)
        if self.damper_power is None:
            self.damper_power = np.zeros(self.t.shape)

    @property
    def alpha(self) -> np.ndarray:
        """Fin angle alpha = theta + phi [rad], eq. (3)."""
        return self.theta + self.phi

    def __len__(self) -> int:
        return len(self.t)


# --- choosing the topics ------------------------------------------------------------------------


def _pick_topic(topics: list[TopicInfo], suffix: str, msgtype: str, override: str | None,
                what: str) -> str | None:
    """The topic to read: by exact name if given, else by name suffix and type (None: none)."""
    if override is not None:
        wanted = override if override.startswith('/') else '/' + override
        chosen = [t for t in topics if t.name == wanted]
        if not chosen:
            raise FishSimError(f'topic {wanted} is not in the bag')
        if chosen[0].msgtype != msgtype:
            raise FishSimError(f'topic {wanted} has type {chosen[0].msgtype}, '
                               f'expected {msgtype}')
        return wanted
    names = sorted(t.name for t in topics if t.msgtype == msgtype
                   and (t.name == suffix or t.name.endswith('/' + suffix)))
    if len(names) > 1:
        raise FishSimError(f'several {what} topics ({", ".join(names)}): choose one with '
                           f'--{what}-topic')
    return names[0] if names else None


def _describe_topics(topics: list[TopicInfo]) -> str:
    listed = sorted({f'{t.name} ({t.msgtype})' for t in topics})
    return ', '.join(listed) if listed else 'none'


# --- decoding (rosbags' Jazzy type store) -------------------------------------------------------


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _deserialize(typestore, raw: bytes, msgtype: str):
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except Exception as error:  # noqa: BLE001 - a corrupt message
        raise FishSimError(f'cannot decode a {msgtype} message: {one_line(error)}') from None


def decode_wrenches(raws: list[bytes], typestore=None) -> tuple[np.ndarray, np.ndarray]:
    """(header.stamp [ns], N x 6 [force.xyz N, torque.xyz N*m]) of raw WrenchStamped CDR."""
    typestore = typestore or bag_reader.typestore()
    stamps = np.empty(len(raws), dtype=np.int64)
    values = np.empty((len(raws), 6))
    for index, raw in enumerate(raws):
        message = _deserialize(typestore, raw, WRENCH_TYPE)
        force, torque = message.wrench.force, message.wrench.torque
        stamps[index] = _stamp_ns(message.header)
        values[index] = (force.x, force.y, force.z, torque.x, torque.y, torque.z)
    return stamps, values


def decode_joint_states(raws: list[bytes], peduncle_joint: str, fin_joint: str,
                        typestore=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(header.stamp [ns], N x 6 values, usable mask) of raw JointState CDR.

    Columns: theta, phi [rad], theta_dot, phi_dot [rad/s], tau_drive, T_k [N*m], found by joint
    name. A message without both joints or without all three arrays for them is not usable; so
    is one that does not decode (rclpy pads a message that ends in an empty float64 array with
    bytes rosbags refuses), unless none decodes: then the bag is damaged (FishSimError).
    """
    typestore = typestore or bag_reader.typestore()
    count = len(raws)
    stamps = np.zeros(count, dtype=np.int64)
    values = np.full((count, 6), np.nan)
    usable = np.zeros(count, dtype=bool)
    first_error = None
    for index, raw in enumerate(raws):
        try:
            message = _deserialize(typestore, raw, JOINT_STATE_TYPE)
        except FishSimError as error:
            first_error = first_error or error
            continue
        names = list(message.name)
        if peduncle_joint not in names or fin_joint not in names:
            continue
        joints = (names.index(peduncle_joint), names.index(fin_joint))
        arrays = (message.position, message.velocity, message.effort)
        if any(len(array) != len(names) for array in arrays):
            continue
        stamps[index] = _stamp_ns(message.header)
        for column, array in enumerate(arrays):
            values[index, 2 * column] = array[joints[0]]
            values[index, 2 * column + 1] = array[joints[1]]
        usable[index] = True
    if first_error is not None and not usable.any():
        raise first_error
    return stamps, values, usable


def decode_parameter_events(raws: list[tuple[int, bytes]], typestore=None):
    """[(stamp or bag time [ns], stamped?, node, name, value, declared?)] of numeric and string
    parameters (value a float or a str)."""
    typestore = typestore or bag_reader.typestore()
    changes = []
    for bag_time, raw in raws:
        event = _deserialize(typestore, raw, PARAMETER_EVENT_TYPE)
        stamp = _stamp_ns(event)
        for declared, parameter in [*((True, p) for p in event.new_parameters),
                                    *((False, p) for p in event.changed_parameters)]:
            value = parameter.value
            if value.type == _DOUBLE_TYPE:
                number = float(value.double_value)
            elif value.type == _INTEGER_TYPE:
                number = float(value.integer_value)
            elif value.type == _STRING_TYPE:
                number = str(value.string_value)
            else:
                continue
            changes.append((stamp if stamp else bag_time, stamp != 0, event.node,
                            parameter.name, number, declared))
    return changes


# --- the recording ------------------------------------------------------------------------------


def load_recording(path: str | Path, joint_states_topic: str | None = None,
                   wrench_topic: str | None = None, peduncle_joint: str = DEFAULT_PEDUNCLE_JOINT,
                   fin_joint: str = DEFAULT_FIN_JOINT) -> Recording:
    """Read joint_states, fin/wrench and /parameter_events of a bag into a Recording.

    Topics are found by name suffix and type (namespaced or remapped names work) unless given.
    Raises FishSimError (one readable line) for a missing, unreadable, foreign or empty bag.
    """
    path = Path(path)
    with open_bag(path) as bag:
        topics = list(bag.topics.values())
        joint_topic = _pick_topic(topics, JOINT_STATES_SUFFIX, JOINT_STATE_TYPE,
                                  joint_states_topic, 'joint-states')
        wrench_topic_name = _pick_topic(topics, WRENCH_SUFFIX, WRENCH_TYPE, wrench_topic,
                                        'wrench')
        if joint_topic is None or wrench_topic_name is None:
            missing = [f'{suffix} ({msgtype})' for name, suffix, msgtype in (
                (joint_topic, JOINT_STATES_SUFFIX, JOINT_STATE_TYPE),
                (wrench_topic_name, WRENCH_SUFFIX, WRENCH_TYPE)) if name is None]
            raise FishSimError(f'{path} has no {" and no ".join(missing)} topic; its topics: '
                               f'{_describe_topics(topics)}')
        event_topics = [t.name for t in topics if t.msgtype == PARAMETER_EVENT_TYPE
                        and t.name.endswith(PARAMETER_EVENTS_SUFFIX)]
        by_topic = bag.read([joint_topic, wrench_topic_name, *event_topics])
    joint_raw = by_topic.get(joint_topic, [])
    wrench_raw = by_topic.get(wrench_topic_name, [])
    if not joint_raw or not wrench_raw:
        empty = [topic for topic, raws in ((joint_topic, joint_raw),
                                           (wrench_topic_name, wrench_raw)) if not raws]
        raise FishSimError(f'{path} has no messages on {" and ".join(empty)}')

    typestore = bag_reader.typestore()
    joint_stamps, joint_values, usable = decode_joint_states(
        [raw for _, raw in joint_raw], peduncle_joint, fin_joint, typestore)
    if not usable.any():
        raise FishSimError(f'no {joint_topic} message holds position, velocity and effort of '
                           f'joints {peduncle_joint!r} and {fin_joint!r} (--peduncle-joint, '
                           '--fin-joint)')
    wrench_stamps, wrench_values = decode_wrenches([raw for _, raw in wrench_raw], typestore)

    # Unstamped parameter events carry the bag's receive time: shift it onto the stamp axis.
    bag_times = np.array([time for time, _ in joint_raw], dtype=np.int64)
    clock_offset = int(np.median(joint_stamps[usable] - bag_times[usable]))
    joint_stamps, joint_values = joint_stamps[usable], joint_values[usable]
    joint_stamps, joint_first = np.unique(joint_stamps, return_index=True)  # sorted, deduplicated
    joint_values = joint_values[joint_first]
    wrench_stamps, wrench_first = np.unique(wrench_stamps, return_index=True)
    wrench_values = wrench_values[wrench_first]
    stamps, joint_index, wrench_index = np.intersect1d(
        joint_stamps, wrench_stamps, assume_unique=True, return_indices=True)
    if stamps.size == 0:
        raise FishSimError(f'no {joint_topic} and {wrench_topic_name} messages share a '
                           'header.stamp: cannot pair the samples')
    joints = joint_values[joint_index]
    wrench = wrench_values[wrench_index]
    used = wrench[:, [0, 1, 5]]  # force.x, force.y, torque.z
    finite = np.all(np.isfinite(joints), axis=1) & np.all(np.isfinite(used), axis=1)
    stamps, joints, wrench = stamps[finite], joints[finite], wrench[finite]
    if stamps.size == 0:
        raise FishSimError(f'every paired sample of {path} holds a non-finite value')

    t0 = int(stamps[0])
    theta, phi, theta_dot, phi_dot, drive_torque, joint_torque = joints.T
    thrust = wrench[:, 0]  # force.x = F_T [N], + forward (msg_docs/topics.md)
    resistance = -wrench[:, 1]  # force.y = -F_D  =>  F_D [N] along e_theta
    parameters = _parameter_timeline(
        decode_parameter_events([item for topic in event_topics
                                 for item in by_topic.get(topic, [])], typestore),
        t0, clock_offset)
    t = (stamps - t0) * 1e-9
    dynamic, power, damper_power = model_power(t, parameters, theta_dot, phi_dot, wrench[:, 1],
                                               wrench[:, 5])
    return Recording(
        path=path, t0_ns=t0, stamp_ns=stamps, t=t,
        theta=theta.copy(), theta_dot=theta_dot.copy(), phi=phi.copy(), phi_dot=phi_dot.copy(),
        drive_torque=drive_torque.copy(), joint_torque=joint_torque.copy(),
        thrust=thrust.copy(), resistance=resistance, power=power, parameters=parameters,
        dynamic=dynamic, damper_power=damper_power,
        joint_states_topic=joint_topic, wrench_topic=wrench_topic_name,
        unmatched_joint_states=int(joint_stamps.size - stamps.size),
        unmatched_wrenches=int(wrench_stamps.size - stamps.size),
        skipped_joint_states=int((~usable).sum()))


def values_at(history: list[ParameterChange], t: np.ndarray, default):
    """Per sample, the value in force at t (the last change at or before it; sim_node applies
    a change from the next command on), `default` before the first change."""
    values = [default, *(change.value for change in history)]
    index = np.searchsorted([change.t for change in history], t, side='right')
    return np.asarray(values, dtype=object if isinstance(default, str) else float)[index]


def model_power(t: np.ndarray, parameters: dict[str, list[ParameterChange]],
                theta_dot: np.ndarray, phi_dot: np.ndarray, force_y: np.ndarray,
                torque_z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dynamic?, P_D [W], P_c [W]) per sample, with the joint model and parameters in force.

    quasi_static (eq. 6, msg_docs/reference.md): v = r*theta_dot, torque.z = r*F_D, so
        P_D = -F_D*v = -torque.z*theta_dot.
    dynamic (msg_docs/dynamics.md): the drag uses v_rel = r*theta_dot + (b/2)*phi_dot, so
        P_D = -F_D*v_rel = force.y*(r*theta_dot + (b/2)*phi_dot), and the joint damper takes
        P_c = c_j*phi_dot^2 (c_j, r: DynamicParameters.joint_damping, FinParameters.lever_arm).
    Parameters absent from the bag take sim_node's defaults (FinParameters, DynamicParameters).
    """
    from fish_sim.dynamics import DynamicParameters

    defaults = DynamicParameters().as_dict()
    models = values_at(parameters.get('joint_model', []), t, QUASI_STATIC)
    dynamic = models == DYNAMIC
    power = -torque_z * theta_dot  # quasi-static P_D [W], eq. (6)
    damper_power = np.zeros(t.shape)
    if dynamic.any():
        names = list(defaults)
        in_force = np.column_stack([
            values_at([c for c in parameters.get(name, []) if not isinstance(c.value, str)],
                      t[dynamic], defaults[name]) for name in names])
        # The parameters change a few times per bag: one DynamicParameters per combination.
        combinations, which = np.unique(in_force, axis=0, return_inverse=True)
        try:
            models_in_force = [DynamicParameters.from_values(**dict(zip(names, row.tolist())))
                               for row in combinations]
        except ValueError as error:
            raise FishSimError(f'the bag\'s sim_node parameters are not valid: {error}') from None
        which = which.reshape(-1)
        lever_arm = np.array([m.fin.lever_arm for m in models_in_force])[which]  # r [m]
        half_fin = np.array([0.5 * m.fin.fin_length for m in models_in_force])[which]  # b/2 [m]
        damping = np.array([m.joint_damping for m in models_in_force])[which]  # c_j [N*m*s/rad]
        v_rel = lever_arm * theta_dot[dynamic] + half_fin * phi_dot[dynamic]  # [m/s]
        power[dynamic] = force_y[dynamic] * v_rel  # force.y = -F_D: P_D = -F_D*v_rel [W]
        damper_power[dynamic] = damping * phi_dot[dynamic] ** 2  # P_c [W]
    return dynamic, power, damper_power


def _parameter_timeline(changes, t0_ns: int, clock_offset_ns: int):
    timeline: dict[str, list[ParameterChange]] = {}
    for time_ns, stamped, node, name, value, declared in sorted(changes, key=lambda c: c[0]):
        if not stamped:
            time_ns += clock_offset_ns
        if isinstance(value, float) and not math.isfinite(value):
            continue
        history = timeline.setdefault(name, [])
        if history and history[-1].value == value:
            continue  # set to the value it had: not a change
        history.append(ParameterChange(t=(time_ns - t0_ns) * 1e-9, value=value, node=node,
                                       declared=declared))
    return timeline
