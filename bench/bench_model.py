"""Benchmark of the quasi-static model: fin_response (numpy) and fin_state (math) vs bare kernels.

Prints one table: throughput of the model's vectorised path (samples/s) and scalar path
(calls/s) for a Table-1 case and a soft-joint case where eq. (8) folds, beside a baseline of the
same arithmetic without any bookkeeping (a fixed number of plain Newton steps, no safeguards, no
root choice, no checks), vectorised and in pure `math`. Medians of several repeats; the machine
is described first. Optionally the same for an older fin model from git (--compare REV).

    python bench/bench_model.py [--samples 1000000] [--repeats 5] [--calls 20000] [--compare REV]
"""
from __future__ import annotations

import argparse
import importlib.util
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from types import ModuleType
from typing import Callable

import numpy as np

from fish_sim.physics import fin as model

#: (label, A [rad], f [Hz], k [N*m/rad])
CASES = [
    ('Table 1: A=pi/9, f=1 Hz, k=0.1', math.pi / 9, 1.0, 0.1),
    ('soft: A=2pi/9, f=2 Hz, k=0.02', 2 * math.pi / 9, 2.0, 0.02),
]

#: Newton steps of the baselines: what the model needs on the Table-1 case (2-3) plus one.
BASELINE_STEPS = 4


def machine() -> str:
    """nproc, CPU model, Python and numpy versions, load average."""
    cpu = 'unknown CPU'
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    load = ', '.join(f'{value:.2f}' for value in os.getloadavg())
    return (f'{os.cpu_count()} CPUs ({cpu}); Python {platform.python_version()}, '
            f'numpy {np.__version__}; load average {load}')


def median_seconds(function: Callable[[], object], repeats: int) -> float:
    """Median wall time of `repeats` calls, after one warm-up call."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def baseline_vector(params: model.FinParameters, theta, theta_dot, theta_ddot):
    """Eqs. (2)-(9) in plain numpy with BASELINE_STEPS unsafeguarded Newton steps."""
    r = params.lever_arm
    half_chord = 0.5 * params.fin_length
    compliance = half_chord / params.joint_stiffness
    velocity = r * theta_dot
    inertia_force = -params.fin_mass * r * theta_ddot
    drag = params.drag_factor * velocity * np.abs(velocity)
    beta = compliance * inertia_force
    gamma = compliance * drag
    phi = beta - gamma * np.cos(beta) ** 2
    for _ in range(BASELINE_STEPS):
        cos_phi = np.cos(phi)
        phi = phi - (phi - beta + gamma * cos_phi * cos_phi) / (
            1.0 - 2.0 * gamma * np.sin(phi) * cos_phi)
    cos_phi = np.cos(phi)
    resistance = -drag * cos_phi
    alpha = theta + phi
    return (phi, alpha, velocity, inertia_force, resistance,
            (inertia_force + resistance * cos_phi) * half_chord, -drag * np.sin(alpha),
            -resistance * velocity, -r * (inertia_force + resistance))


def baseline_scalar(params: model.FinParameters, theta: float, theta_dot: float,
                    theta_ddot: float):
    """The same arithmetic for one sample in pure math."""
    r = params.lever_arm
    half_chord = 0.5 * params.fin_length
    compliance = half_chord / params.joint_stiffness
    velocity = r * theta_dot
    inertia_force = -params.fin_mass * r * theta_ddot
    drag = params.drag_factor * velocity * abs(velocity)
    beta = compliance * inertia_force
    gamma = compliance * drag
    cos_phi = math.cos(beta)
    phi = beta - gamma * cos_phi * cos_phi
    for _ in range(BASELINE_STEPS):
        cos_phi = math.cos(phi)
        phi -= (phi - beta + gamma * cos_phi * cos_phi) / (
            1.0 - 2.0 * gamma * math.sin(phi) * cos_phi)
    cos_phi = math.cos(phi)
    resistance = -drag * cos_phi
    alpha = theta + phi
    return (phi, alpha, velocity, inertia_force, resistance,
            (inertia_force + resistance * cos_phi) * half_chord, -drag * math.sin(alpha),
            -resistance * velocity, -r * (inertia_force + resistance))


def model_at(revision: str) -> ModuleType:
    """The quasi-static fin model (today fish_sim/physics/fin.py) as it was at a git revision,
    imported under another name. The file is found by its content (the module defining
    `fin_state`), so revisions from before it moved into fish_sim/physics work too."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = subprocess.run(['git', '-C', root, 'grep', '-l', '^def fin_state(', revision, '--',
                            'fish_sim'], check=True, capture_output=True, text=True).stdout
    path = found.splitlines()[0].split(':', 1)[1]  # "REV:path"
    source = subprocess.run(['git', '-C', root, 'show', f'{revision}:{path}'],
                            check=True, capture_output=True, text=True).stdout
    with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as file:
        file.write(source)
    spec = importlib.util.spec_from_file_location(f'model_{revision}', file.name)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    os.unlink(file.name)
    return module


