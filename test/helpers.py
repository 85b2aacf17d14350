"""Helpers shared by the CLI tests: run `fishsim`, read its CSVs, check its figures."""
from __future__ import annotations

import csv
import os
import subprocess
from pathlib import Path

from matplotlib import image

from ros_harness import executable

FISHSIM = executable('fishsim')


def fishsim(*args: str, timeout: float = 300.0, **kwargs) -> subprocess.CompletedProcess:
    """The installed `fishsim` with discovery kept on this host; output captured as text."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([FISHSIM, *args], capture_output=True, text=True, timeout=timeout,
                          env=env, **kwargs)


def read_csv(path: Path) -> list[dict]:
    with open(path) as handle:
        return list(csv.DictReader(handle))


def assert_png(path: Path, min_height: int = 200, min_width: int = 300) -> None:
    """A real figure: not tiny, not blank."""
    assert path.stat().st_size > 10_000, f'{path} looks empty'
    pixels = image.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > min_height and pixels.shape[1] > min_width
    assert pixels[..., :3].std() > 0.05, f'{path} is a blank image'


def assert_user_error(result: subprocess.CompletedProcess) -> None:
    """A user error as the CLI documents it: exit code 2, one stderr line, no traceback."""
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert 'Traceback' not in result.stderr


#: One quick quasi-static case through the nodes, for the resume tests.
SMALL_SWEEP = ['--amplitude', '0.3', '--frequency', '2.0', '--joint-stiffness', '0.2',
               '--workers', '1', '--no-plots', '--cycles', '1']


def finished_small_sweep(out: Path) -> tuple[list[str], str]:
    """Run SMALL_SWEEP into `out`; returns its arguments and the sweep.csv it wrote."""
    args = ['sweep', '--out', str(out), *SMALL_SWEEP]
    result = fishsim(*args)
    assert result.returncode == 0, result.stderr
    return args, (out / 'sweep.csv').read_text()
