"""Read a fish_sim bag (rosbag2 directory, bare .mcap or .db3) into numpy arrays."""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from fish_sim.analysis import mcap_scan
from fish_sim.bag.compression import zstd_decompress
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

#: CDR encapsulation header of little-endian plain CDR (the only one the fast path decodes).
_CDR_LE = b'\x00\x01'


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


# --- opening the bag ----------------------------------------------------------------------------


def _open_reader(path: Path):
    """(open rosbags Reader, what it reads) for a rosbag2 directory or a bare .mcap/.db3 file."""
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise FishSimError(f'no such bag: {path}')
    target = path
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        # A recorder that was killed writes no metadata.yaml: its storage file is still readable.
        storage_files = sorted([*path.glob('*.mcap'), *path.glob('*.db3')])
        if len(storage_files) != 1:
            what = 'no .mcap or .db3 file' if not storage_files else 'several storage files'
            raise FishSimError(f'{path} is not a rosbag2 directory (no metadata.yaml and {what})')
        target = storage_files[0]
    elif path.is_file() and path.suffix not in ('.mcap', '.db3'):
        raise FishSimError(f'{path} is not a bag (expected a rosbag2 directory, .mcap or .db3)')
    try:
        reader = Reader(target)
        reader.open()
    except Exception as error:  # noqa: BLE001 - any failure to open is the bag's, not ours
        hint = ' (truncated, e.g. the recorder was killed?)' if 'magic' in str(error) else ''
        raise FishSimError(f'cannot read bag {path}: {_one_line(error)}{hint}') from None
    return reader, target


def _one_line(error: BaseException) -> str:
    text = ' '.join(str(error).split()) or type(error).__name__
    return text if len(text) < 300 else text[:297] + '...'


def _pick_connection(connections, suffix: str, msgtype: str, override: str | None, what: str):
    """The connections of one topic: by exact name if given, else by name suffix and type."""
    if override is not None:
        wanted = override if override.startswith('/') else '/' + override
        chosen = [c for c in connections if c.topic == wanted]
        if not chosen:
            raise FishSimError(f'topic {wanted} is not in the bag')
        types = {c.msgtype for c in chosen}
        if types != {msgtype}:
            raise FishSimError(f'topic {wanted} has type {", ".join(sorted(types))}, '
                               f'expected {msgtype}')
        return chosen
    chosen = [c for c in connections if c.msgtype == msgtype
              and (c.topic == suffix or c.topic.endswith('/' + suffix))]
    topics = sorted({c.topic for c in chosen})
    if len(topics) > 1:
        raise FishSimError(f'several {what} topics ({", ".join(topics)}): choose one with '
                           f'--{what}-topic')
    return chosen


def _describe_topics(connections) -> str:
    listed = sorted({f'{c.topic} ({c.msgtype})' for c in connections})
    return ', '.join(listed) if listed else 'none'


def _read_raw(reader, connections, path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """(bag time [ns], raw CDR) per topic, for the given connections only."""
    by_topic: dict[str, list[tuple[int, bytes]]] = {c.topic: [] for c in connections}
    try:
        for connection, timestamp, raw in reader.messages(connections=connections):
            by_topic[connection.topic].append((timestamp, bytes(raw)))
    except Exception as error:  # noqa: BLE001 - a damaged file fails in many ways
        raise FishSimError(f'cannot read bag {path} (damaged or truncated?): '
                           f'{_one_line(error)}') from None
    return by_topic


def _read_storage_files(path: Path, topics: set[str], compression_mode: str | None):
    """Read the directory's storage files one by one, ignoring metadata.yaml's QoS.

    rosbags' directory reader only yields a channel whose offered QoS equals metadata.yaml's,
    so a bag written by another tool can read as empty although its file holds the messages.
    """
    from rosbags.rosbag2 import Reader

    if compression_mode == 'file':
        return {}
    by_topic: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in topics}
    for storage in sorted([*path.glob('*.mcap'), *path.glob('*.db3')]):
        try:
            with Reader(storage) as reader:
                wanted = [c for c in reader.connections if c.topic in topics]
                for connection, timestamp, raw in reader.messages(connections=wanted):
                    if compression_mode == 'message':
                        raw = zstd_decompress(raw)
                    by_topic[connection.topic].append((timestamp, bytes(raw)))
        except Exception as error:  # noqa: BLE001
            raise FishSimError(f'cannot read {storage}: {_one_line(error)}') from None
    return by_topic


