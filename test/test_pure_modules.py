"""The physics and analysis modules are pure: importing them pulls in no rclpy."""
from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize('module', ['fish_sim.model', 'fish_sim.dynamics',
                                    'fish_controller.oscillator', 'fish_sim.analysis'])
def test_module_imports_no_rclpy(module):
    code = f'import sys, {module}; sys.exit(1 if "rclpy" in sys.modules else 0)'
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr or f'{module} imported rclpy'
