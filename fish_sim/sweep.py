"""`fishsim sweep`: a grid of A, f, k (and any sim_node parameter) through the real nodes.

Each worker process hosts controller_node + sim_node + the lockstep recorder on a private ROS
domain (composed: one process, messages still through the middleware) and runs its cases one
after another by setting parameters, as a user would with `ros2 param set`: one bag per case
holding the parameter change, `settle` cycles and the measured cycles. Every bag is analysed by
the code of `fishsim analyze`; `sweep.csv` and the Figs. 9-11 plots come from those results.

Resume: a case's bag is written under a temporary name and renamed, with its results file, only
when complete, so an interrupted sweep leaves no half-written case counted as done; a rerun
skips finished cases and deletes unfinished ones.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import multiprocessing
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fish_sim.errors import FishSimError
from fish_sim.model import FinParameters

#: Table 1's ranges (the issue's default grid).
DEFAULT_GRID = {
    'amplitude': [math.pi / 18, math.pi / 9, math.pi / 6, 2 * math.pi / 9],
    'frequency': [0.4, 0.8, 1.2, 1.6, 2.0],
    'joint_stiffness': [0.1, 0.2, 0.4, 0.6, 0.8, 1.0],
}
CONTROLLER_AXES = ('amplitude', 'frequency', 'neutral_angle')
SIM_AXES = tuple(FinParameters.__dataclass_fields__)
RESULT_COLUMNS = ('mean_thrust_N', 'max_resistance_N', 'mean_power_W', 'max_abs_phi_rad',
                  'cycles', 'flagged_samples')


@dataclass(frozen=True)
class Case:
    index: int
    values: dict  # axis name -> value, over every axis of the grid

    @property
    def name(self) -> str:
        return f'case_{self.index:05d}'

    def controller(self, samples_per_cycle: int) -> dict:
        params = {k: v for k, v in self.values.items() if k in CONTROLLER_AXES}
        params['rate'] = samples_per_cycle * self.values['frequency']
        return params

    def sim(self) -> dict:
        return {k: v for k, v in self.values.items() if k in SIM_AXES}


def parse_axis(text: str) -> tuple[str, list[float]]:
    """'name=v1,v2,...' or 'name=start:stop:count' (inclusive, linear)."""
    name, sep, values = text.partition('=')
    name = name.strip().replace('-', '_')
    if not sep or not values:
        raise FishSimError(f'--set takes NAME=V1,V2,... or NAME=START:STOP:COUNT, got {text!r}')
    try:
        if ':' in values:
            start, stop, count = values.split(':')
            return name, list(np.linspace(float(start), float(stop), int(count)))
        return name, [float(v) for v in values.split(',')]
    except ValueError:
        raise FishSimError(f'cannot read the values of {name}: {values!r}') from None


def build_grid(args: argparse.Namespace) -> dict:
    grid = dict(DEFAULT_GRID)
    if args.grid is not None:
        import yaml
        try:
            loaded = yaml.safe_load(Path(args.grid).read_text())
        except (OSError, yaml.YAMLError) as error:
            raise FishSimError(f'cannot read grid file {args.grid}: {error}') from None
        if not isinstance(loaded, dict):
            raise FishSimError(f'{args.grid}: expected a mapping of parameter -> list of values')
        for name, values in loaded.items():
            values = values if isinstance(values, list) else [values]
            grid[name] = [float(v) for v in values]
    for name, option in (('amplitude', args.amplitude), ('frequency', args.frequency),
                         ('joint_stiffness', args.joint_stiffness)):
        if option is not None:
            grid[name] = option
    for text in args.set or []:
        name, values = parse_axis(text)
        grid[name] = values
    for name, values in grid.items():
        if name not in CONTROLLER_AXES and name not in SIM_AXES:
            raise FishSimError(f'unknown sweep parameter {name!r} (controller: '
                               f'{", ".join(CONTROLLER_AXES)}; sim: {", ".join(SIM_AXES)})')
        if not values or not all(math.isfinite(v) for v in values):
            raise FishSimError(f'{name}: values must be finite numbers')
    if any(f <= 0 for f in grid['frequency']):
        raise FishSimError('frequency values must be > 0')
    try:
        for values in itertools.product(*(grid[n] for n in grid if n in SIM_AXES)):
            FinParameters(**dict(zip([n for n in grid if n in SIM_AXES], values)))
    except ValueError as error:
        raise FishSimError(str(error)) from None
    return grid


def cases_of(grid: dict) -> list[Case]:
    names = list(grid)
    return [Case(i, dict(zip(names, values)))
            for i, values in enumerate(itertools.product(*(grid[n] for n in names)))]


# --- one worker ----------------------------------------------------------------------------------


def _run_worker(cases: list[Case], settings: dict, results, progress) -> None:
    """Worker process: one lockstep session, its cases in turn."""
    from fish_sim.analysis import analyze_recording, load_recording
    from fish_sim.bag.writer import BagWriter
    from fish_sim.domains import claim_domain
    from fish_sim.lockstep import LockstepSession, command_period_ns

    domain, lock = claim_domain()
    spc = settings['samples_per_cycle']
    first = cases[0]
    bags = Path(settings['bags'])
    try:
        with lock, LockstepSession(first.controller(spc), first.sim(),
                                   composed=not settings['processes'], domain_id=domain,
                                   log_dir=Path(settings['logs']), log_level='warn') as session:
            session.wait_until_connected()
            for case in cases:
                partial = bags / f'.partial_{case.name}'
                shutil.rmtree(partial, ignore_errors=True)
                started = time.monotonic()
                with BagWriter(partial, storage=settings['storage']) as writer:
                    for topic, msgtype in session.recorder.resolved_topics().items():
                        writer.add_topic(topic, msgtype)
                    session.recorder.writer = writer
                    session.controller_params = case.controller(spc)
                    session.sim_params = case.sim()
                    session.announce_parameters()
                    session.period_ns = command_period_ns(session.controller_params['rate'])
                    settle_s = settings['settle_cycles'] / case.values['frequency']
                    # +1 cycle: the case starts at an arbitrary phase (eq. 1 keeps its phase
                    # across cases), so the measured cycles need one more to be complete.
                    measured = settings['cycles'] + 1
                    session.run_for(settle_s + measured / case.values['frequency'])
                    session.recorder.writer = None
                recording = load_recording(partial)
                analysis = analyze_recording(recording)
                result = _case_result(case, analysis, settle_s, settings['cycles'])
                result['wall_s'] = time.monotonic() - started
                result['sim_s'] = settle_s + measured / case.values['frequency']
                (partial / 'case.json').write_text(json.dumps(result, indent=1) + '\n')
                partial.rename(bags / case.name)
                results.put(result)
                progress.put(1)
    except BaseException as error:  # noqa: BLE001 - reported to the parent, which exits non-zero
        results.put({'error': f'{type(error).__name__}: {error}'})
        raise SystemExit(1) from None


def _case_result(case: Case, analysis, settle_s: float, wanted: int) -> dict:
    """The case's statistics over its steady cycles after the settle time."""
    rows = [row for row, steady in zip(analysis.cycles, analysis.steady)
            if steady and row['t_start_s'] >= settle_s - 1e-9]
    rows = rows[:wanted] if len(rows) >= wanted else rows
    result = {'case': case.index, **case.values}
    if not rows:
        result.update(dict.fromkeys(RESULT_COLUMNS))
        result['cycles'] = 0
        return result
    periods = np.array([row['period_s'] for row in rows])
    weights = periods / periods.sum()
    result.update({
        'mean_thrust_N': float(np.dot(weights, [row['mean_thrust_N'] for row in rows])),
        'max_resistance_N': max(row['max_resistance_N'] for row in rows),
        'mean_power_W': float(np.dot(weights, [row['mean_power_W'] for row in rows])),
        'max_abs_phi_rad': max(row['max_abs_phi_rad'] for row in rows),
        'cycles': len(rows),
        'flagged_samples': int(sum(row['flagged_samples'] for row in rows)),
    })
    return result


