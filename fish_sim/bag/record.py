"""`fishsim record`: record topics into a rosbag2 directory, like `ros2 bag record`."""
from __future__ import annotations

import argparse
import sys
import time

from fish_sim.bag.recover import recover
from fish_sim.bag.writer import COMPRESSION_FORMATS, COMPRESSION_MODES, STORAGES, BagWriter
from fish_sim.errors import FishSimError

#: The recorder flushes twice a second, so a SIGKILL loses less than the last second.
FLUSH_PERIOD = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('topics', nargs='*', metavar='TOPIC',
                        help='topics to record (default: peduncle/command, joint_states, '
                             'fin/wrench, /parameter_events)')
    parser.add_argument('-a', '--all', action='store_true', help='record every topic')
    parser.add_argument('-o', '--output', help='bag directory to create (default: '
                        'rosbag2_YYYY_MM_DD-HH_MM_SS); an existing path is refused')
    parser.add_argument('-s', '--storage', choices=sorted(STORAGES), default='mcap',
                        help='storage format (default: mcap)')
    parser.add_argument('--compression-mode', choices=['none', *COMPRESSION_MODES],
                        default='none', help='file, message or (MCAP only) storage compression')
    parser.add_argument('--compression-format', choices=sorted(COMPRESSION_FORMATS),
                        help='compressor for --compression-mode')
    parser.add_argument('-d', '--duration', type=float, metavar='SECONDS',
                        help='stop after this many seconds (default: until Ctrl-C/SIGTERM)')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='stamp messages with /clock time instead of the system clock')
    parser.add_argument('--recover', metavar='DIR',
                        help='rewrite the bag a killed recorder left in DIR as a complete bag, '
                             'then exit')


def default_output() -> str:
    """ros2 bag's default name, from local time."""
    return time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def run(args: argparse.Namespace) -> int:
    if args.recover is not None:
        count = recover(args.recover, args.compression_mode, args.compression_format)
        print(f'recovered {count} messages into {args.recover}', file=sys.stderr)
        return 0
    if args.all and args.topics:
        raise FishSimError('give topics or --all, not both')
    if args.duration is not None and not args.duration > 0.0:
        raise FishSimError(f'--duration must be > 0 s, got {args.duration}')
    # Import rclpy only now: --recover and argument errors work without a ROS environment.
    from fish_sim.bag.recorder_node import DEFAULT_TOPICS, record

    topics = None if args.all else (args.topics or list(DEFAULT_TOPICS))
    writer = BagWriter(args.output or default_output(), args.storage, args.compression_mode,
                       args.compression_format, flush_period=FLUSH_PERIOD)
    code = record(writer, topics, args.duration, args.use_sim_time)
    counts = ', '.join(f'{topic}: {n}' for topic, n in sorted(writer.topic_counts.items()))
    print(f'recorded {writer.message_count} messages into {writer.path} ({counts or "no topics"})',
          file=sys.stderr)
    return code
