"""run_stack end to end, as a user runs it: a short run on its own ROS domain."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytestmark = pytest.mark.integration   # starts node processes over DDS

from qg_stack.processes import fresh_domain_id, ros_env  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def processes_mentioning(text: str) -> list:
    """PIDs of live processes whose command line mentions ``text`` (e.g. the run folder)."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if text in cmdline and int(entry.name) != os.getpid():
            found.append(int(entry.name))
    return found


def short_run(folder: Path, *options: str):
    """``run_stack.py --cycles 2`` (and ``options``) on a domain of its own: (its output, its
    JSON summary, its run folder)."""
    out = folder / 'run'
    summary_path = folder / 'summary.json'
    env = ros_env(fresh_domain_id())
    result = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'run_stack.py'), '--cycles', '2', '--out', str(out),
         '--json', str(summary_path), *options],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True,
        timeout=1500)   # 22 s simulated in all; 411 s measured on a loaded 2-core machine
    assert result.returncode == 0, result.stdout[-4000:]
    assert not processes_mentioning(str(out)), 'run_stack left processes behind'
    return result.stdout, json.loads(summary_path.read_text()), out


@pytest.fixture(scope='module')
def separate(tmp_path_factory):
    """The short run, each node its own process (the default)."""
    return short_run(tmp_path_factory.mktemp('separate'))


def test_run_stack_end_to_end(separate):
    stdout, summary, out = separate
    five = ('none', 'conventional', 'proposed', 'time_offset', 'time_offset_and_step')
    assert set(summary['cases']) == set(five)
    # The paper's step leaves 0.2 % here: the learned case is left out, saying why, and no
    # learning episode runs.
    assert summary['learning'] == {}
    assert 'already leaves at most' in summary['left_out']['proposed_learned']
    assert not (out / 'bags' / 'proposed_learned_round_1').exists()
    for case in five:
        assert Path(summary['bags'][case], 'metadata.yaml').is_file()
    assert (out / 'bags' / 'identification' / 'metadata.yaml').is_file()
    table = summary['friction_table']
    assert table['source'] == 'identified' and Path(table['path']).is_file()
    assert 0.0 <= table['max_error_fraction_of_tc'] < 0.05, table   # identified within 5 % of Tc
    assert 0.0 <= summary['time_offset_s'] <= 0.01
    assert summary['figures'] and all(Path(f).is_file() for f in summary['figures'])
    assert any(Path(f).name.startswith('friction_') for f in summary['figures'])   # Fig. 6
    # The friction at each substep only in the episodes Fig. 6 draws; the true position in all.
    from qg_recording.bag import read_plant_diagnostics
    for case in ('none', 'conventional', 'proposed'):
        friction = read_plant_diagnostics(summary['bags'][case]).friction_substeps_a
        assert friction.shape[1] == 100 and np.isfinite(friction).all(), case
    trials = sorted((out / 'bags').glob('time_offset_trial_*'))
    assert trials
    for bag in [out / 'bags' / 'identification', trials[0],
                Path(summary['bags']['time_offset_and_step'])]:
        diagnostics = read_plant_diagnostics(bag)
        assert diagnostics.friction_substeps_a is None, bag
        assert np.isfinite(diagnostics.position_true_m[1:]).all(), bag
    assert {row['direction'] for row in summary['tuning']} == {1, -1}

    cases = summary['cases']
    period_s = 1.0  # the default reference: 1 Hz
    conventional = {r['t_s']: r for r in cases['conventional']['reversals']}
    proposed = {r['t_s']: r for r in cases['proposed']['reversals']}
    later = [t for t in conventional if t > period_s - 1e-9]
    assert later, summary
    for t in later:
        c, p = conventional[t], proposed[t]
        assert p['inverse_peak_um'] <= 0.1 * c['inverse_peak_um'], (t, c, p)
        assert p['glitch_um'] <= 1.02 * c['glitch_um'], (t, c, p)
    for r in cases['none']['reversals']:
        assert r['glitch_um'] > 10.0
    # The tuned offset's direction of effect on the default scenario (measured in process:
    # 0.5 ms, inverse 0.3010 -> 0.0136 um, glitch 0.7122 -> 0.0365 um): both smaller.
    offset = {r['t_s']: r for r in cases['time_offset']['reversals']}
    both = {r['t_s']: r for r in cases['time_offset_and_step']['reversals']}
    for t in later:
        c, o, b = conventional[t], offset[t], both[t]
        assert o['inverse_peak_um'] < 0.2 * c['inverse_peak_um'], (t, c, o)
        assert o['glitch_um'] < c['glitch_um'], (t, c, o)
        assert b['inverse_peak_um'] <= 0.2 * c['inverse_peak_um'], (t, c, b)
        assert b['glitch_um'] <= 1.02 * c['glitch_um'], (t, c, b)
    assert 'recorded' in stdout and ' 0 missing' in stdout

    # One tuner: the sweep's tuning of the recording of (b) is run_stack's step, exactly.
    from qg_common.scenario import load_scenario
    from qg_recording.bag import read_tracking_error
    from qg_stack.sweep import tune_step
    sweep = tune_step(load_scenario(out / 'scenario_cases.yaml'),
                      read_tracking_error(Path(summary['bags']['conventional'])))
    assert {row['direction']: (row['tau_s'], row['g_s_a']) for row in summary['tuning']} == \
        {d: (r.tau_s, r.g_s_a) for d, r in sweep.results.items()}



