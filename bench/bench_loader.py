"""How fast `load_recording` reads a 60 s, 200 Hz bag in each storage and compression.

The bag holds what `fishsim record` records of a run: joint_states, fin/wrench and
peduncle/command at 200 Hz each, and a few /parameter_events. It is written with rosbags'
Writer (so the numbers do not depend on our own writer) and read back with
`fish_sim.analysis.load_recording`; medians of several repeats. Prints a table, asserts nothing.

    python bench/bench_loader.py [--seconds 60] [--rate 200] [--repeats 5]
"""
from __future__ import annotations

import argparse
import inspect
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fish_sim.analysis import load_recording

STORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
COMMAND = 'trajectory_msgs/msg/JointTrajectory'
PARAMETER_EVENT = 'rcl_interfaces/msg/ParameterEvent'
T0_NS = 1_700_000_000_000_000_000

#: (label, storage, compression mode)
VARIANTS = [
    ('mcap', 'mcap', None),
    ('mcap, storage zstd', 'mcap', 'storage'),
    ('mcap, message zstd', 'mcap', 'message'),
    ('mcap, file zstd', 'mcap', 'file'),
    ('sqlite3', 'sqlite3', None),
]


def _header(ns: int, frame_id: str = ''):
    types = STORE.types
    stamp = types['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)
    return types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)


def messages(ns: int, t: float) -> dict[str, bytes]:
    """The three data messages of one sample, serialized."""
    types = STORE.types
    theta, theta_dot = 0.35 * math.sin(2 * math.pi * t), 0.35 * 2 * math.pi * math.cos(
        2 * math.pi * t)
    joints = types[JOINT_STATE](
        header=_header(ns), name=['peduncle_joint', 'caudal_fin_joint'],
        position=np.array([theta, -0.2 * theta]), velocity=np.array([theta_dot, 0.1]),
        effort=np.array([0.01, 0.02]))
    vector = types['geometry_msgs/msg/Vector3']
    wrench = types[WRENCH](header=_header(ns, 'base_link'), wrench=types[
        'geometry_msgs/msg/Wrench'](force=vector(x=0.004, y=-0.1 * theta, z=0.0),
                                    torque=vector(x=0.0, y=0.0, z=0.013 * theta)))
    point = types['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=np.array([theta]), velocities=np.array([theta_dot]),
        accelerations=np.array([0.0]), effort=np.array([]),
        time_from_start=types['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    command = types[COMMAND](header=_header(ns), joint_names=['peduncle_joint'], points=[point])
    return {'/joint_states': STORE.serialize_cdr(joints, JOINT_STATE),
            '/fin/wrench': STORE.serialize_cdr(wrench, WRENCH),
            '/peduncle/command': STORE.serialize_cdr(command, COMMAND)}


def parameter_event(ns: int, value: float) -> bytes:
    types = STORE.types
    parameter_value = types['rcl_interfaces/msg/ParameterValue'](
        type=3, bool_value=False, integer_value=0, double_value=value, string_value='',
        byte_array_value=np.array([], dtype=np.uint8), bool_array_value=np.array([], dtype=bool),
        integer_array_value=np.array([], dtype=np.int64), double_array_value=np.array([]),
        string_array_value=[])
    parameter = types['rcl_interfaces/msg/Parameter'](name='joint_stiffness',
                                                      value=parameter_value)
    event = types[PARAMETER_EVENT](
        stamp=types['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
        node='/sim_node', new_parameters=[], deleted_parameters=[],
        changed_parameters=[parameter])
    return STORE.serialize_cdr(event, PARAMETER_EVENT)


def write_bag(path: Path, storage: str, mode: str | None, seconds: float, rate: float) -> int:
    """The bag; returns its message count."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if mode is not None:
        writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    count = 0
    with writer:
        connections = {topic: writer.add_connection(topic, msgtype, typestore=STORE)
                       for topic, msgtype in (('/peduncle/command', COMMAND),
                                              ('/joint_states', JOINT_STATE),
                                              ('/fin/wrench', WRENCH),
                                              ('/parameter_events', PARAMETER_EVENT))}
        for i in range(int(seconds * rate)):
            ns = T0_NS + round(i * 1e9 / rate)
            if i % int(10 * rate) == 0:  # a stiffness change every 10 s
                writer.write(connections['/parameter_events'], ns,
                             parameter_event(ns, 0.1 + 0.01 * i / rate))
                count += 1
            for topic, raw in messages(ns, i / rate).items():
                writer.write(connections[topic], ns + 1_000_000, raw)
                count += 1
    return count


def median_load(path: Path, repeats: int, **kwargs) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        load_recording(path, **kwargs)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate', type=float, default=200.0)
    parser.add_argument('--repeats', type=int, default=5)
    args = parser.parse_args()
    # Loaders before the one read path had load_recording(fast=False) (rosbags' reader and
    # deserializer instead of a hand-written MCAP scanner and CDR decoder): shown for them.
    has_fast = 'fast' in inspect.signature(load_recording).parameters
    print(f'# load_recording, {args.seconds:g} s at {args.rate:g} Hz; {os.cpu_count()} cores, '
          f'load {os.getloadavg()[0]:.1f}, median of {args.repeats}')
    extra = ' load fast=False [s] |' if has_fast else ''
    print(f'| storage | messages | MB | load [s] |{extra}')
    print('|---|---|---|---|' + ('---|' if has_fast else ''))
    with tempfile.TemporaryDirectory() as work:
        for label, storage, mode in VARIANTS:
            bag = Path(work) / label.replace(',', '').replace(' ', '_')
            count = write_bag(bag, storage, mode, args.seconds, args.rate)
            size = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
            row = f'| {label} | {count} | {size:.1f} | {median_load(bag, args.repeats):.3f} |'
            if has_fast:
                row += f' {median_load(bag, args.repeats, fast=False):.3f} |'
            print(row, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
