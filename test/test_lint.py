"""flake8 over the package, tests and benchmarks (ament_flake8's 99 columns, setup.cfg)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_flake8_clean():
    paths = ['fish_sim', 'fish_controller', 'test', 'bench', 'launch', 'setup.py']
    result = subprocess.run([sys.executable, '-m', 'flake8', *paths], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
