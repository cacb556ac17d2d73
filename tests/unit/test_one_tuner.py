"""One tuner: the CLI (which run_stack runs on its bag), the sweep and the bench give one
(tau_s, g_s) on one recording, and the sweep's nominal case is run_stack's default step."""

from __future__ import annotations

import json

import pytest
import yaml

from qg_common.scenario import default_scenario_path, load_scenario
from qg_recording.bag import read_tracking_error
from qg_recording.bag_writing import write_tracking_error_bag
from qg_stack.closed_loop import simulate
from qg_stack.sweep import Mismatch, run_case, tune_step
from qg_tuner.cli import main as tune_main


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


@pytest.fixture(scope='module')
def conventional(scenario):
    return simulate(scenario, 'conventional')


def steps_of(report) -> dict:
    return {d: (r.tau_s, r.g_s_a) for d, r in report.results.items()}


def test_the_cli_and_the_sweep_tune_one_recording_to_one_step(tmp_path, scenario, conventional):
    bag = write_tracking_error_bag(tmp_path / 'conventional', conventional, 'conventional',
                                   scenario.sample_period_s)
    out = tmp_path / 'tuning.json'
    with pytest.raises(SystemExit) as ended:
        tune_main([str(bag), '--dry-run', '--json', str(out)])
    assert ended.value.code == 0
    cli = {row['direction']: (row['tau_s'], row['g_s_a']) for row in json.loads(out.read_text())}
    # The same recording in memory and read back from the bag: the same step, bit for bit.
    assert steps_of(tune_step(scenario, conventional)) == cli
    assert steps_of(tune_step(scenario, read_tracking_error(bag))) == cli


def test_the_sweep_nominal_case_is_the_default_step(scenario, conventional):
    """run_stack's default flow tunes 9 ms and 0.1366 A (docs/results/main-job.md, measured on the graph); the
    sweep's nominal row must give tau_s equal and g_s within 1 %."""
    base = yaml.safe_load(default_scenario_path().read_text())
    row = run_case(base, Mismatch('nominal', 'P_n', 1.0, {}, nominal=True), retune_above=20.0,
                   retune_relaxation='inverse', time_offset=False)
    assert round(row.tau_s * 1e3) == 9
    assert row.g_s == pytest.approx(0.1366, rel=0.01)

