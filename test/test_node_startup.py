"""Node start-up errors are one line, exit 2; Ctrl-C under traffic ends without FATAL logs."""
from __future__ import annotations

import os
import signal
import subprocess

import pytest
from geometry_msgs.msg import WrenchStamped

from ros_harness import executable


@pytest.mark.parametrize('node', ['sim_node', 'controller_node'])
@pytest.mark.parametrize('case', ['missing_params_file', 'bad_executor'])
def test_startup_error_is_one_line(tmp_path, node, case):
    env = dict(os.environ, ROS_DOMAIN_ID='0', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    args = [executable(node)]
    if case == 'missing_params_file':
        args += ['--ros-args', '--params-file', str(tmp_path / 'nope.yaml')]
    else:
        env['FISH_SIM_EXECUTOR'] = 'threads'
    result = subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: cannot start:'), result.stderr
    assert ('nope.yaml' if case == 'missing_params_file' else 'FISH_SIM_EXECUTOR') in lines[0]


def test_sigint_under_1khz_traffic_logs_no_fatal(ros):
    """The signal only sets a flag: no callback runs against a shut-down context."""
    wrenches = ros.collect(WrenchStamped, 'fin/wrench')
    controller = ros.start('controller_node', params={'rate': 1000.0})
    for round_ in range(4):
        sim = ros.start('sim_node')
        count = len(wrenches)
        ros.spin_until(lambda: len(wrenches) > count + 200, what='1 kHz traffic')
        code = sim.stop(signal.SIGINT if round_ % 2 == 0 else signal.SIGTERM)
        log = sim.log()
        assert code == 0, log
        assert 'FATAL' not in log and 'Traceback' not in log, log
    assert controller.stop(signal.SIGINT) == 0
    assert 'FATAL' not in controller.log()