def _read_mcap_fast(target: Path, topics: set[str], reader):
    """The topics' raw messages via mcap_scan for MCAP storage, or None to use rosbags."""
    mode = reader.compression_mode or None
    if target.is_file():
        files = [target] if target.suffix == '.mcap' else []
    else:
        try:
            metadata = yaml.safe_load((target / 'metadata.yaml').read_text())
            info = metadata['rosbag2_bagfile_information']
            files = [target / Path(name).name for name in info['relative_file_paths']]
            if info['storage_identifier'] != 'mcap':
                files = []
        except (OSError, yaml.YAMLError, KeyError, TypeError):
            return None
    if not files or mode not in (None, 'message', 'storage') \
            or any(file.suffix != '.mcap' for file in files):
        return None
    by_topic: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in topics}
    try:
        for file in files:
            for topic, messages in mcap_scan.read_topics(file, topics, mode == 'message').items():
                by_topic[topic].extend(messages)
    except (mcap_scan.ScanError, OSError):
        return None  # rosbags reads it, or says what is wrong with it
    return by_topic


# --- fast CDR decoding --------------------------------------------------------------------------
#
# CDR (XCDR1, little endian): a 4-byte encapsulation header, then the fields in order, each
# aligned to its own size relative to the end of the header; strings are uint32 length (with
# the NUL) + bytes; sequences are uint32 count + elements. Messages of one publisher differ only
# in the stamp and the float values, so each group of equal-length messages is decoded as one
# byte matrix after checking that every other byte equals the group's first message; the rest
# goes through rosbags' generic deserializer.


class _Layout:
    """Where the stamp and the float64 arrays of one message sit (byte offsets in the buffer)."""

    def __init__(self, raw: bytes, msgtype: str) -> None:
        self.arrays: dict[str, tuple[int, int]] = {}  # field -> (offset, count)
        self.padding: list[tuple[int, int]] = []  # [start, end) of alignment and trailing bytes
        self.names: list[str] = []
        self.valid = False
        try:
            self._walk(raw, msgtype)
        except (struct.error, IndexError, UnicodeDecodeError, ValueError):
            self.valid = False

    def _walk(self, raw: bytes, msgtype: str) -> None:
        if raw[:2] != _CDR_LE:
            return
        position = 4 + 8  # header.stamp: int32 sec, uint32 nanosec

        def align(n: int) -> None:
            nonlocal position
            aligned = 4 + (position - 4 + n - 1) // n * n
            self.padding.append((position, aligned))
            position = aligned

        def string() -> str:
            nonlocal position
            align(4)
            (length,) = struct.unpack_from('<I', raw, position)
            text = raw[position + 4:position + 4 + length].rstrip(b'\0').decode()
            position += 4 + length
            return text

        string()  # header.frame_id
        if msgtype == WRENCH_TYPE:
            align(8)
            self.arrays['wrench'] = (position, 6)
            position += 48
        else:
            align(4)
            (count,) = struct.unpack_from('<I', raw, position)
            position += 4
            self.names = [string() for _ in range(count)]
            for name in ('position', 'velocity', 'effort'):
                align(4)
                (count,) = struct.unpack_from('<I', raw, position)
                position += 4
                if count:
                    align(8)
                self.arrays[name] = (position, count)
                position += 8 * count
        # rclpy pads some messages at the end (msg_docs/environment.md): allow <= 7 trailing bytes.
        self.valid = 0 <= len(raw) - position < 8
        self.padding.append((position, len(raw)))

    def value_mask(self, size: int) -> np.ndarray:
        """True where bytes may differ between messages of this layout: the stamp, the floats
        and the padding (whose content is garbage in rclpy's serialization)."""
        mask = np.zeros(size, dtype=bool)
        mask[4:12] = True
        for offset, count in self.arrays.values():
            mask[offset:offset + 8 * count] = True
        for start, end in self.padding:
            mask[start:end] = True
        return mask


