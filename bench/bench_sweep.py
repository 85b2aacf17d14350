"""The default sweep grid (120 cases) through the real nodes, bags and figures included.

Prints wall time beside the simulated time (what a real-time run would take) and the offline
(vectorised model) run of the same grid, all in one run.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def fishsim(*args: str) -> float:
    started = time.monotonic()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    subprocess.run([str(Path(sys.executable).parent / 'fishsim'), *args], check=True, env=env,
                   stdout=subprocess.DEVNULL)
    return time.monotonic() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--processes', action='store_true',
                        help='node executables as subprocesses instead of composed workers')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'sweep'
        extra = ['--processes'] if args.processes else []
        wall = fishsim('sweep', '--out', str(out), '--workers', str(args.workers), *extra)
        simulated = sum(json.loads(p.read_text())['sim_s'] for p in out.glob('bags/*/case.json'))
        with open(out / 'sweep.csv') as handle:
            cases = sum(1 for _ in csv.DictReader(handle))
        bags = len(list(out.glob('bags/case_*/metadata.yaml')))
        figures = len(list(out.glob('*_sweep.png')))
        offline = fishsim('sweep', '--offline', '--out', str(Path(tmp) / 'offline'))
    print(f'# default grid, {cases} cases, {bags} bags, {figures} figures; '
          f'{args.workers} workers, {"processes" if args.processes else "composed"}; '
          f'{os.cpu_count()} cores, {time.strftime("%Y-%m-%d")}')
    print('| run | wall [s] | real-time factor |')
    print('|---|---|---|')
    print(f'| real time (simulated time of the cases) | {simulated:.0f} | 1 |')
    print(f'| fishsim sweep through the nodes | {wall:.1f} | {simulated / wall:.1f} |')
    print(f'| fishsim sweep --offline (vectorised model) | {offline:.1f} | '
          f'{simulated / offline:.0f} |')
    print(f'target: <= 60 s through the nodes: {"met" if wall <= 60 else "NOT met"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
