"""`--ros-args` of the fishsim subcommands that run a node (record, play), as every ROS 2 tool
takes them: the arguments after `--ros-args`, up to a `--`, go to that node's rclpy.init."""
from __future__ import annotations

import argparse
import re

from fish_sim.errors import FishSimError

FLAG = '--ros-args'
#: rcl's end of a --ros-args section: what follows belongs to the program again.
END = '--'
#: rcl's error texts end with the C source location of each frame (", at .../arguments.c:380").
_SOURCE_LOCATION = re.compile(r', at \S+:\d+')


def add_argument(parser: argparse.ArgumentParser) -> None:
    """The option, for the help text and the parse; its values never start with FLAG."""
    parser.add_argument(
        FLAG, dest='ros_args', nargs=argparse.REMAINDER, default=[], metavar='ROS_ARG',
        help='ROS arguments of the node, as for any ROS 2 node, up to a "--" or the end of the '
             'line: -r __ns:=/fish1, -r FROM:=TO, -p use_sim_time:=true, --params-file FILE, '
             '--log-level LEVEL (default: none)')


def to_the_end(argv: list[str]) -> list[str]:
    """`argv` with every `--ros-args ... [--]` section joined into one at the end, where the
    option's REMAINDER takes it; what follows a `--` stays fishsim's own argument."""
    own: list[str] = []
    ros: list[str] | None = None
    in_section = False
    for arg in argv:
        if arg == FLAG:
            in_section = True
            ros = ros if ros is not None else []
        elif in_section and arg == END:
            in_section = False
        elif in_section:
            ros.append(arg)
        else:
            own.append(arg)
    return own if ros is None else [*own, FLAG, *ros]


def init_args(ros_args: list[str]) -> list[str]:
    """The `args` of rclpy.init for `ros_args`; FishSimError with one line if rcl cannot parse
    them, checked before any node, context or bag exists."""
    for option, value in zip(ros_args, ros_args[1:]):
        # rcl would print a warning line of its own before its error.
        if option in ('-r', '--remap') and value.startswith('__ns:='):
            namespace = value.partition(':=')[2]
            if not namespace.startswith('/'):
                raise FishSimError(f'bad --ros-args: the namespace must be absolute: '
                                   f'-r __ns:=/{namespace}')
    args = ['fishsim', FLAG, *ros_args]
    # Imported only now: argument errors of fishsim itself need no ROS environment.
    from rclpy.utilities import remove_ros_args
    try:
        remove_ros_args(args)  # rcl's own parse of every ROS argument, quietly
    except RuntimeError as error:  # RCLInvalidROSArgsError, UnknownROSArgsError
        if type(error).__name__ == 'UnknownROSArgsError':
            raise FishSimError(f'bad --ros-args: unknown ROS arguments {error}') from None
        text = _SOURCE_LOCATION.sub('', str(error)).removeprefix(
            'Failed to parse ROS arguments: ')
        raise FishSimError(f'bad --ros-args: {" ".join(text.split())}') from None
    return args
