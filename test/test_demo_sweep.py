"""`fishsim demo` and `fishsim sweep` end to end: real nodes, real bags, real figures."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fish_sim.lockstep import _ros_value
from fish_sim.physics.fin import FinParameters, cycle_statistics, simulate_cycles
from helpers import (FISHSIM, assert_png, assert_user_error, finished_small_sweep, fishsim,
                     read_csv)


def model_statistics(amplitude: float, frequency: float, **params) -> dict:
    """The quasi-static model over one densely sampled cycle (independent of the nodes)."""
    _, _, state = simulate_cycles(FinParameters(**params), amplitude, frequency,
                                  samples_per_cycle=20000)
    stats = cycle_statistics(state)
    return {'mean_thrust_N': float(stats.mean_thrust),
            'max_resistance_N': float(stats.max_resistance),
            'mean_power_W': float(stats.mean_power),
            'max_abs_phi_rad': float(stats.max_deflection)}


@pytest.mark.parametrize('hosting', ['processes', 'composed'])
def test_demo_reproduces_design_reference_values(tmp_path, hosting):
    """Fig. 6 case through the installed nodes: the reference numbers (msg_docs/reference.md),
    which it prints to 4 significant digits (rel 1e-3)."""
    run_dir = tmp_path / 'demo'
    args = ['demo', '--out', str(run_dir), '--cycles', '3']
    if hosting == 'composed':
        args.append('--composed')
    result = fishsim(*args)
    assert result.returncode == 0, result.stderr
    summary = json.loads((run_dir / 'analysis' / 'summary.json').read_text())
    # msg_docs/reference.md, A = pi/9, f = 1 Hz, k = 0.1 N*m/rad.
    reference = {'mean_thrust_N': 4.224e-3, 'max_resistance_N': 0.19477,
                 'mean_power_W': 23.58e-3, 'max_abs_phi_rad': 0.05882}
    for key, value in reference.items():
        assert summary[key] == pytest.approx(value, rel=1e-3), key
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
    assert_user_error(result)
    assert (existing / 'keep.txt').read_text() == 'precious'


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
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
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


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped one
def test_a_ctrl_c_dropped_by_a_finalizer_still_stops_the_sweep():
    """Python drops a KeyboardInterrupt raised in __del__ (Dask releases its futures there):
    the sweep's handler remembers the SIGINT and check(), called as each case finishes,
    raises it again; without a signal check() does nothing; the previous handler comes back."""
    from fish_sim.sweep.cli import Interrupts

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here, inside the finalizer

    previous = signal.getsignal(signal.SIGINT)
    interrupts = Interrupts()
    try:
        interrupts.check()
        Finalized()  # collected at once: its KeyboardInterrupt is printed and dropped
        assert interrupts.received
        with pytest.raises(KeyboardInterrupt):
            interrupts.check()
    finally:
        interrupts.restore()
    assert signal.getsignal(signal.SIGINT) is previous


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
        assert_user_error(result)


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


@pytest.mark.parametrize('bad', [
    ['--amplitude', '-1'], ['--amplitude', '2.0'], ['--frequency', '25'],
    ['--set', 'neutral_angle=1.0'], ['--set', 'amplitude=0.1:2.0:3']])
@pytest.mark.parametrize('mode', ['offline', 'nodes'])
def test_sweep_rejects_values_outside_the_controller_ranges(tmp_path, bad, mode):
    """A in [0, pi/2], f in (0, 20], theta0 in [-pi/4, pi/4] (msg_docs/parameters.md), offline
    and through the nodes alike, before any node starts and without results."""
    out = tmp_path / 'x'
    result = fishsim('sweep', '--out', str(out), *bad, *(['--offline'] if mode == 'offline'
                                                         else ['--workers', '1']), timeout=60)
    assert_user_error(result)
    assert 'range' in result.stderr, result.stderr
    assert not (out / 'sweep.csv').exists()


@pytest.mark.parametrize('option', ['--amplitude', '--frequency', '--joint-stiffness'])
def test_sweep_number_list_error_says_what_it_takes(tmp_path, option):
    result = fishsim('sweep', '--offline', '--out', str(tmp_path / 'x'), option, '0.4,abc',
                     timeout=60)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr and '<lambda>' not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert option in last and 'comma-separated numbers, e.g. 0.4,0.8' in last, result.stderr


@pytest.mark.parametrize('command', [['sweep', '--offline'], ['sweep'], ['demo']])
def test_unwritable_out_is_one_line(command):
    result = fishsim(*command, '--out', '/proc/fishsim_no/run', timeout=60)
    assert_user_error(result)
    assert '/proc/fishsim_no/run' in result.stderr


@pytest.mark.parametrize('bad', [['--rate', '0'], ['--rate', '-5'], ['--rate', '6000'],
                                 ['--amplitude', 'nan'], ['--amplitude', '2'],
                                 ['--frequency', '25'], ['--joint-stiffness', '-1'],
                                 ['--joint-stiffness', 'inf'], ['--clock-step', '0'],
                                 ['--clock-step', '11']])
def test_demo_rejects_bad_input_and_leaves_no_folder(tmp_path, bad):
    run_dir = tmp_path / 'nested' / 'demo'
    result = fishsim('demo', '--out', str(run_dir), *bad, timeout=60)
    assert_user_error(result)
    assert bad[0] in result.stderr
    assert not run_dir.exists()


def test_lockstep_session_that_cannot_start_cleans_up(tmp_path):
    """A node rejecting its parameters while the session is built: one FishSimError, and no
    rclpy context left behind (a second session in the same process starts)."""
    script = tmp_path / 'session.py'
    script.write_text(
        'from fish_sim.domains import claim_domain\n'
        'from fish_sim.errors import FishSimError\n'
        'from fish_sim.lockstep import LockstepSession\n'
        'import rclpy\n'
        'domain, lock = claim_domain()\n'
        'with lock:\n'
        '    try:\n'
        '        LockstepSession({"amplitude": 2.0, "frequency": 1.0, "rate": 100.0}, {},\n'
        '                        composed=True, domain_id=domain)\n'
        '    except FishSimError as error:\n'
        '        print("error:", error)\n'
        '    print("context left:", rclpy.ok())\n'
        '    with LockstepSession({"frequency": 1.0, "rate": 100.0}, {}, composed=True,\n'
        '                         domain_id=domain) as session:\n'
        '        print("second session:", rclpy.ok())\n')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                            timeout=60, env=env)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith('error: cannot start the nodes:') and 'amplitude' in lines[0]
    assert lines[1:] == ['context left: False', 'second session: True'], result.stdout


def test_sweep_case_that_fails_twice_is_one_line_and_marked_failed(tmp_path):
    """A case the controller rejects in the worker (the grid check that refuses A = 2 rad is
    skipped): retried once, then reported in one line and marked failed in sweep.csv; the other
    case runs, and the sweep exits 1."""
    script = tmp_path / 'failing_sweep.py'
    script.write_text(
        'import sys\n'
        'from fish_sim.cli import main\n'
        'from fish_sim.sweep import grid\n'
        "if __name__ == '__main__':\n"
        '    grid.check_grid = lambda values: None  # A = 2 rad reaches the controller\n'
        "    main(['sweep', '--out', sys.argv[1], '--amplitude', '0.3,2.0', '--frequency',\n"
        "          '2.0', '--joint-stiffness', '0.2', '--workers', '1', '--cycles', '1',\n"
        "          '--no-plots'])\n")
    out = tmp_path / 'sweep'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run([sys.executable, str(script), str(out)], capture_output=True,
                            text=True, timeout=120, env=env)
    assert result.returncode == 1, result.stdout + result.stderr
    lines = [line for line in result.stderr.splitlines() if 'failed twice' in line]
    assert len(lines) == 1 and 'case_00001' in lines[0] and 'amplitude' in lines[0], \
        result.stderr
    rows = read_csv(out / 'sweep.csv')
    assert [(row['amplitude'], row['failed']) for row in rows] == [('0.3', '0'), ('2.0', '1')]
    assert rows[1]['mean_thrust_N'] == '' and float(rows[0]['mean_thrust_N']) > 0
    assert sorted(p.name for p in (out / 'bags').glob('case_*')) == ['case_00000']


def test_ros_value_writes_numpy_numbers_as_plain_ones():
    assert _ros_value(np.float64(0.02)) == '0.02'
    assert _ros_value(np.int64(3)) == '3'
    assert _ros_value(np.bool_(True)) == 'true'
    assert _ros_value(0.25) == '0.25' and _ros_value('dynamic') == 'dynamic'


def test_sweep_linspace_axis_through_the_nodes(tmp_path):
    """--set NAME=START:STOP:N reaches the nodes as plain numbers (one worker, two cases)."""
    out = tmp_path / 'mass'
    result = fishsim('sweep', '--out', str(out), '--amplitude', '0.3', '--frequency', '2.0',
                     '--joint-stiffness', '0.2', '--set', 'fin_mass=0.01:0.03:2',
                     '--workers', '1', '--cycles', '1', '--no-plots')
    assert result.returncode == 0, result.stderr
    rows = read_csv(out / 'sweep.csv')
    assert [float(r['fin_mass']) for r in rows] == [0.01, 0.03]
    for row in rows:
        expected = model_statistics(0.3, 2.0, joint_stiffness=0.2, fin_mass=float(row['fin_mass']))
        assert float(row['mean_thrust_N']) == pytest.approx(expected['mean_thrust_N'], rel=1e-3)
    assert json.loads((out / 'grid.json').read_text())['fin_mass'] == [0.01, 0.03]


def test_sweep_resume_refuses_other_settings(tmp_path):
    """Finished cases are only reused with the settings they were run with."""
    out = tmp_path / 'sweep'
    args, before = finished_small_sweep(out)
    stamp = (out / 'bags' / 'case_00000' / 'case.json').stat().st_mtime_ns
    for other, named in ((['--cycles', '2'], '--cycles'),
                         (['--samples-per-cycle', '50'], '--samples-per-cycle'),
                         (['--settle-cycles', '2'], '--settle-cycles'),
                         (['--storage', 'sqlite3'], '--storage'),
                         (['--processes'], '--processes')):
        result = fishsim(*args, *other, timeout=60)
        assert_user_error(result)
        assert named in result.stderr, result.stderr
        assert (out / 'sweep.csv').read_text() == before
    # The default settle cycles of the quasi-static model given explicitly: the same run.
    result = fishsim(*args, '--settle-cycles', '1')
    assert result.returncode == 0, result.stderr
    assert 'resuming: 1 of 1' in result.stderr
    assert (out / 'bags' / 'case_00000' / 'case.json').stat().st_mtime_ns == stamp
