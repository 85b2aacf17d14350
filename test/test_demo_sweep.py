"""`fishsim demo` and `fishsim sweep` end to end: real nodes, real bags, real figures."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image

from fish_sim.model import FinParameters, cycle_statistics, simulate_cycles
from ros_harness import executable

FISHSIM = executable('fishsim')


def fishsim(*args: str, timeout: float = 300.0, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([FISHSIM, *args], capture_output=True, text=True, timeout=timeout,
                          env=env, **kwargs)


def model_statistics(amplitude: float, frequency: float, **params) -> dict:
    """The quasi-static model over one densely sampled cycle (independent of the nodes)."""
    _, _, state = simulate_cycles(FinParameters(**params), amplitude, frequency,
                                  samples_per_cycle=20000)
    stats = cycle_statistics(state)
    return {'mean_thrust_N': float(stats.mean_thrust),
            'max_resistance_N': float(stats.max_resistance),
            'mean_power_W': float(stats.mean_power),
            'max_abs_phi_rad': float(stats.max_deflection)}


def assert_png(path: Path) -> None:
    assert path.stat().st_size > 10_000, f'{path} looks empty'
    pixels = image.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 200 and pixels.shape[1] > 300
    assert pixels[..., :3].std() > 0.05, f'{path} is a blank image'


@pytest.mark.parametrize('hosting', ['processes', 'composed'])
def test_demo_reproduces_design_reference_values(tmp_path, hosting):
    """Fig. 6 case through the installed nodes: DESIGN.md section 1's numbers (rel 1e-2)."""
    run_dir = tmp_path / 'demo'
    args = ['demo', '--out', str(run_dir), '--cycles', '3']
    if hosting == 'composed':
        args.append('--composed')
    result = fishsim(*args)
    assert result.returncode == 0, result.stderr
    summary = json.loads((run_dir / 'analysis' / 'summary.json').read_text())
    # DESIGN.md section 1, A = pi/9, f = 1 Hz, k = 0.1 N*m/rad.
    reference = {'mean_thrust_N': 4.224e-3, 'max_resistance_N': 0.19477,
                 'mean_power_W': 23.58e-3, 'max_abs_phi_rad': 0.05882}
    for key, value in reference.items():
        assert summary[key] == pytest.approx(value, rel=1e-2), key
    assert summary['cycles'] >= 3
    run = json.loads((run_dir / 'run.json').read_text())
    # Lockstep: every period of the run is on record, none dropped.
    assert run['periods'] == summary['samples']
    for name in ('thrust.png', 'resistance.png', 'power.png'):
        assert_png(run_dir / 'analysis' / name)
    assert (run_dir / 'analysis' / 'cycles.csv').read_text().count('\n') >= 4
    assert 'mean thrust' in result.stdout


def test_demo_is_deterministic(tmp_path):
    """Two lockstep runs record the same samples and give the same numbers."""
    summaries = []
    for name in ('a', 'b'):
        result = fishsim('demo', '--out', str(tmp_path / name), '--cycles', '2', '--composed')
        assert result.returncode == 0, result.stderr
        summaries.append(json.loads((tmp_path / name / 'analysis' / 'summary.json').read_text()))
    for key in ('samples', 'cycles', 'mean_thrust_N', 'max_resistance_N', 'mean_power_W'):
        assert summaries[0][key] == summaries[1][key], key


def test_demo_refuses_existing_output(tmp_path):
    existing = tmp_path / 'taken'
    existing.mkdir()
    (existing / 'keep.txt').write_text('precious')
    result = fishsim('demo', '--out', str(existing))
    assert result.returncode != 0
    assert len(result.stderr.strip().splitlines()) == 1
    assert 'Traceback' not in result.stderr
    assert (existing / 'keep.txt').read_text() == 'precious'


def read_csv(path: Path) -> list[dict]:
    with open(path) as handle:
        return list(csv.DictReader(handle))


GRID = ['--amplitude', '0.2,0.35', '--frequency', '0.8,1.6', '--joint-stiffness', '0.1,0.5']


def test_sweep_small_grid_matches_model_and_offline(tmp_path):
    out = tmp_path / 'sweep'
    result = fishsim('sweep', '--out', str(out), *GRID, '--workers', '2')
    assert result.returncode == 0, result.stderr
    rows = read_csv(out / 'sweep.csv')
    assert len(rows) == 8
    for row in rows:
        expected = model_statistics(float(row['amplitude']), float(row['frequency']),
                                    joint_stiffness=float(row['joint_stiffness']))
        for key in ('mean_thrust_N', 'max_resistance_N', 'mean_power_W'):
            assert float(row[key]) == pytest.approx(expected[key], rel=1e-3), (key, row)
        assert int(row['cycles']) == 3
        case_bag = out / 'bags' / f'case_{int(row["case"]):05d}'
        assert (case_bag / 'metadata.yaml').exists()
    for name in ('thrust_sweep.png', 'resistance_sweep.png', 'power_sweep.png'):
        assert_png(out / name)

    offline = tmp_path / 'offline'
    result = fishsim('sweep', '--offline', '--out', str(offline), *GRID)
    assert result.returncode == 0, result.stderr
    for node_row, offline_row in zip(rows, read_csv(offline / 'sweep.csv')):
        for key in ('mean_thrust_N', 'max_resistance_N', 'mean_power_W'):
            assert float(node_row[key]) == pytest.approx(float(offline_row[key]), rel=1e-3)


