"""`fishsim sweep`: a grid of A, f, k, joint model (and any sim_node parameter) through the nodes.

Each worker process hosts controller_node + sim_node + the lockstep recorder on a private ROS
domain (composed: one process, messages still through the middleware) and runs its cases one
after another by setting parameters, as a user would with `ros2 param set`: one bag per case
holding the parameter change, `settle` cycles and the measured cycles. Every bag is analysed by
the code of `fishsim analyze`; `sweep.csv` and the Figs. 9-11 plots come from those results.

Resume: a case's bag is written under a temporary name and renamed, with its results file, only
when complete, so an interrupted sweep leaves no half-written case counted as done; a rerun
skips finished cases and deletes unfinished ones.

`--joint-model both` runs every case through sim_node's quasi_static and dynamic joint models
(`joint_model` is one more sim axis, the last one, with string values) and adds the comparison
figures (against f/f_n and k) and best_stiffness.csv (the k of most thrust per watt).
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import multiprocessing
import os
import queue
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fish_sim.analysis.cycles import DYNAMIC_STEADY_TOLERANCE
from fish_sim.analysis.loader import DYNAMIC, QUASI_STATIC
from fish_sim.errors import FishSimError
from fish_sim.physics.dynamic_fin import (DYNAMIC_FIELDS, FIN_FIELDS,
                                          QUASI_STATIC_FREQUENCY_RATIO, DynamicParameters,
                                          frequency_validity, natural_frequency)

#: Table 1's ranges: the default grid.
DEFAULT_GRID = {
    'amplitude': [math.pi / 18, math.pi / 9, math.pi / 6, 2 * math.pi / 9],
    'frequency': [0.4, 0.8, 1.2, 1.6, 2.0],
    'joint_stiffness': [0.1, 0.2, 0.4, 0.6, 0.8, 1.0],
}
CONTROLLER_AXES = ('amplitude', 'frequency', 'neutral_angle')
#: The controller's accepted ranges (msg_docs/parameters.md): axis -> (low, high, low is open).
CONTROLLER_RANGES = {'amplitude': (0.0, math.pi / 2, False),
                     'frequency': (0.0, 20.0, True),
                     'neutral_angle': (-math.pi / 4, math.pi / 4, False)}
#: Settings of a node sweep that change its results: a resumed sweep must use the same.
RESUME_SETTINGS = ('samples_per_cycle', 'cycles', 'settle_cycles', 'storage', 'processes')
SETTINGS_FILE = 'settings.json'
RESULT_WAIT = 1.0  # [s] between checks that the workers are still alive
JOINT_MODEL = 'joint_model'
JOINT_MODELS = (QUASI_STATIC, DYNAMIC)  # sim_node's joint_model values
#: Axes whose values are strings: name -> the accepted values. Every other axis is a float.
STRING_AXES = {JOINT_MODEL: JOINT_MODELS}
SIM_AXES = (*FIN_FIELDS, *DYNAMIC_FIELDS, JOINT_MODEL)
#: Cycles run before the measured ones when --settle-cycles is not given. The quasi-static model
#: has no memory (1 cycle covers the controller's one-period ramp to the new knobs); the joint
#: ODE carries the previous case's state and needs its transient to decay (msg_docs/dynamics.md: ~3
#: cycles for the reference case, msg_docs/dynamics.md for the sweep's measured agreement).
DEFAULT_SETTLE_CYCLES = {QUASI_STATIC: 1, DYNAMIC: 3}
RESULT_COLUMNS = ('mean_thrust_N', 'max_resistance_N', 'mean_power_W', 'max_abs_phi_rad',
                  'cycles', 'flagged_samples', 'mean_damper_power_W', 'thrust_per_watt_N_per_W',
                  'natural_frequency_Hz', 'frequency_ratio', 'past_resonance', 'not_steady')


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

    @property
    def joint_model(self) -> str:
        return self.values.get(JOINT_MODEL, QUASI_STATIC)

    def physical(self) -> tuple:
        """The case's values without the joint model: the same fin and drive."""
        return tuple((k, v) for k, v in self.values.items() if k != JOINT_MODEL)

    def parameters(self) -> DynamicParameters:
        return DynamicParameters.from_values(
            **{k: v for k, v in self.values.items() if k in FIN_FIELDS or k in DYNAMIC_FIELDS})


def _axis_values(name: str, values: list, where: str) -> list:
    """The values of one axis, as strings (STRING_AXES) or floats; FishSimError if unusable."""
    if name in STRING_AXES:
        texts = [str(v).strip() for v in values]
        wrong = [v for v in texts if v not in STRING_AXES[name]]
        if wrong:
            raise FishSimError(f'{where}: {name} takes {", ".join(STRING_AXES[name])}, '
                               f'got {", ".join(map(repr, wrong))}')
        return texts
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError):
        raise FishSimError(f'{where}: cannot read the values of {name}: {values!r}') from None


