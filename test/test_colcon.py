"""The colcon route: build the package, find sim_node like `ros2 run`, and run it."""
from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from geometry_msgs.msg import WrenchStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

REPO = Path(__file__).resolve().parents[1]
#: What setup.py reads: the package sources, its markers and its installed data.
PACKAGE_ENTRIES = ['setup.py', 'setup.cfg', 'package.xml', 'resource', 'fish_sim',
                   'fish_controller', 'config', 'launch', 'msg_docs', 'urdf']
EXECUTABLES = ['sim_node', 'controller_node', 'fishsim']


def colcon_build(workspace: Path) -> Path:
    """Copy the package into workspace/src, `colcon build` it, return the install base."""
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        pytest.fail(f'{colcon} is missing: pip install -r requirements-dev.txt (colcon route)')
    source = workspace / 'src' / 'fish_sim'
    source.mkdir(parents=True)
    for entry in PACKAGE_ENTRIES:
        path = REPO / entry
        if path.is_dir():
            shutil.copytree(path, source / entry,
                            ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
        elif path.exists():
            shutil.copy2(path, source / entry)
    install = workspace / 'install'
    result = subprocess.run(
        [str(colcon), '--log-base', str(workspace / 'log'), 'build',
         '--build-base', str(workspace / 'build'), '--install-base', str(install)],
        cwd=workspace, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f'colcon build failed:\n{result.stdout}\n{result.stderr}'
    return install


def sourced_environment(install: Path) -> dict[str, str]:
    """PYTHONPATH and AMENT_PREFIX_PATH as `source install/setup.bash` sets them."""
    script = f'source {install / "setup.bash"} && echo "$PYTHONPATH" && echo "$AMENT_PREFIX_PATH"'
    result = subprocess.run(['bash', '-c', script], capture_output=True, text=True, timeout=60,
                            env={'PATH': os.environ['PATH'], 'HOME': os.environ.get('HOME', '/')})
    assert result.returncode == 0, result.stderr
    python_path, prefix_path = result.stdout.splitlines()
    return {'PYTHONPATH': python_path, 'AMENT_PREFIX_PATH': prefix_path}


def load_launch_description(launch_file: Path) -> list[dict]:
    """Run generate_launch_description() with launch/launch_ros stand-ins (not installable
    here) that record what each action was given: a launch argument as a dict with its
    'argument' name, a LaunchConfiguration as ('LaunchConfiguration', name), an IfCondition as
    ('IfCondition', its condition)."""
    launch = types.ModuleType('launch')
    launch.LaunchDescription = lambda actions: actions
    launch_actions = types.ModuleType('launch.actions')
    launch_actions.DeclareLaunchArgument = lambda name, **kwargs: dict(kwargs, argument=name)
    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = lambda name, **kwargs: ('LaunchConfiguration', name)
    conditions = types.ModuleType('launch.conditions')
    conditions.IfCondition = lambda condition: ('IfCondition', condition)
    launch.actions, launch.substitutions = launch_actions, substitutions
    launch.conditions = conditions
    launch_ros = types.ModuleType('launch_ros')
    actions = types.ModuleType('launch_ros.actions')
    actions.Node = lambda **kwargs: kwargs
    launch_ros.actions = actions
    stand_ins = {'launch': launch, 'launch.actions': launch_actions,
                 'launch.substitutions': substitutions, 'launch.conditions': conditions,
                 'launch_ros': launch_ros,
                 'launch_ros.actions': actions}
    saved = {name: sys.modules.get(name) for name in stand_ins}
    sys.modules.update(stand_ins)
    try:
        spec = importlib.util.spec_from_file_location('fish_launch', launch_file)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module.generate_launch_description()
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name)
            else:
                sys.modules[name] = module


def test_colcon_build_installs_runnable_nodes(ros, tmp_path, monkeypatch):
    """colcon build; sim_node from <prefix>/lib/fish_sim answers a command; data installed."""
    install = colcon_build(tmp_path / 'ws')
    sourced = sourced_environment(install)
    # The message packages live in the venv's ament prefix; the install comes first.
    sourced['AMENT_PREFIX_PATH'] += os.pathsep + sys.prefix
    monkeypatch.setenv('AMENT_PREFIX_PATH', sourced['AMENT_PREFIX_PATH'])

    prefix = Path(get_package_prefix('fish_sim'))
    assert prefix == install / 'fish_sim'  # isolated layout: one prefix per package
    for name in EXECUTABLES:
        assert os.access(prefix / 'lib' / 'fish_sim' / name, os.X_OK), name
    share = Path(get_package_share_directory('fish_sim'))
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'fish.yaml').read_text() == (REPO / 'config/fish.yaml').read_text()
    assert (share / 'launch' / 'fish.launch.py').read_text() == (
        REPO / 'launch/fish.launch.py').read_text()
    urdf = share / 'urdf' / 'fish.urdf'
    assert urdf.read_text() == (REPO / 'urdf/fish.urdf').read_text()

    # The installed copy is what runs, not the editable one in the venv (cwd: `-c` puts it
    # first on sys.path).
    where = subprocess.run(
        [sys.executable, '-c', 'import fish_sim.sim_node as m; print(m.__file__)'],
        env=dict(os.environ, **sourced), cwd=tmp_path, capture_output=True, text=True,
        timeout=60)
    assert Path(where.stdout.strip()).is_relative_to(install), where.stdout + where.stderr

    # The installed launch file starts both nodes with the installed config (by default), in
    # the namespace and on the clock its arguments say, and (by default) robot_state_publisher
    # with the installed URDF in the same namespace, on the same clock.
    actions = load_launch_description(share / 'launch' / 'fish.launch.py')
    arguments = {a['argument']: a for a in actions if 'argument' in a}
    nodes = [a for a in actions if a.get('package') == 'fish_sim']
    config = share / 'config' / 'fish.yaml'
    assert set(arguments) == {'namespace', 'use_sim_time', 'params_file', 'robot_state_publisher'}
    assert Path(arguments['params_file']['default_value']) == config
    assert arguments['namespace']['default_value'] == ''
    assert arguments['use_sim_time']['default_value'] == 'false'
    assert arguments['robot_state_publisher']['default_value'] == 'true'
    assert arguments['robot_state_publisher']['choices'] == ['true', 'false']
    (state_publisher,) = [a for a in actions if a.get('package') == 'robot_state_publisher']
    assert state_publisher['executable'] == 'robot_state_publisher'
    assert state_publisher['namespace'] == ('LaunchConfiguration', 'namespace')
    assert state_publisher['parameters'] == [
        {'robot_description': urdf.read_text(),
         'use_sim_time': ('LaunchConfiguration', 'use_sim_time')}]
    assert state_publisher['condition'] == (
        'IfCondition', ('LaunchConfiguration', 'robot_state_publisher'))
    assert len(actions) == len(arguments) + len(nodes) + 1
    node_names = {key.rsplit('/', 1)[-1] for key in yaml.safe_load(config.read_text())}
    assert {node['name'] for node in nodes} == node_names == {'controller_node', 'sim_node'}
    for node in nodes:
        assert node['package'] == 'fish_sim'
        assert os.access(prefix / 'lib' / 'fish_sim' / node['executable'], os.X_OK)
        assert node['namespace'] == ('LaunchConfiguration', 'namespace')
        assert node['parameters'] == [('LaunchConfiguration', 'params_file'),
                                      {'use_sim_time': ('LaunchConfiguration', 'use_sim_time')}]
        assert 'condition' not in node  # the fish nodes always start

    sim = ros.start_command(
        [str(prefix / 'lib' / 'fish_sim' / 'sim_node'), '--ros-args', '--params-file',
         str(config)], 'colcon_sim_node', env=sourced)
    publisher = ros.publisher(JointTrajectory, 'peduncle/command')
    wrenches = ros.collect(WrenchStamped, 'fin/wrench')
    ros.wait_for_subscribers(publisher)
    ros.wait_for_publishers('fin/wrench')
    message = JointTrajectory(joint_names=['peduncle_joint'], points=[JointTrajectoryPoint(
        positions=[0.1], velocities=[2.0], accelerations=[0.0])])
    message.header.stamp.sec = 42
    publisher.publish(message)
    ros.spin_until(lambda: any(w.header.stamp.sec == 42 for w in wrenches), what='the wrench')
    # v = r*theta_dot > 0: the plate-normal force N = -c*v*|v| < 0 and force.y = -N*cos(alpha)
    # > 0, the water pushing the fin back toward +y (msg_docs/topics.md).
    assert wrenches[-1].wrench.force.y > 0.0
    assert sim.stop(signal.SIGINT) == 0
