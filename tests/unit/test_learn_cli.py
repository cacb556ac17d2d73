"""qg learn (qg_tuner.learn_cli): a round of the learned correction from a user's own bag."""

from __future__ import annotations

import json

import pytest

from qg_common.scenario import load_scenario
from qg_controller.design import design_from_scenario
from qg_controller.learned_correction import (
    LearnedCorrection,
    load_learned_correction,
    save_learned_correction,
)
from qg_controller.step_injection import StepInjection, StepInjectionSet
from qg_recording.bag_writing import write_tracking_error_bag
from qg_stack.closed_loop import simulate
from qg_tuner.learn_cli import main
from qg_tuner.learning import LearningOptions, error_response_matrix, learning_update

STEP = StepInjectionSet(StepInjection(0.009, 0.1379), StepInjection(0.009, 0.1379))


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    scenario = load_scenario(None)
    ts = scenario.sample_period_s
    folder = tmp_path_factory.mktemp('learn')
    start = LearnedCorrection(ts, to_positive=(0.01,) * 30, to_negative=(-0.02,) * 30)
    correction = save_learned_correction(folder / 'current.csv', start)
    proposed = simulate(scenario, 'proposed', step_injections=STEP, learned_correction=start)
    conventional = simulate(scenario, 'conventional')
    return dict(scenario=scenario, folder=folder, start=start, correction=correction,
                proposed=proposed,
                bag=write_tracking_error_bag(folder / 'proposed', proposed, 'proposed', ts),
                conventional=write_tracking_error_bag(folder / 'conventional', conventional,
                                                      'conventional', ts))


def test_a_round_from_a_bag_is_the_learning_update_of_the_recorded_run(runs, capsys):
    out = runs['folder'] / 'next.csv'
    summary = runs['folder'] / 'round.json'
    assert main([str(runs['bag']), '--correction', str(runs['correction']), '--out', str(out),
                 '--conventional', str(runs['conventional']), '--json', str(summary)]) == 0
    scenario = runs['scenario']
    ts = scenario.sample_period_s
    options = LearningOptions()
    response = error_response_matrix(design_from_scenario(scenario), scenario.nominal_model, ts,
                                     round(options.learn_window_s / ts),
                                     round(options.observe_window_s / ts))
    expected = learning_update(runs['start'], runs['proposed'], response, ts,
                               scenario.controller.current_limit_a, options)
    assert load_learned_correction(out) == expected
    printed = capsys.readouterr().out
    assert 'conventional' in printed and 'learned_correction_file' in printed
    data = json.loads(summary.read_text())
    assert data['peak_current_a'] == expected.peak_a() and len(data['reversals']) == 3


@pytest.mark.parametrize('case', ['conventional bag', 'bad correction', 'bad option'])
def test_bad_input_is_one_line_and_writes_nothing(runs, capsys, case):
    folder = runs['folder']
    out = folder / f'{case}.csv'
    argv = {'conventional bag': [str(runs['conventional']), '--out', str(out)],
            'bad correction': [str(runs['bag']), '--out', str(out), '--correction',
                               str(folder / 'missing.csv')],
            'bad option': [str(runs['bag']), '--out', str(out), '--gain', '2']}[case]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: ') and err.count('\n') == 1, err
    assert not out.exists()