def test_realtime_paces_the_plant_by_the_wall_clock(tmp_path):
    """--realtime: the plant steps at 1 kHz of wall time, so no case runs faster than real
    time (lockstep runs as fast as the nodes answer); the model's table (no identification
    run). Composed in one process: a real-time loop across processes misses deadlines when
    the suite's other worker loads the 2 cores (a run ended by the controller's alarm once),
    one process on one executor holds them (ros-jazzy-wheels.md: 0.03 % missed). Two cycles:
    a window that lost samples leaves the others."""
    stdout, summary, _ = short_run(tmp_path, '--realtime', '--composed', '--friction-table',
                                   'model')
    start = next(line for line in stdout.splitlines() if line.startswith('qg: scenario'))
    assert 'steps per case, real time' in start and 'lockstep' not in start
    factors = summary['real_time_factors']
    assert {'none', 'conventional', 'proposed'} <= set(factors)
    assert all(0.0 < f <= 1.02 for f in factors.values()), factors


def test_composed_gives_the_numbers_of_the_separate_processes(separate, tmp_path):
    """--composed: plant, controller and recorder of each case in one process; lockstep makes
    every case the same run, so every number of the summary is the separate run's."""
    stdout, composed, _ = short_run(tmp_path, '--composed')
    assert 'composed in one process' in stdout and 'composed in one process' not in separate[0]
    for key in ('cases', 'tuning', 'time_offset_s', 'time_offset_trials',
                'time_offset_and_step_tuning', 'steps_per_case', 'left_out'):
        assert composed[key] == separate[1][key], key
    assert composed['friction_table']['max_error_fraction_of_tc'] == \
        separate[1]['friction_table']['max_error_fraction_of_tc']

def test_console_script_takes_the_same_options():
    """``ros2 run qg_stack run_stack`` runs the installed console script: the same main."""
    from ament_index_python.packages import get_package_prefix

    def options(cmd):
        out = subprocess.run(cmd + ['--help'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             universal_newlines=True, timeout=120)
        assert out.returncode == 0, out.stdout
        return sorted(w for w in out.stdout.split() if w.startswith('--'))

    installed = Path(get_package_prefix('qg_stack')) / 'lib' / 'qg_stack' / 'run_stack'
    assert options([str(installed)]) == options([sys.executable,
                                                 str(REPO / 'scripts' / 'run_stack.py')])


def test_run_stack_learns_where_the_step_falls_short_as_the_core_does(tmp_path):
    """The experiment stand-in with a table identified on it (in process, as the default flow
    identifies it on the graph), one cycle: the learned case runs its rounds as episodes, each
    round's numbers and correction file are the in-process learning's bit for bit, and the
    kept round is the case's bag."""
    import numpy as np

    from qg_common.scenario import load_scenario, scenario_directory
    from qg_controller.design import design_from_scenario
    from qg_controller.friction_table import save_csv
    from qg_controller.learned_correction import load_learned_correction
    from qg_controller.step_injection import StepInjection, StepInjectionSet
    from qg_recording.bag import read_tracking_error
    from qg_stack.closed_loop import simulate
    from qg_stack.learning_study import identified_friction_table
    from qg_tuner.learning import learn_correction

    experiment = scenario_directory() / 'experiment.yaml'
    table_path = tmp_path / 'identified.csv'
    save_csv(identified_friction_table(load_scenario(experiment)), table_path,
             ['identified in process on the experiment stand-in'])
    out, summary_path = tmp_path / 'run', tmp_path / 'summary.json'
    env = ros_env(fresh_domain_id())
    result = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'run_stack.py'), '--scenario', str(experiment),
         '--cycles', '1', '--friction-table', str(table_path), '--out', str(out),
         '--json', str(summary_path)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True,
        timeout=1500)
    assert result.returncode == 0, result.stdout[-4000:]
    summary = json.loads(summary_path.read_text())
    learning = summary['learning']['proposed_learned']
    assert learning['runs'] == 3 and summary['left_out'] == {}, learning
    kept = learning['kept_round']
    assert summary['bags']['proposed_learned'].endswith(f'proposed_learned_round_{kept}')

    # The same learning in process, from the same conventional and proposed runs.
    scenario = load_scenario(out / 'scenario_cases.yaml')
    ts = scenario.sample_period_s
    conventional = read_tracking_error(Path(summary['bags']['conventional']))
    proposed = read_tracking_error(Path(summary['bags']['proposed']))
    tuned = {row['direction']: StepInjection(row['tau_s'], row['g_s_a'])
             for row in summary['tuning']}
    step = StepInjectionSet(tuned.get(1), tuned.get(-1))
    np.testing.assert_array_equal(proposed.error_m,
                                  simulate(scenario, 'proposed', step_injections=step).error_m)

    def run(correction):
        recording = simulate(scenario, 'proposed', step_injections=step,
                             learned_correction=correction)
        return recording, recording

    core = learn_correction(run, proposed, proposed, conventional,
                            design_from_scenario(scenario), scenario.nominal_model, ts,
                            scenario.controller.current_limit_a)
    assert [r.as_json() for r in core.rounds] == learning['rounds']
    for index in range(1, 4):
        graph = read_tracking_error(out / 'bags' / f'proposed_learned_round_{index}')
        np.testing.assert_array_equal(graph.error_m, core.rounds[index].result.error_m)
        assert load_learned_correction(out / f'proposed_learned_round_{index}.csv') == \
            core.rounds[index].correction