def test_sweep_resumes_after_interrupt(tmp_path):
    """SIGINT mid-sweep: finished cases stay, no partial case counts; a rerun completes."""
    out = tmp_path / 'sweep'
    args = [FISHSIM, 'sweep', '--out', str(out), '--amplitude', '0.2,0.3,0.35',
            '--frequency', '1.0,2.0', '--joint-stiffness', '0.2', '--workers', '1', '--no-plots']
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    process = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    bags = out / 'bags'
    deadline = time.monotonic() + 120
    while not (bags.exists() and len(list(bags.glob('case_*'))) >= 2):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, 'no case finished'
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    process.communicate(timeout=60)
    assert process.returncode != 0
    finished = sorted(p.name for p in bags.glob('case_*'))
    assert 2 <= len(finished) < 6
    for name in finished:
        assert (bags / name / 'case.json').exists() and (bags / name / 'metadata.yaml').exists()
    stamps = {name: (bags / name / 'case.json').stat().st_mtime_ns for name in finished}

    result = fishsim(*args[1:])
    assert result.returncode == 0, result.stderr
    assert 'resuming' in result.stderr
    rows = read_csv(out / 'sweep.csv')
    assert len(rows) == 6
    assert not list(bags.glob('.partial_*'))
    for name, stamp in stamps.items():  # finished cases were not run again
        assert (bags / name / 'case.json').stat().st_mtime_ns == stamp


def test_offline_sweep_default_grid_shows_paper_trends(tmp_path):
    """The default grid: mean thrust, max resistance, mean power rise with A and f; with k,
    mean thrust falls while max resistance and mean power rise."""
    out = tmp_path / 'offline'
    result = fishsim('sweep', '--offline', '--out', str(out), '--no-plots')
    assert result.returncode == 0, result.stderr
    rows = read_csv(out / 'sweep.csv')
    assert len(rows) == 4 * 5 * 6
    assert_trends(rows)


def assert_trends(rows: list[dict]) -> None:
    table = {(float(r['amplitude']), float(r['frequency']), float(r['joint_stiffness'])): r
             for r in rows}
    amplitudes = sorted({key[0] for key in table})
    frequencies = sorted({key[1] for key in table})
    stiffnesses = sorted({key[2] for key in table})

    def series(key, vary):
        for a in amplitudes if vary != 0 else [None]:
            for f in frequencies if vary != 1 else [None]:
                for k in stiffnesses if vary != 2 else [None]:
                    axis = (amplitudes, frequencies, stiffnesses)[vary]
                    values = []
                    for x in axis:
                        point = [a, f, k]
                        point[vary] = x
                        values.append(float(table[tuple(point)][key]))
                    yield np.array(values)

    for key in ('mean_thrust_N', 'max_resistance_N', 'mean_power_W'):
        for vary in (0, 1):
            for values in series(key, vary):
                assert np.all(np.diff(values) > 0), (key, vary, values)
    for values in series('mean_thrust_N', 2):
        assert np.all(np.diff(values) < 0), values
    for key in ('max_resistance_N', 'mean_power_W'):
        for values in series(key, 2):
            assert np.all(np.diff(values) > 0), (key, values)


def test_sweep_rejects_bad_grid(tmp_path):
    for bad in (['--joint-stiffness', '-1'], ['--set', 'fin_mass=abc'],
                ['--set', 'wingspan=1,2'], ['--frequency', '0']):
        result = fishsim('sweep', '--out', str(tmp_path / 'x'), *bad, timeout=60)
        assert result.returncode != 0, bad
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert 'Traceback' not in result.stderr


def test_sweep_extra_axis_from_yaml(tmp_path):
    """Any sim_node parameter as a grid axis, from a YAML grid file (offline is enough here:
    the node path takes the same cases)."""
    grid = tmp_path / 'grid.yaml'
    grid.write_text('amplitude: [0.3]\nfrequency: [1.0]\njoint_stiffness: [0.2]\n'
                    'fin_mass: [0.01, 0.02, 0.04]\n')
    out = tmp_path / 'mass'
    result = fishsim('sweep', '--offline', '--grid', str(grid), '--out', str(out), '--no-plots')
    assert result.returncode == 0, result.stderr
    rows = read_csv(out / 'sweep.csv')
    assert [float(r['fin_mass']) for r in rows] == [0.01, 0.02, 0.04]
    for row in rows:
        expected = model_statistics(0.3, 1.0, joint_stiffness=0.2, fin_mass=float(row['fin_mass']))
        assert float(row['mean_thrust_N']) == pytest.approx(expected['mean_thrust_N'], rel=1e-6)
    assert not math.isclose(float(rows[0]['mean_thrust_N']), float(rows[2]['mean_thrust_N']))
