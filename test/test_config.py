"""config/fish.yaml: both nodes start with it and hold exactly its values; bad files fail."""
from __future__ import annotations

import math
import py_compile
import signal
import subprocess
from pathlib import Path

import pytest
import yaml

from ros_harness import executable

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'fish.yaml'
#: Declared by rclpy itself; left to the launch file or command line.
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


def node_parameters() -> dict[str, dict]:
    """node name -> its ros__parameters in config/fish.yaml."""
    return {name.lstrip('/'): section['ros__parameters']
            for name, section in yaml.safe_load(CONFIG.read_text()).items()}


def test_config_is_the_fig6_case():
    """A = pi/9, f = 1 Hz, k = 0.1 N*m/rad, Table-1 geometry (DESIGN.md section 1)."""
    config = node_parameters()
    assert config['controller_node']['amplitude'] == math.pi / 9
    assert config['controller_node']['frequency'] == 1.0
    assert config['sim_node']['joint_stiffness'] == 0.1
    table1 = {'peduncle_length': 0.1, 'fin_length': 0.06, 'fin_height': 0.05, 'fin_mass': 0.02,
              'water_density': 1000.0, 'drag_coefficient': 1.6}
    assert {name: config['sim_node'][name] for name in table1} == table1


def test_nodes_read_every_parameter_of_the_config(ros):
    """Each node declares exactly the file's parameters and holds its values after startup."""
    config = node_parameters()
    procs = {name: ros.start(name, '--params-file', str(CONFIG)) for name in config}
    for name, values in config.items():
        declared = set(ros.list_parameters(f'/{name}')) - RCLPY_PARAMETERS
        assert declared == set(values), name
        held = ros.get_parameters(f'/{name}', sorted(values))
        for key, value in values.items():  # types too: 1.0 must stay a double
            assert held[key] == value and type(held[key]) is type(value), (name, key)
    for name, proc in procs.items():
        assert proc.stop(signal.SIGINT) == 0, proc.log()


@pytest.mark.parametrize('node, section', [
    ('sim_node', {'joint_stiffness': -1.0}),  # outside the descriptor's range
    ('sim_node', {'joint_stiffness': 0.0}),  # in the inclusive range, caught by the node
    ('controller_node', {'frequency': 0.0}),
    ('controller_node', {'rate': 200}),  # an integer for a double parameter
])
def test_bad_params_file_fails_with_one_line(ros, tmp_path, node, section):
    """The node exits 2 with one 'error: cannot start:' line naming the parameter."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({f'/{node}': {'ros__parameters': section}}))
    result = subprocess.run([executable(node), '--ros-args', '--params-file', str(bad)],
                            env=ros.env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: cannot start: '), result.stderr
    assert next(iter(section)) in lines[0]
    assert 'Traceback' not in result.stdout + result.stderr


def test_launch_file_compiles(tmp_path):
    """launch/ cannot run here (no launch/launch_ros wheels); test_colcon runs its function
    against the installed tree with stand-ins."""
    py_compile.compile(str(REPO / 'launch' / 'fish.launch.py'), cfile=str(tmp_path / 'l.pyc'),
                       doraise=True)