def parse_axis(text: str) -> tuple[str, list]:
    """'name=v1,v2,...' or 'name=start:stop:count' (inclusive, linear; floats only)."""
    name, sep, values = text.partition('=')
    name = name.strip().replace('-', '_')
    if not sep or not values:
        raise FishSimError(f'--set takes NAME=V1,V2,... or NAME=START:STOP:COUNT, got {text!r}')
    if ':' in values and name not in STRING_AXES:
        try:
            start, stop, count = values.split(':')
            # Plain floats: np.float64's repr would reach the nodes' command lines.
            return name, [float(v) for v in np.linspace(float(start), float(stop), int(count))]
        except ValueError:
            raise FishSimError(f'cannot read the values of {name}: {values!r}') from None
    return name, _axis_values(name, values.split(','), '--set')


def read_grid_file(path: Path) -> dict:
    """The axes of a --grid YAML file; FishSimError with one line saying what is wrong."""
    import yaml
    try:
        loaded = yaml.safe_load(Path(path).read_text())
    except OSError as error:
        raise FishSimError(f'cannot read grid file {path}: {error.strerror or error}') from None
    except yaml.YAMLError as error:
        # PyYAML's message spans several lines (context, the line quoted, a caret).
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(error, 'problem', None) or str(error).splitlines()[0]
        raise FishSimError(f'grid file {path} is not valid YAML{where}: {problem}') from None
    if not isinstance(loaded, dict):
        got = 'an empty file' if loaded is None else f'a {type(loaded).__name__}'
        raise FishSimError(f'grid file {path}: expected a mapping of parameter -> list of '
                           f'values, got {got}')
    axes = {}
    for name, values in loaded.items():
        name = str(name)
        if name not in CONTROLLER_AXES and name not in SIM_AXES:
            raise FishSimError(f'grid file {path}: unknown sweep parameter {name!r} '
                               f'(controller: {", ".join(CONTROLLER_AXES)}; sim: '
                               f'{", ".join(SIM_AXES)})')
        if isinstance(values, dict):
            raise FishSimError(f'grid file {path}: {name} must be a value or a list of values')
        values = values if isinstance(values, list) else [values]
        axes[name] = _axis_values(name, values, f'grid file {path}')
    return axes


def build_grid(args: argparse.Namespace) -> dict:
    grid = dict(DEFAULT_GRID)
    if args.grid is not None:
        grid.update(read_grid_file(args.grid))
    for name, option in (('amplitude', args.amplitude), ('frequency', args.frequency),
                         ('joint_stiffness', args.joint_stiffness)):
        if option is not None:
            grid[name] = option
    for text in args.set or []:
        name, values = parse_axis(text)
        grid[name] = values
    if args.joint_model is not None:
        grid[JOINT_MODEL] = list(JOINT_MODELS) if args.joint_model == 'both' \
            else [args.joint_model]
    # The joint model is always an axis, and the last one: a case's two models are neighbours
    # (case indices of a grid without it are those of the quasi_static runs).
    grid[JOINT_MODEL] = grid.pop(JOINT_MODEL, [QUASI_STATIC])
    for name, values in grid.items():
        if name not in CONTROLLER_AXES and name not in SIM_AXES:
            raise FishSimError(f'unknown sweep parameter {name!r} (controller: '
                               f'{", ".join(CONTROLLER_AXES)}; sim: {", ".join(SIM_AXES)})')
        if not values:
            raise FishSimError(f'{name}: no values')
        if name not in STRING_AXES and not all(math.isfinite(v) for v in values):
            raise FishSimError(f'{name}: values must be finite numbers')
    for name, (low, high, open_low) in CONTROLLER_RANGES.items():
        wrong = [v for v in grid.get(name, []) if v > high or v < low or (open_low and v == low)]
        if wrong:
            bounds = f'{"> " if open_low else ""}{low:.4g} ... {high:.4g}'
            raise FishSimError(f'{name} values must be within {bounds} (the controller\'s '
                               f'range), got {", ".join(f"{v:g}" for v in wrong)}')
    numeric = [n for n in grid if n in FIN_FIELDS or n in DYNAMIC_FIELDS]
    try:
        for values in itertools.product(*(grid[n] for n in numeric)):
            DynamicParameters.from_values(**dict(zip(numeric, values)))
    except ValueError as error:
        raise FishSimError(str(error)) from None
    return grid