def _decode_stamps(matrix: np.ndarray) -> np.ndarray:
    sec = np.ascontiguousarray(matrix[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
    nanosec = np.ascontiguousarray(matrix[:, 8:12]).view('<u4')[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nanosec


def _decode_floats(matrix: np.ndarray, offset: int, count: int) -> np.ndarray:
    return np.ascontiguousarray(matrix[:, offset:offset + 8 * count]).view('<f8')


def _fast_groups(raws: list[bytes], msgtype: str, fast: bool = True):
    """[(indices, layout, byte matrix)] of groups decodable by offsets, and the leftovers."""
    if not fast:
        return [], list(range(len(raws)))
    lengths = np.fromiter((len(raw) for raw in raws), dtype=np.int64, count=len(raws))
    leftovers: list[int] = []
    groups = []
    for size in np.unique(lengths):
        indices = np.nonzero(lengths == size)[0]
        while indices.size:
            first = raws[indices[0]]
            layout = _Layout(first, msgtype)
            if not layout.valid:
                leftovers.extend(indices.tolist())
                break
            matrix = np.frombuffer(b''.join(raws[i] for i in indices), dtype=np.uint8)
            matrix = matrix.reshape(indices.size, int(size))
            fixed = ~layout.value_mask(int(size))
            same = np.all(matrix[:, fixed] == matrix[0, fixed], axis=1)
            groups.append((indices[same], layout, matrix[same]))
            indices = indices[~same]  # e.g. another frame_id of the same length: next round
    return groups, leftovers


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def decode_wrenches(raws: list[bytes], typestore=None,
                    fast: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(header.stamp [ns], N x 6 [force.xyz N, torque.xyz N*m]) of raw WrenchStamped CDR."""
    stamps = np.empty(len(raws), dtype=np.int64)
    values = np.empty((len(raws), 6))
    groups, leftovers = _fast_groups(raws, WRENCH_TYPE, fast)
    for indices, layout, matrix in groups:
        stamps[indices] = _decode_stamps(matrix)
        values[indices] = _decode_floats(matrix, *layout.arrays['wrench'])
    typestore = typestore or _typestore()
    for index in leftovers:
        message = _deserialize(typestore, raws[index], WRENCH_TYPE)
        force, torque = message.wrench.force, message.wrench.torque
        stamps[index] = _stamp_ns(message.header)
        values[index] = (force.x, force.y, force.z, torque.x, torque.y, torque.z)
    return stamps, values


def _deserialize(typestore, raw: bytes, msgtype: str):
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except Exception as error:  # noqa: BLE001 - a corrupt message
        raise FishSimError(f'cannot decode a {msgtype} message: {_one_line(error)}') from None


def decode_joint_states(raws: list[bytes], peduncle_joint: str, fin_joint: str,
                        typestore=None,
                        fast: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(header.stamp [ns], N x 6 values, usable mask) of raw JointState CDR.

    Columns: theta, phi [rad], theta_dot, phi_dot [rad/s], tau_drive, T_k [N*m], found by joint
    name. A message without both joints or without all three arrays for them is not usable.
    """
    count = len(raws)
    stamps = np.zeros(count, dtype=np.int64)
    values = np.full((count, 6), np.nan)
    usable = np.zeros(count, dtype=bool)
    groups, leftovers = _fast_groups(raws, JOINT_STATE_TYPE, fast)
    for indices, layout, matrix in groups:
        names = layout.names
        if peduncle_joint not in names or fin_joint not in names:
            continue
        joints = (names.index(peduncle_joint), names.index(fin_joint))
        arrays = [layout.arrays[name] for name in ('position', 'velocity', 'effort')]
        if any(size != len(names) for _, size in arrays):
            leftovers.extend(indices.tolist())  # partial arrays: let the generic path decide
            continue
        stamps[indices] = _decode_stamps(matrix)
        for column, (offset, size) in enumerate(arrays):
            block = _decode_floats(matrix, offset, size)
            values[indices, 2 * column] = block[:, joints[0]]
            values[indices, 2 * column + 1] = block[:, joints[1]]
        usable[indices] = True
    typestore = typestore or _typestore()
    for index in leftovers:
        message = _deserialize(typestore, raws[index], JOINT_STATE_TYPE)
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
    return stamps, values, usable


def decode_parameter_events(raws: list[tuple[int, bytes]], typestore=None):
    """[(stamp or bag time [ns], stamped?, node, name, value, declared?)] of numeric and string
    parameters (value a float or a str)."""
    typestore = typestore or _typestore()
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
                   fin_joint: str = DEFAULT_FIN_JOINT, fast: bool = True) -> Recording:
    """Read joint_states, fin/wrench and /parameter_events of a bag into a Recording.

    Topics are found by name suffix and type (namespaced or remapped names work) unless given.
    fast=False reads and decodes every message through rosbags (the reference the fast paths
    are tested against). Raises FishSimError (one readable line) for a missing, unreadable,
    foreign or empty bag.
    """
    path = Path(path)
    reader, target = _open_reader(path)
    try:
        connections = list(reader.connections)
        joint_conns = _pick_connection(connections, JOINT_STATES_SUFFIX, JOINT_STATE_TYPE,
                                       joint_states_topic, 'joint-states')
        wrench_conns = _pick_connection(connections, WRENCH_SUFFIX, WRENCH_TYPE, wrench_topic,
                                        'wrench')
        if not joint_conns or not wrench_conns:
            missing = [f'{suffix} ({msgtype})' for conns, suffix, msgtype in (
                (joint_conns, JOINT_STATES_SUFFIX, JOINT_STATE_TYPE),
                (wrench_conns, WRENCH_SUFFIX, WRENCH_TYPE)) if not conns]
            raise FishSimError(f'{path} has no {" and no ".join(missing)} topic; its topics: '
                               f'{_describe_topics(connections)}')
        event_conns = [c for c in connections if c.msgtype == PARAMETER_EVENT_TYPE
                       and c.topic.endswith(PARAMETER_EVENTS_SUFFIX)]
        wanted = [*joint_conns, *wrench_conns, *event_conns]
        joint_topic, wrench_topic_name = joint_conns[0].topic, wrench_conns[0].topic
        by_topic = _read_mcap_fast(target, {c.topic for c in wanted}, reader) if fast else None
        if by_topic is None:
            by_topic = _read_raw(reader, wanted, path)
            listed = sum(c.msgcount for c in (*joint_conns, *wrench_conns))
            if not by_topic[joint_topic] and not by_topic[wrench_topic_name] and listed > 0 \
                    and target.is_dir():
                by_topic.update(_read_storage_files(target, {c.topic for c in wanted},
                                                    reader.compression_mode))
    finally:
        reader.close()
    joint_raw = by_topic.get(joint_topic, [])
    wrench_raw = by_topic.get(wrench_topic_name, [])
    if not joint_raw or not wrench_raw:
        empty = [topic for topic, raws in ((joint_topic, joint_raw),
                                           (wrench_topic_name, wrench_raw)) if not raws]
        raise FishSimError(f'{path} has no messages on {" and ".join(empty)}')

    typestore = _typestore()
    joint_stamps, joint_values, usable = decode_joint_states(
        [raw for _, raw in joint_raw], peduncle_joint, fin_joint, typestore, fast)
    if not usable.any():
        raise FishSimError(f'no {joint_topic} message holds position, velocity and effort of '
                           f'joints {peduncle_joint!r} and {fin_joint!r} (--peduncle-joint, '
                           '--fin-joint)')
    wrench_stamps, wrench_values = decode_wrenches([raw for _, raw in wrench_raw], typestore,
                                                   fast)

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
        decode_parameter_events([item for conn in event_conns
                                 for item in by_topic.get(conn.topic, [])], typestore),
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