# --- offline ---------------------------------------------------------------------------------------


def offline_results(cases: list[Case], samples_per_cycle: int) -> list[dict]:
    """The same grid through the vectorised model, no ROS: one cycle per case, exact eq. (1)."""
    from fish_sim.model import cycle_statistics, simulate_cycles

    if not cases:
        return []
    names = list(cases[0].values)
    columns = {n: np.array([c.values[n] for c in cases]) for n in names}
    params = {n: columns[n] for n in names if n in SIM_AXES}
    results = []
    chunk = max(1, 2_000_000 // samples_per_cycle)  # bounded memory for million-case grids
    for begin in range(0, len(cases), chunk):
        part = slice(begin, begin + chunk)
        _, _, state = simulate_cycles(
            {n: v[part] for n, v in params.items()}, columns['amplitude'][part],
            columns['frequency'][part], columns.get('neutral_angle', np.zeros(len(cases)))[part],
            samples_per_cycle=samples_per_cycle)
        stats = cycle_statistics(state)
        for i, case in enumerate(cases[part]):
            results.append({
                'case': case.index, **case.values,
                'mean_thrust_N': float(stats.mean_thrust[i]),
                'max_resistance_N': float(stats.max_resistance[i]),
                'mean_power_W': float(stats.mean_power[i]),
                'max_abs_phi_rad': float(stats.max_deflection[i]),
                'cycles': 1, 'flagged_samples': int(stats.flagged_samples[i]),
            })
    return results


# --- the command -----------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    floats = lambda text: [float(v) for v in text.split(',')]  # noqa: E731
    parser.add_argument('-o', '--out', type=Path, default=Path('runs/sweep'),
                        help='sweep folder (created; an existing one is resumed)')
    parser.add_argument('--amplitude', type=floats, help='A values [rad], comma separated')
    parser.add_argument('--frequency', type=floats, help='f values [Hz], comma separated')
    parser.add_argument('--joint-stiffness', type=floats, help='k values [N*m/rad]')
    parser.add_argument('--set', action='append', metavar='NAME=V1,V2|START:STOP:N',
                        help='another grid axis: any controller knob or sim_node parameter')
    parser.add_argument('--grid', type=Path, help='YAML file: parameter -> list of values')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--settle-cycles', type=int, default=1)
    parser.add_argument('--cycles', type=int, default=3, help='measured cycles per case')
    parser.add_argument('--samples-per-cycle', type=int, default=100,
                        help='commands per cycle (controller rate = this x f)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--processes', action='store_true',
                        help='run the installed node executables as subprocesses per worker '
                             '(slower) instead of composing them in the worker process')
    parser.add_argument('--offline', action='store_true',
                        help='the vectorised model only, no ROS (grids of millions of cases)')
    parser.add_argument('--no-plots', action='store_true')


def run(args: argparse.Namespace) -> int:
    grid = build_grid(args)
    cases = cases_of(grid)
    if args.cycles < 1 or args.settle_cycles < 0 or args.workers < 1:
        raise FishSimError('--cycles >= 1, --settle-cycles >= 0 and --workers >= 1 are required')
    if not 8 <= args.samples_per_cycle:
        raise FishSimError('--samples-per-cycle must be >= 8')
    rates = [args.samples_per_cycle * f for f in grid['frequency']]
    if not args.offline and not all(1.0 <= r <= 5000.0 for r in rates):
        raise FishSimError('samples-per-cycle x frequency must stay within the controller rate '
                           'range 1 ... 5000 Hz')
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    if args.offline:
        results = offline_results(cases, args.samples_per_cycle)
        label = 'offline (vectorised model)'
    else:
        results = _run_cases(cases, args, out)
        label = 'nodes'
    wall = time.monotonic() - started
    write_csv(out / 'sweep.csv', results)
    (out / 'grid.json').write_text(json.dumps(grid, indent=1) + '\n')
    figures = [] if args.no_plots else plot_sweep(results, grid, out)
    simulated = sum(r.get('sim_s', 0.0) for r in results)
    print(f'{len(results)} cases ({label}) in {wall:.1f} s wall', end='')
    if simulated:
        print(f'; {simulated:.0f} s simulated: {simulated / wall:.1f}x real time', end='')
    print(f'\nsweep.csv{" and " + ", ".join(p.name for p in figures) if figures else ""}: {out}')
    return 0


def _run_cases(cases: list[Case], args: argparse.Namespace, out: Path) -> list[dict]:
    bags = out / 'bags'
    logs = out / 'logs'
    bags.mkdir(exist_ok=True)
    logs.mkdir(exist_ok=True)
    for stale in bags.glob('.partial_*'):
        shutil.rmtree(stale)
    done, todo = [], []
    for case in cases:
        result_file = bags / case.name / 'case.json'
        if result_file.exists():
            done.append(json.loads(result_file.read_text()))
        else:
            todo.append(case)
    if done:
        print(f'resuming: {len(done)} of {len(cases)} cases already complete', file=sys.stderr)
    settings = {'samples_per_cycle': args.samples_per_cycle, 'settle_cycles': args.settle_cycles,
                'cycles': args.cycles, 'storage': args.storage, 'bags': str(bags),
                'logs': str(logs), 'processes': args.processes}
    workers = min(args.workers, len(todo))
    results = list(done)
    if not todo:
        return sorted(results, key=lambda r: r['case'])
    # Interleave cases so that every worker gets a share of slow (low-frequency) cases.
    shares = [todo[i::workers] for i in range(workers)]
    context = multiprocessing.get_context('spawn')
    result_queue, progress_queue = context.Queue(), context.Queue()
    processes = []
    for share in shares:
        worker_logs = logs / f'worker_{len(processes)}'
        worker_logs.mkdir(exist_ok=True)
        process = context.Process(target=_run_worker, args=(
            share, dict(settings, logs=str(worker_logs)), result_queue, progress_queue))
        process.start()
        processes.append(process)
    bar = ProgressBar(len(todo))
    errors = []
    try:
        while len(results) - len(done) + len(errors) < len(todo):
            item = result_queue.get()
            if 'error' in item:
                errors.append(item['error'])
                if not any(p.is_alive() for p in processes):
                    break
                continue
            results.append(item)
            bar.update(len(results) - len(done))
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
        bar.close()
    if errors:
        raise FishSimError(f'{len(errors)} worker(s) failed: {errors[0]} (logs in {logs})')
    return sorted(results, key=lambda r: r['case'])


class ProgressBar:
    """One stderr line: bar, count, elapsed and ETA (from the mean time per case so far)."""

    def __init__(self, total: int, width: int = 30) -> None:
        self.total, self.width = total, width
        self.started = time.monotonic()
        self.tty = sys.stderr.isatty()
        self.update(0)

    def update(self, done: int) -> None:
        elapsed = time.monotonic() - self.started
        eta = elapsed / done * (self.total - done) if done else float('nan')
        filled = int(self.width * done / max(self.total, 1))
        line = (f'[{"#" * filled}{"." * (self.width - filled)}] {done}/{self.total} cases, '
                f'{elapsed:.0f} s, ETA {"?" if math.isnan(eta) else f"{eta:.0f} s"}')
        if self.tty:
            print('\r' + line, end='', file=sys.stderr, flush=True)
        elif done == self.total or done % max(1, self.total // 10) == 0:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def write_csv(path: Path, results: list[dict]) -> None:
    if not results:
        raise FishSimError('no case produced a result')
    axes = [k for k in results[0] if k not in RESULT_COLUMNS and k not in ('case', 'wall_s',
                                                                             'sim_s')]
    columns = ['case', *axes, *RESULT_COLUMNS]
    with open(path, 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction='ignore')
        writer.writeheader()
        for row in results:
            writer.writerow(row)


# --- figures (Figs. 9-11) --------------------------------------------------------------------------

QUANTITIES = (('mean_thrust_N', 'mean thrust [mN]', 1e3, 'thrust'),
              ('max_resistance_N', 'max resistance [N]', 1.0, 'resistance'),
              ('mean_power_W', 'mean power [mW]', 1e3, 'power'))
AXIS_LABELS = {'amplitude': 'A [rad]', 'frequency': 'f [Hz]', 'joint_stiffness': 'k [N·m/rad]'}


def _nearest(values, target):
    return min(values, key=lambda v: abs(v - target))


def plot_sweep(results: list[dict], grid: dict, out: Path) -> list[Path]:
    """One figure per quantity; panels: against A, f and k, one line per value of another axis,
    the remaining axis held at the grid value nearest the paper's Fig. 6 case."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    axes = [a for a in ('amplitude', 'frequency', 'joint_stiffness') if len(grid.get(a, [])) > 1]
    if not axes:
        return []
    held = {'amplitude': _nearest(grid['amplitude'], math.pi / 9),
            'frequency': _nearest(grid['frequency'], 1.0),
            'joint_stiffness': _nearest(grid['joint_stiffness'], 0.1)}
    line_axis = {'amplitude': 'frequency', 'frequency': 'amplitude', 'joint_stiffness': 'amplitude'}
    other = {n: grid[n][0] for n in grid if n not in held}
    paths = []
    for key, label, scale, stem in QUANTITIES:
        figure, panels = plt.subplots(1, len(axes), figsize=(4.6 * len(axes), 3.8), squeeze=False)
        for panel, x_axis in zip(panels[0], axes):
            lines = line_axis[x_axis] if len(grid.get(line_axis[x_axis], [])) > 1 else None
            for line_value in (grid[lines] if lines else [None]):
                fixed = {n: v for n, v in held.items() if n not in (x_axis, lines)}
                fixed.update(other)
                rows = [r for r in results if all(math.isclose(r[n], v) for n, v in fixed.items())
                        and (lines is None or math.isclose(r[lines], line_value))
                        and r[key] is not None]
                rows.sort(key=lambda r: r[x_axis])
                name = (f'{lines} = {line_value:.3g}' if lines else None)
                panel.plot([r[x_axis] for r in rows], [r[key] * scale for r in rows], 'o-',
                           label=name, markersize=3)
            note = ', '.join(f'{n} = {v:.3g}' for n, v in held.items() if n not in (x_axis, lines))
            panel.set_xlabel(AXIS_LABELS[x_axis])
            panel.set_ylabel(label)
            panel.set_title(note, fontsize=9)
            panel.grid(alpha=0.3)
            if lines:
                panel.legend(fontsize=7)
        figure.suptitle(f'{label.split(" [")[0]} (fishsim sweep)')
        figure.tight_layout()
        path = out / f'{stem}_sweep.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        paths.append(path)
    return paths

