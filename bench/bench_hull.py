"""Speed of the free-swimming model (fish_sim.physics): the per-command stepper and the batch map.

Prints markdown tables: microseconds per command of FreeSwimmer.step at 200 Hz commands (the
Fig. 6 drive, from rest) beside fish_sim.physics.fin.fin_state (the tethered quasi-static fin) in
the same run; then a map of drive cases (amplitude x frequency) through simulate_free (from rest)
and steady_free (the periodic steady state by shooting), in cases per second. Each timing is
repeated --repeat times: the median and the spread (min - max) are printed (the machine is
shared).
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from fish_sim.physics.fin import FinParameters, fin_state, peduncle_kinematics  # noqa: E402
from fish_sim.physics import FreeSwimmer, HullParameters, simulate_free, steady_free  # noqa
from fish_sim.physics.motion import Drive  # noqa: E402


def timed(function, repeat: int) -> tuple[list[float], object]:
    """(the `repeat` durations [s], last result)."""
    times, result = [], None
    for _ in range(repeat):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return times, result


def spread(times: list[float], scale: float, digits: int = 1) -> str:
    """'median (min - max)' of times*scale."""
    values = [t * scale for t in times]
    return (f'{statistics.median(values):.{digits}f} ({min(values):.{digits}f} - '
            f'{max(values):.{digits}f})')


RATE = 200.0  # [Hz] commands


def fig6_commands(commands: int) -> tuple[list, list, list]:
    """theta, theta_dot, theta_ddot of eq. (1) (A = pi/9, f = 1 Hz) at `commands` + 1 samples."""
    t = np.arange(commands + 1) / RATE
    return tuple(x.tolist() for x in peduncle_kinematics(t, math.pi / 9, 1.0))


def free_steps(commands: int):
    """A function that runs FreeSwimmer.step over the Fig. 6 commands from rest: the free
    sim_node's physics, `commands` times."""
    theta, theta_dot, theta_ddot = fig6_commands(commands)
    dt = 1.0 / RATE

    def free() -> None:
        swimmer = FreeSwimmer(HullParameters())
        swimmer.evaluate(theta[0], theta_dot[0], theta_ddot[0])
        step = swimmer.step
        for i in range(1, commands + 1):
            step(dt, theta[i - 1], theta_dot[i - 1], theta_ddot[i - 1], theta[i], theta_dot[i],
                 theta_ddot[i])
    return free


def bench_stepper(repeat: int, commands: int) -> None:
    theta, theta_dot, theta_ddot = fig6_commands(commands)
    dt = 1.0 / RATE
    free = free_steps(commands)

    fin = FinParameters()

    def tethered() -> None:
        for i in range(1, commands + 1):
            fin_state(fin, theta[i], theta_dot[i], theta_ddot[i])

    print(f'## Per-command path: A = pi/9, f = 1 Hz, 200 Hz commands, {commands} a run, '
          f'{repeat} runs\n')
    print('| path | RK4 sub-steps a command | us per command, median (min - max) |')
    print('|---|---|---|')
    free_times, _ = timed(free, repeat)
    tethered_times, _ = timed(tethered, repeat)
    substeps = FreeSwimmer(HullParameters()).substeps(
        dt, *(Drive(theta[i], theta_dot[i], theta_ddot[i]) for i in (0, 1)))
    print(f'| FreeSwimmer.step (body_model free) | {substeps} | '
          f'{spread(free_times, 1e6 / commands)} |')
    print(f'| fin.fin_state (tethered, quasi-static) | - | '
          f'{spread(tethered_times, 1e6 / commands)} |')
    print()


def bench_map(repeat: int, duration: float, samples: int) -> None:
    amplitude, frequency = np.meshgrid(np.linspace(0.1, 0.6, 40), np.linspace(0.5, 2.0, 25),
                                       indexing='ij')
    cases = amplitude.size
    print(f'## Batch map: {cases} cases (A 0.1-0.6 rad x f 0.5-2 Hz), {samples} RK4 steps a '
          f'cycle, {repeat} runs\n')
    print('| path | cycles a case (max) | run [s], median (min - max) | cases/s (median) | '
          'settled | mean u range [m/s] |')
    print('|---|---|---|---|---|---|')
    for label, run in (
            (f'simulate_free, {duration:g} s from rest',
             lambda: simulate_free(HullParameters(), None, amplitude, frequency, 0.0, duration,
                                   samples)),
            ('steady_free (shooting, 4 columns a case a Newton cycle)',
             lambda: steady_free(HullParameters(), None, amplitude, frequency, 0.0, samples))):
        times, result = timed(run, repeat)
        stats = result.statistics
        print(f'| {label} | {int(stats.cycles.max())} | {spread(times, 1.0, 2)} | '
              f'{cases / statistics.median(times):.0f} | {int(stats.settled.sum())} | '
              f'{stats.mean_surge.min():.4f} - {stats.mean_surge.max():.4f} |')
    print()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3, help='runs per timing (default 3)')
    parser.add_argument('--commands', type=int, default=4000,
                        help='commands per stepper run (default 4000)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated seconds of the map (default 60)')
    parser.add_argument('--samples', type=int, default=50,
                        help='RK4 steps a cycle of the map (default 50)')
    args = parser.parse_args()
    if args.repeat < 1 or args.commands < 1 or args.samples < 4 or not args.duration > 0.0:
        parser.error('--repeat, --commands must be >= 1, --samples >= 4, --duration > 0')
    bench_stepper(args.repeat, args.commands)
    bench_map(args.repeat, args.duration, args.samples)
    return 0


if __name__ == '__main__':
    sys.exit(main())