def cases_of(grid: dict) -> list[Case]:
    names = list(grid)
    return [Case(i, dict(zip(names, values)))
            for i, values in enumerate(itertools.product(*(grid[n] for n in names)))]


# --- one worker ----------------------------------------------------------------------------------


def _run_worker(worker: int, cases: list[Case], settings: dict, results) -> None:
    """Worker process: one lockstep session, its cases in turn; puts (worker, result) or
    (worker, {'error': ...}) on `results`."""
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
                    settle_s = settle_cycles(settings, case) / case.values['frequency']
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
                results.put((worker, result))
    except BaseException as error:  # noqa: BLE001 - reported to the parent, which exits non-zero
        text = str(error).strip().splitlines()
        results.put((worker, {'error': f'{type(error).__name__}: {text[0] if text else ""}'}))
        raise SystemExit(1) from None


def settle_cycles(settings: dict, case: Case) -> int:
    """--settle-cycles, or DEFAULT_SETTLE_CYCLES of the case's joint model."""
    chosen = settings['settle_cycles']
    return DEFAULT_SETTLE_CYCLES[case.joint_model] if chosen is None else chosen


def _validity(case: Case) -> dict:
    """f_n of the case's fin and f/f_n with the grid's f (the same for both joint models)."""
    return frequency_validity(case.parameters(), case.values['frequency'],
                              case.joint_model == QUASI_STATIC)


def thrust_per_watt(thrust: float | None, power: float | None,
                    damper_power: float | None) -> float | None:
    """Mean thrust / mean drive power [N/W]: the drive delivers P_D + P_c (msg_docs/dynamics.md;
    P_c = 0 in the quasi-static model, which has no damper)."""
    if thrust is None or power is None:
        return None
    drive = power + (damper_power or 0.0)
    return thrust / drive if drive > 0.0 else None


def _case_result(case: Case, analysis, settle_s: float, wanted: int) -> dict:
    """The case's statistics over its steady cycles after the settle time."""
    rows = [row for row, steady in zip(analysis.cycles, analysis.steady)
            if steady and row['t_start_s'] >= settle_s - 1e-9]
    rows = rows[:wanted] if len(rows) >= wanted else rows
    result = {'case': case.index, **case.values}
    result.update(dict.fromkeys(RESULT_COLUMNS))
    result.update(_validity(case))
    if not rows:
        result['cycles'] = 0
        return result
    periods = np.array([row['period_s'] for row in rows])
    weights = periods / periods.sum()
    dynamic = case.joint_model == DYNAMIC
    # Dynamic: the measured cycles must repeat (the joint ODE's transient has decayed).
    changes = [row['relative_change'] for row in rows[1:] if row['relative_change'] is not None]
    result.update({
        'mean_thrust_N': float(np.dot(weights, [row['mean_thrust_N'] for row in rows])),
        'max_resistance_N': max(row['max_resistance_N'] for row in rows),
        'mean_power_W': float(np.dot(weights, [row['mean_power_W'] for row in rows])),
        'max_abs_phi_rad': max(row['max_abs_phi_rad'] for row in rows),
        'cycles': len(rows),
        'flagged_samples': int(sum(row['flagged_samples'] for row in rows)),
        'mean_damper_power_W': (float(np.dot(weights, [row['mean_damper_power_W']
                                                       for row in rows])) if dynamic else None),
        'not_steady': (int(max(changes) > DYNAMIC_STEADY_TOLERANCE) if changes else None)
        if dynamic else 0,
    })
    result['thrust_per_watt_N_per_W'] = thrust_per_watt(
        result['mean_thrust_N'], result['mean_power_W'], result['mean_damper_power_W'])
    return result


# --- offline -------------------------------------------------------------------------------------


