"""Beyond the paper's step: bound (11) relaxed and checked, on the experiment stand-in.

With the friction table identified on the plant (run_stack's default flow, here in process:
the same cores), the paper's step removes 28 % of the inverse response; the case
proposed_relaxed (the tuner's relaxation 'glitch', a predicted glitch 5 % above e_q, checked
on its run) must remove >= 80 % at every reversal with the glitch at most 5 % larger, while
the case proposed stays the paper's procedure.
"""

from __future__ import annotations

import pytest
from identification_data import identification_run, scenario_with

from qg_common.friction_table_file import write_table_csv
from qg_common.scenario import read_scenario_yaml, scenario_directory, scenario_from_mapping
from qg_stack.sweep import InProcessCases
from qg_tuner.cases import run_cases
from qg_tuner.evaluation import reversal_metrics
from qg_tuner.friction_identification import (
    IdentificationModel,
    identify_friction,
    recording_from_samples,
)


@pytest.fixture(scope='module')
def experiment_cases(tmp_path_factory):
    scenario = scenario_with(name='experiment.yaml')
    run = identification_run(scenario)
    k = range(run.t_s.size)
    identified = identify_friction(
        recording_from_samples(k, run.position_m, k, run.current_total_a,
                               scenario.sample_period_s, source='identification run'),
        IdentificationModel.from_scenario(scenario))
    table = tmp_path_factory.mktemp('table') / 'friction_table_identified.csv'
    write_table_csv(table, identified.displacement_m, identified.torque_nm)
    data = read_scenario_yaml((scenario_directory() / 'experiment.yaml').read_text())
    data['controller']['friction_table_file'] = str(table)
    cases_scenario = scenario_from_mapping(data)
    runner = InProcessCases(cases_scenario)
    return cases_scenario, runner, run_cases(runner)


def test_the_relaxed_and_checked_step_removes_the_lobe_the_paper_s_leaves(experiment_cases):
    scenario, runner, done = experiment_cases
    ts = scenario.sample_period_s
    conventional, paper, relaxed = (reversal_metrics(done.results[c], ts)
                                    for c in ('conventional', 'proposed', 'proposed_relaxed'))
    assert len(conventional) == len(relaxed) == 3
    for c, p, r in zip(conventional, paper, relaxed):
        assert p.inverse_peak_m > 0.6 * c.inverse_peak_m         # the paper's: ~28 % cut
        assert r.inverse_peak_m <= 0.2 * c.inverse_peak_m, (c, r)  # >= 80 % cut
        assert r.glitch_m <= 1.05 * c.glitch_m, (c, r)
    # One run: the measured glitch was within the limit at the tuned step.
    assert [check.scale for check in done.glitch_checks['proposed_relaxed']] == [1.0]
    # The paper's case is the paper's procedure: its relaxation 'cutoff', not the other's.
    assert runner.reports['proposed'].results[-1].relaxation.startswith('cutoff')
    assert runner.reports['proposed_relaxed'].results[-1].relaxation.startswith('glitch')
    assert runner.reports['proposed_relaxed'].results[-1].g_s_a > \
        2.0 * runner.reports['proposed'].results[-1].g_s_a
