"""How fast `fishsim demo` runs the nodes: the free-swimming demo beside its baselines.

Each round runs, one after the other, the commands a user types (each a fresh process, its
nodes the installed executables unless `--composed`):
- `fishsim demo --body-model free` (60 s of the Fig. 6 drive from rest), as processes;
- the same with `--clock-step 1` (a /clock every command period: how the demo stepped before);
- the same `--composed`;
- the tethered demo (`fishsim demo`, the paper's fish held still), as processes.
The figure is the demo's own real-time factor (run.json: simulated seconds / wall seconds of the
stepping, bag writing included; start-up and analysis left out). Printed: the median and
[min ... max] over the rounds of each subject, and the ratio to the one-period steps within
each round. Asserts nothing.

    python bench/bench_demo.py [--rounds 3] [--duration 60]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SUBJECTS = {
    'free, processes': ['--body-model', 'free'],
    'free, processes, --clock-step 1': ['--body-model', 'free', '--clock-step', '1'],
    'free, --composed': ['--body-model', 'free', '--composed'],
    'tethered, processes': ['--cycles', '10'],
}
BASELINE = 'free, processes, --clock-step 1'


def demo(out: Path, args: list[str], duration: float) -> float:
    """One `fishsim demo` run; its real-time factor."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    extra = ['--duration', str(duration)] if '--body-model' in args else []
    subprocess.run([sys.executable, '-m', 'fish_sim.cli', 'demo', '--out', str(out), *args,
                    *extra], check=True, env=env, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return json.loads((out / 'run.json').read_text())['real_time_factor']


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated seconds of a free run')
    args = parser.parse_args()
    factors: dict[str, list[float]] = {name: [] for name in SUBJECTS}
    with tempfile.TemporaryDirectory() as folder:
        for round_ in range(args.rounds):
            for index, (name, options) in enumerate(SUBJECTS.items()):
                factors[name].append(demo(Path(folder) / f'{round_}_{index}', options,
                                          args.duration))
            print(f'round {round_ + 1}: ' + ', '.join(
                f'{name} {values[-1]:.2f}x' for name, values in factors.items()),
                file=sys.stderr)
    print(f'# fishsim demo real-time factor, {args.rounds} rounds, free runs {args.duration:g} s '
          f'simulated, {os.cpu_count()} cores, {time.strftime("%Y-%m-%d")}, load '
          f'{os.getloadavg()[0]:.1f}')
    print('| subject | real time, median [min ... max] | / one-period steps, same round |')
    print('|---|---|---|')
    for name, values in factors.items():
        ratios = [v / b for v, b in zip(values, factors[BASELINE])]
        print(f'| {name} | {statistics.median(values):.2f}x [{min(values):.2f} ... '
              f'{max(values):.2f}] | {statistics.median(ratios):.2f} [{min(ratios):.2f} ... '
              f'{max(ratios):.2f}] |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