def offline_results(cases: list[Case], samples_per_cycle: int) -> list[dict]:
    """The same grid through the vectorised models, no ROS, exact eq. (1): one cycle per case
    (quasi_static: fish_sim.physics.fin), or the periodic steady state's last cycle (dynamic:
    fish_sim.physics.dynamic_fin.simulate_dynamic)."""
    results = []
    for model, run in ((QUASI_STATIC, _offline_quasi_static), (DYNAMIC, _offline_dynamic)):
        chosen = [case for case in cases if case.joint_model == model]
        # Bounded memory for million-case grids (the dynamic path holds 3 copies of a chunk).
        chunk = max(1, (2_000_000 if model == QUASI_STATIC else 300_000) // samples_per_cycle)
        for begin in range(0, len(chosen), chunk):
            part = chosen[begin:begin + chunk]
            columns = {n: np.array([c.values[n] for c in part]) for n in part[0].values
                       if n not in STRING_AXES}
            params = {n: v for n, v in columns.items() if n in SIM_AXES}
            drive = (columns['amplitude'], columns['frequency'],
                     columns.get('neutral_angle', np.zeros(len(part))))
            for case, values in zip(part, run(params, drive, samples_per_cycle)):
                result = {'case': case.index, **case.values, **values, **_validity(case)}
                result['thrust_per_watt_N_per_W'] = thrust_per_watt(
                    result['mean_thrust_N'], result['mean_power_W'],
                    result['mean_damper_power_W'])
                results.append(result)
    return sorted(results, key=lambda r: r['case'])


def _offline_quasi_static(params: dict, drive: tuple, samples_per_cycle: int) -> list[dict]:
    from fish_sim.physics.fin import cycle_statistics, simulate_cycles

    fin = {n: v for n, v in params.items() if n in FIN_FIELDS}  # eq. (8) has no C_a, zeta
    _, _, state = simulate_cycles(fin, *drive, samples_per_cycle=samples_per_cycle)
    stats = cycle_statistics(state)
    return [{'mean_thrust_N': float(stats.mean_thrust[i]),
             'max_resistance_N': float(stats.max_resistance[i]),
             'mean_power_W': float(stats.mean_power[i]),
             'max_abs_phi_rad': float(stats.max_deflection[i]),
             'cycles': 1, 'flagged_samples': int(stats.flagged_samples[i]),
             'mean_damper_power_W': None, 'not_steady': 0} for i in range(drive[0].size)]


def _offline_dynamic(params: dict, drive: tuple, samples_per_cycle: int) -> list[dict]:
    from fish_sim.physics.dynamic_fin import simulate_dynamic

    simulation = simulate_dynamic(params, *drive, samples_per_cycle=samples_per_cycle)
    stats = simulation.statistics
    flagged = np.sum(simulation.state.large_deflection, axis=-1)
    return [{'mean_thrust_N': float(stats.mean_thrust[i]),
             'max_resistance_N': float(stats.max_resistance[i]),
             'mean_power_W': float(stats.mean_power[i]),
             'max_abs_phi_rad': float(stats.max_deflection[i]),
             'cycles': int(stats.cycles[i]), 'flagged_samples': int(flagged[i]),
             'mean_damper_power_W': float(stats.mean_damper_power[i]),
             'not_steady': int(not stats.steady[i])} for i in range(drive[0].size)]


# --- the command ---------------------------------------------------------------------------------


def number_list(text: str) -> list[float]:
    """argparse type of --amplitude, --frequency, --joint-stiffness: '0.4,0.8'."""
    try:
        return [float(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'{text!r} is not comma-separated numbers, e.g. 0.4,0.8') from None


def _default_values(axis: str) -> str:
    """The default grid's values of `axis`, for the help."""
    return ','.join(f'{value:.4g}' for value in DEFAULT_GRID[axis])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('-o', '--out', type=Path, default=Path('runs/sweep'),
                        help='sweep folder (created; an existing one is resumed)')
    parser.add_argument('--amplitude', type=number_list,
                        help='A values [rad], comma separated (default: '
                             f'{_default_values("amplitude")})')
    parser.add_argument('--frequency', type=number_list,
                        help='f values [Hz], comma separated (default: '
                             f'{_default_values("frequency")})')
    parser.add_argument('--joint-stiffness', type=number_list,
                        help='k values [N*m/rad], comma separated (default: '
                             f'{_default_values("joint_stiffness")})')
    parser.add_argument('--set', action='append', metavar='NAME=V1,V2|START:STOP:N',
                        help='another grid axis: any controller knob or sim_node parameter; '
                             'repeatable (default: none)')
    parser.add_argument('--grid', type=Path,
                        help='YAML file: a mapping of parameter -> list of values; the axis '
                             'options override its axes (default: none)')
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                        help='cases run at once (default: the number of CPUs, %(default)s)')
    parser.add_argument('--joint-model', choices=(*JOINT_MODELS, 'both'), default=None,
                        help="sim_node's fin-joint model; both: every case through each "
                             '(default: quasi_static, or the grid file\'s joint_model)')
    parser.add_argument('--settle-cycles', type=int, default=None,
                        help='cycles run before the measured ones (default: '
                             f'{DEFAULT_SETTLE_CYCLES[QUASI_STATIC]} quasi_static, '
                             f'{DEFAULT_SETTLE_CYCLES[DYNAMIC]} dynamic)')
    parser.add_argument('--cycles', type=int, default=3, help='measured cycles per case')
    parser.add_argument('--samples-per-cycle', type=int, default=100,
                        help='commands per cycle (controller rate = this x f)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='storage format of each case\'s bag')
    parser.add_argument('--processes', action='store_true',
                        help='run the installed node executables as subprocesses per worker '
                             '(slower) instead of composing them in the worker process')
    parser.add_argument('--offline', action='store_true',
                        help='the vectorised model only, no ROS (grids of millions of cases)')
    parser.add_argument('--no-plots', action='store_true',
                        help='write the CSV and JSON only, no figures')


def run(args: argparse.Namespace) -> int:
    grid = build_grid(args)
    cases = cases_of(grid)
    if args.cycles < 1 or (args.settle_cycles is not None and args.settle_cycles < 0) \
            or args.workers < 1:
        raise FishSimError('--cycles >= 1, --settle-cycles >= 0 and --workers >= 1 are required')
    if not 8 <= args.samples_per_cycle:
        raise FishSimError('--samples-per-cycle must be >= 8')
    rates = [args.samples_per_cycle * f for f in grid['frequency']]
    if not args.offline and not all(1.0 <= r <= 5000.0 for r in rates):
        raise FishSimError('samples-per-cycle x frequency must stay within the controller rate '
                           'range 1 ... 5000 Hz')
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise FishSimError(f'cannot create {out}: {error.strerror or error}') from None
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
    written = []
    if DYNAMIC in grid[JOINT_MODEL] and len(grid['joint_stiffness']) > 1:
        write_best_stiffness(out / 'best_stiffness.csv', results)
        written.append(out / 'best_stiffness.csv')
    figures = [] if args.no_plots else plot_sweep(results, grid, out)
    if not args.no_plots and DYNAMIC in grid[JOINT_MODEL]:
        figures += plot_models(results, grid, out)
    simulated = sum(r.get('sim_s', 0.0) for r in results)
    print(f'{len(results)} cases ({label}) in {wall:.1f} s wall', end='')
    if simulated:
        print(f'; {simulated:.0f} s simulated: {simulated / wall:.1f}x real time', end='')
    names = [p.name for p in (*written, *figures)]
    print(f'\nsweep.csv{" and " + ", ".join(names) if names else ""}: {out}')
    return 0


def _run_cases(cases: list[Case], args: argparse.Namespace, out: Path) -> list[dict]:
    bags = out / 'bags'
    logs = out / 'logs'
    settings = {'samples_per_cycle': args.samples_per_cycle, 'settle_cycles': args.settle_cycles,
                'cycles': args.cycles, 'storage': args.storage, 'processes': args.processes}
    try:
        bags.mkdir(exist_ok=True)
        logs.mkdir(exist_ok=True)
    except OSError as error:
        raise FishSimError(f'cannot create {bags.parent}: {error.strerror or error}') from None
    for stale in bags.glob('.partial_*'):
        shutil.rmtree(stale)
    done, todo = [], []
    for case in cases:
        result_file = bags / case.name / 'case.json'
        if result_file.exists():
            result = json.loads(result_file.read_text())
            recorded = dict({JOINT_MODEL: QUASI_STATIC}, **result)  # sweeps before the axis
            if any(recorded.get(k) != v for k, v in case.values.items()):
                raise FishSimError(f'{out} holds another grid ({case.name} was run with other '
                                   'values): choose another --out')
            done.append(result)
        else:
            todo.append(case)
    recorded_settings = _check_settings(out, settings, cases)
    if done:
        print(f'resuming: {len(done)} of {len(cases)} cases already complete', file=sys.stderr)
    (out / SETTINGS_FILE).write_text(json.dumps(recorded_settings, indent=1) + '\n')
    settings.update(bags=str(bags), logs=str(logs))
    workers = min(args.workers, len(todo))
    results = list(done)
    if not todo:
        return sorted(results, key=lambda r: r['case'])
    # Interleave cases so that every worker gets a share of slow (low-frequency) cases; the
    # joint models of one case stay together on one worker, one after the other (quasi_static
    # first, so each dynamic case starts from the quasi-static deflection).
    groups: dict[tuple, list[Case]] = {}
    for case in todo:
        groups.setdefault(case.physical(), []).append(case)
    ordered = list(groups.values())
    workers = min(workers, len(ordered))
    shares = [[case for group in ordered[i::workers] for case in group] for i in range(workers)]
    context = multiprocessing.get_context('spawn')
    result_queue = context.Queue()
    processes = []
    for share in shares:
        worker_logs = logs / f'worker_{len(processes)}'
        worker_logs.mkdir(exist_ok=True)
        process = context.Process(target=_run_worker, args=(
            len(processes), share, dict(settings, logs=str(worker_logs)), result_queue))
        process.start()
        processes.append(process)
    bar = ProgressBar(len(todo))
    pending = [len(share) for share in shares]  # per worker: cases not yet reported
    errors, failed = [], 0

    def receive(worker: int, item: dict) -> None:
        nonlocal failed
        if 'error' in item:  # the worker stops: the rest of its share is not run
            errors.append(item['error'])
            failed += pending[worker]
            pending[worker] = 0
            return
        pending[worker] -= 1
        results.append(item)
        bar.update(len(results) - len(done))

    try:
        while any(pending):
            try:
                receive(*result_queue.get(timeout=RESULT_WAIT))
                continue
            except queue.Empty:
                pass
            for worker, process in enumerate(processes):
                if pending[worker] and not process.is_alive():
                    # What it put before exiting is in the queue's pipe: take that first.
                    _drain(result_queue, receive)
                    if pending[worker]:  # died without a word (killed, crashed)
                        errors.append(f'worker {worker} exited with code {process.exitcode}')
                        failed += pending[worker]
                        pending[worker] = 0
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
        bar.close()
    if errors:
        raise FishSimError(f'{failed} of {len(todo)} case(s) not run, {len(errors)} worker(s) '
                           f'failed: {errors[0]} (logs in {logs}; finished cases are kept)')
    return sorted(results, key=lambda r: r['case'])


def _drain(result_queue, receive) -> None:
    """Everything already in the queue, to receive(worker, item)."""
    while True:
        try:
            receive(*result_queue.get(timeout=0.2))
        except queue.Empty:
            return


def _check_settings(out: Path, settings: dict, cases: list[Case]) -> dict:
    """The settings to record in `out`; FishSimError if its finished cases used others."""
    models = sorted({case.joint_model for case in cases})
    wanted = {name: settings[name] for name in RESUME_SETTINGS}
    # The settle cycles each joint model gets (None = that model's default).
    wanted['settle_cycles'] = {m: settle_cycles(settings, Case(0, {JOINT_MODEL: m}))
                               for m in models}
    path = out / SETTINGS_FILE
    finished = any((out / 'bags' / case.name / 'case.json').exists() for case in cases)
    if not finished or not path.exists():
        return wanted
    try:
        recorded = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise FishSimError(f'cannot read {path}: {error}') from None
    for name in RESUME_SETTINGS:
        old, new = recorded.get(name), wanted[name]
        if name == 'settle_cycles' and isinstance(old, dict):
            old = {m: old.get(m) for m in models}
        if old != new:
            option = '--' + name.replace('_', '-')
            raise FishSimError(f'{out} was run with {option} {_setting_text(old)}, not '
                               f'{_setting_text(new)}: use the same or choose another --out')
    return dict(recorded, **wanted)


def _setting_text(value) -> str:
    if isinstance(value, dict):
        return ', '.join(f'{v} ({k})' for k, v in value.items())
    return str(value)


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
    axes = [k for k in results[0]
            if k not in RESULT_COLUMNS and k not in ('case', 'wall_s', 'sim_s')]
    columns = ['case', *axes, *RESULT_COLUMNS]
    with open(path, 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction='ignore')
        writer.writeheader()
        for row in results:
            writer.writerow(row)


# --- figures (Figs. 9-11) ------------------------------------------------------------------------

QUANTITIES = (('mean_thrust_N', 'mean thrust [mN]', 1e3, 'thrust'),
              ('max_resistance_N', 'max resistance [N]', 1.0, 'resistance'),
              ('mean_power_W', 'mean power [mW]', 1e3, 'power'))
AXIS_LABELS = {'amplitude': 'A [rad]', 'frequency': 'f [Hz]', 'joint_stiffness': 'k [N·m/rad]'}


#: Line style per joint model where both are drawn: quasi-static dashed, dynamic solid.
MODEL_STYLE = {QUASI_STATIC: 'o--', DYNAMIC: 'o-'}


def _nearest(values, target):
    return min(values, key=lambda v: abs(v - target))


def _matches(row: dict, fixed: dict) -> bool:
    return all(row[n] == v if isinstance(v, str) else math.isclose(row[n], v)
               for n, v in fixed.items())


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
    line_axis = {'amplitude': 'frequency', 'frequency': 'amplitude',
                 'joint_stiffness': 'amplitude'}
    other = {n: grid[n][0] for n in grid if n not in held and n != JOINT_MODEL}
    models = grid.get(JOINT_MODEL, [QUASI_STATIC])
    paths = []
    for key, label, scale, stem in QUANTITIES:
        figure, panels = plt.subplots(1, len(axes), figsize=(4.6 * len(axes), 3.8), squeeze=False)
        for panel, x_axis in zip(panels[0], axes):
            lines = line_axis[x_axis] if len(grid.get(line_axis[x_axis], [])) > 1 else None
            for number, line_value in enumerate(grid[lines] if lines else [None]):
                fixed = {n: v for n, v in held.items() if n not in (x_axis, lines)}
                fixed.update(other)
                for model in models:
                    rows = [r for r in results if _matches(r, fixed)
                            and (lines is None or math.isclose(r[lines], line_value))
                            and r.get(JOINT_MODEL, QUASI_STATIC) == model and r[key] is not None]
                    rows.sort(key=lambda r: r[x_axis])
                    name = f'{lines} = {line_value:.3g}' if lines else None
                    if len(models) > 1:
                        name = f'{name}, {model}' if name else model
                    panel.plot([r[x_axis] for r in rows], [r[key] * scale for r in rows],
                               MODEL_STYLE[model] if len(models) > 1 else 'o-',
                               color=f'C{number}', label=name, markersize=3)
            note = ', '.join(f'{n} = {v:.3g}' for n, v in held.items() if n not in (x_axis, lines))
            panel.set_xlabel(AXIS_LABELS[x_axis])
            panel.set_ylabel(label)
            panel.set_title(note, fontsize=9)
            panel.grid(alpha=0.3)
            if lines or len(models) > 1:
                panel.legend(fontsize=7)
        figure.suptitle(f'{label.split(" [")[0]} (fishsim sweep)')
        figure.tight_layout()
        path = out / f'{stem}_sweep.png'
        figure.savefig(path, dpi=110)
        plt.close(figure)
        paths.append(path)
    return paths


# --- quasi-static vs dynamic: thrust per watt, best stiffness ------------------------------------

BEST_COLUMNS = ('joint_stiffness', 'mean_thrust_N', 'mean_power_W', 'mean_damper_power_W',
                'thrust_per_watt_N_per_W', 'frequency_ratio', 'natural_frequency_Hz',
                'past_resonance', 'not_steady')


def best_stiffness(results: list[dict]) -> list[dict]:
    """For every combination of the other axes (A, f, the joint model, ...): the grid's k of
    most thrust per watt, with its row's numbers. Cases without a thrust per watt (no steady
    cycle, no power) are left out; a combination with none is too."""
    groups: dict[tuple, list[dict]] = {}
    for row in results:
        key = tuple((n, v) for n, v in row.items()
                    if n not in RESULT_COLUMNS and n not in ('case', 'wall_s', 'sim_s',
                                                             'joint_stiffness'))
        groups.setdefault(key, []).append(row)
    best = []
    for key, rows in groups.items():
        rows = [r for r in rows if r['thrust_per_watt_N_per_W'] is not None]
        if rows:
            winner = max(rows, key=lambda r: r['thrust_per_watt_N_per_W'])
            best.append({**dict(key), **{n: winner[n] for n in BEST_COLUMNS}})
    return best


def write_best_stiffness(path: Path, results: list[dict]) -> None:
    rows = best_stiffness(results)
    columns = [*(n for n in rows[0] if n not in BEST_COLUMNS), *BEST_COLUMNS] if rows \
        else ['amplitude', 'frequency', JOINT_MODEL, *BEST_COLUMNS]
    with open(path, 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


#: (result key or 'drive_power', label, scale, file stem) of the model comparison figures.
COMPARED = (('mean_thrust_N', 'mean thrust $\\bar F_T$ [mN]', 1e3, 'thrust'),
            ('drive_power', 'mean drive power $\\bar P_D + \\bar P_c$ [mW]', 1e3, 'power'),
            ('thrust_per_watt_N_per_W',
             'thrust per watt $\\bar F_T/(\\bar P_D + \\bar P_c)$ [N/W]', 1.0, 'thrust_per_watt'))


def _compared_value(row: dict, key: str) -> float | None:
    if key == 'drive_power':
        if row['mean_power_W'] is None:
            return None
        return row['mean_power_W'] + (row['mean_damper_power_W'] or 0.0)
    return row[key]


def plot_models(results: list[dict], grid: dict, out: Path) -> list[Path]:
    """Per quantity and x axis (f/f_n, k) one PNG, one panel per A: a line per k (or per f),
    quasi-static dashed beside dynamic solid in the same colour; f/f_n = 1 (resonance) and
    f/f_n = QUASI_STATIC_FREQUENCY_RATIO (the quasi-static model's limit) marked."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    if len(grid['frequency']) < 2 and len(grid['joint_stiffness']) < 2:
        return []
    amplitudes = grid['amplitude']
    other = {n: grid[n][0] for n in grid
             if n not in ('amplitude', 'frequency', 'joint_stiffness', JOINT_MODEL)}
    models = grid[JOINT_MODEL]
    columns = min(2, len(amplitudes))
    panel_rows = math.ceil(len(amplitudes) / columns)
    paths = []
    for key, label, scale, stem in COMPARED:
        for x_name, line_name in (('frequency_ratio', 'joint_stiffness'),
                                  ('joint_stiffness', 'frequency')):
            figure, panels = plt.subplots(panel_rows, columns, squeeze=False,
                                          figsize=(5.2 * columns, 3.9 * panel_rows))
            for panel, amplitude in zip(panels.flat, amplitudes):
                for number, line_value in enumerate(grid[line_name]):
                    for model in models:
                        rows = sorted((r for r in results if _matches(r, other)
                                       and math.isclose(r['amplitude'], amplitude)
                                       and math.isclose(r[line_name], line_value)
                                       and r[JOINT_MODEL] == model
                                       and _compared_value(r, key) is not None),
                                      key=lambda r: r[x_name])
                        panel.plot([r[x_name] for r in rows],
                                   [scale * _compared_value(r, key) for r in rows],
                                   MODEL_STYLE[model], color=f'C{number}', markersize=3)
                if x_name == 'frequency_ratio':
                    panel.set_xscale('log')
                    for ratio, style in ((1.0, ':'), (QUASI_STATIC_FREQUENCY_RATIO, '-.')):
                        panel.axvline(ratio, color='0.3', linestyle=style, linewidth=1.0)
                    panel.set_xlabel('drive frequency / natural frequency $f/f_n$ [-]')
                else:
                    _mark_stiffness_limits(panel, grid, other)
                    stiffness = grid['joint_stiffness']
                    if max(stiffness) > 20.0 * min(stiffness):  # decades of k: log scale
                        panel.set_xscale('log')
                    panel.set_xlabel('joint stiffness k [N·m/rad]')
                panel.set_ylabel(label)
                panel.set_title(f'A = {amplitude:.3f} rad ({math.degrees(amplitude):.0f}°)',
                                fontsize=9)
                panel.grid(alpha=0.3)
            for panel in panels.flat[len(amplitudes):]:
                panel.axis('off')
            unit = 'N·m/rad' if line_name == 'joint_stiffness' else 'Hz'
            symbol = 'k' if line_name == 'joint_stiffness' else 'f'
            handles = [Line2D([], [], color=f'C{n}', marker='o', markersize=3,
                              label=f'{symbol} = {v:.3g} {unit}')
                       for n, v in enumerate(grid[line_name])]
            handles += [Line2D([], [], color='0.2', linestyle=MODEL_STYLE[m][1:], label=m)
                        for m in models]
            handles += [Line2D([], [], color='0.3', linestyle=':', label='resonance $f/f_n = 1$'),
                        Line2D([], [], color='0.3', linestyle='-.',
                               label=f'quasi-static limit $f/f_n = {QUASI_STATIC_FREQUENCY_RATIO}$'
                               )]
            figure.legend(handles=handles, loc='center right', fontsize=8, frameon=False)
            against = 'f/f_n' if x_name == 'frequency_ratio' else 'k'
            held = ', '.join(f'{n} = {v:g}' for n, v in other.items())
            figure.suptitle(f'{label.split(" [")[0].split(" $")[0]} against {against}: '
                            f'{" vs ".join(models)} (fishsim sweep{"; " + held if held else ""})',
                            fontsize=10)
            figure.tight_layout(rect=(0, 0, 0.8, 1))
            path = out / f'{stem}_vs_{"frequency_ratio" if against == "f/f_n" else "k"}.png'
            figure.savefig(path, dpi=110)
            plt.close(figure)
            paths.append(path)
    return paths


def _mark_stiffness_limits(panel, grid: dict, other: dict) -> None:
    """On a k axis, per f (in its line's colour): the k of resonance, f_n = f (dotted), and of
    the quasi-static limit, f_n = f/QUASI_STATIC_FREQUENCY_RATIO (dash-dot), where in range.
    f_n is proportional to sqrt(k), so k(f_n) = k_1*(f_n/f_n(k_1)) ** 2."""
    low, high = min(grid['joint_stiffness']), max(grid['joint_stiffness'])
    values = {n: v for n, v in other.items() if n in FIN_FIELDS or n in DYNAMIC_FIELDS}
    unit_k = float(natural_frequency(DynamicParameters.from_values(**values,
                                                                   joint_stiffness=1.0)))
    for number, frequency in enumerate(grid['frequency']):
        for ratio, style in ((1.0, ':'), (QUASI_STATIC_FREQUENCY_RATIO, '-.')):
            k = (frequency / ratio / unit_k) ** 2  # f_n(k) = f_n(1)*sqrt(k) [Hz]
            if low <= k <= high:
                panel.axvline(k, color=f'C{number}', linestyle=style, linewidth=1.0)