def rows_for(label: str, module: ModuleType, amplitude: float, frequency: float,
             stiffness: float, samples: int, calls: int, repeats: int,
             with_baselines: bool) -> list[tuple[str, str, float, float]]:
    """(case, path, per second, time per item [ns]) rows for one case."""
    t = np.arange(samples) / samples / frequency  # one cycle [s]
    theta, theta_dot, theta_ddot = model.peduncle_kinematics(t, amplitude, frequency)
    params = module.FinParameters(joint_stiffness=stiffness)
    picks = np.linspace(0, samples - 1, calls).astype(int)
    scalar_inputs = list(zip(theta[picks].tolist(), theta_dot[picks].tolist(),
                             theta_ddot[picks].tolist()))
    name = getattr(module, '__name__', 'model')
    measured = [
        (f'{name}.fin_response', samples,
         lambda: module.fin_response(params, theta, theta_dot, theta_ddot)),
        (f'{name}.fin_state', calls,
         lambda: [module.fin_state(params, *x) for x in scalar_inputs]),
    ]
    if with_baselines:
        measured += [
            (f'baseline numpy, {BASELINE_STEPS} Newton steps', samples,
             lambda: baseline_vector(params, theta, theta_dot, theta_ddot)),
            (f'baseline math, {BASELINE_STEPS} Newton steps', calls,
             lambda: [baseline_scalar(params, *x) for x in scalar_inputs]),
        ]
    rows = []
    for path, count, function in measured:
        seconds = median_seconds(function, repeats)
        rows.append((label, path, count / seconds, seconds / count * 1e9))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=1_000_000,
                        help='samples per fin_response call (default 1e6)')
    parser.add_argument('--calls', type=int, default=20_000,
                        help='fin_state calls per repeat (default 20000)')
    parser.add_argument('--repeats', type=int, default=5, help='repeats; the median is shown')
    parser.add_argument('--compare', metavar='REV',
                        help='also time the fin model (fish_sim/physics/fin.py) of this git '
                        'revision')
    args = parser.parse_args(argv)
    if args.samples < 1 or args.calls < 1 or args.repeats < 1:
        print('bench_model: --samples, --calls and --repeats must be >= 1', file=sys.stderr)
        return 2
    modules = [model]
    if args.compare:
        try:
            modules.append(model_at(args.compare))
        except subprocess.CalledProcessError as error:
            print(f'bench_model: cannot read the fin model at {args.compare}: '
                  f'{error.stderr.strip()}', file=sys.stderr)
            return 2
    print(f'machine: {machine()}')
    print(f'medians of {args.repeats} repeats; fin_response on {args.samples} samples '
          f'(one cycle), fin_state on {args.calls} samples of the same cycle')
    print()
    header = ('case', 'path', 'per second', 'ns per item')
    rows = []
    for label, amplitude, frequency, stiffness in CASES:
        for index, module in enumerate(modules):
            rows += rows_for(label, module, amplitude, frequency, stiffness, args.samples,
                             args.calls, args.repeats, with_baselines=index == 0)
    widths = [max(len(header[0]), *(len(row[0]) for row in rows)),
              max(len(header[1]), *(len(row[1]) for row in rows)), 12, 12]
    print(f'{header[0]:<{widths[0]}}  {header[1]:<{widths[1]}}  {header[2]:>{widths[2]}}  '
          f'{header[3]:>{widths[3]}}')
    print('  '.join('-' * width for width in widths))
    for case, path, rate, nanoseconds in rows:
        print(f'{case:<{widths[0]}}  {path:<{widths[1]}}  {rate:>{widths[2]},.0f}  '
              f'{nanoseconds:>{widths[3]},.0f}')
    print()
    print('The baselines do no checks, no convergence test, no bracket and no root choice: on the'
          ' soft case they are not a valid solver (eq. 8 has several roots there).')
    return 0


if __name__ == '__main__':
    sys.exit(main())
