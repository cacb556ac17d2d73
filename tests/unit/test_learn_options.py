"""What each option of ``python -m qg_tuner.learn_cli`` does (in-process, on runs simulated in
process and written as bags): the windows set the correction's length and the error it sees,
the regularization damps the update, the scenario is the loop's, the namespace the topic's."""

from __future__ import annotations

import re

import numpy as np
import pytest
from foreign_recordings import renamed_topics
from test_learn_cli import STEP

from qg_common.scenario import load_scenario, scenario_directory
from qg_controller.learned_correction import LearnedCorrection, load_learned_correction
from qg_recording.bag_writing import write_tracking_error_bag
from qg_stack.closed_loop import simulate
from qg_tuner.learn_cli import main


@pytest.fixture(scope='module')
def bag(tmp_path_factory, scenario):
    proposed = simulate(scenario, 'proposed', step_injections=STEP)
    return write_tracking_error_bag(tmp_path_factory.mktemp('learn') / 'proposed', proposed,
                                    'proposed', scenario.sample_period_s)


def learn(bag, out, *options, capsys):
    assert main([str(bag), '--out', str(out), *map(str, options)]) == 0
    return load_learned_correction(out), capsys.readouterr().out


def samples(correction: LearnedCorrection) -> int:
    return len(correction.to_positive)


def test_the_learn_window_is_the_correction_s_length(tmp_path, bag, scenario, capsys):
    ts = scenario.sample_period_s
    for window_s in (0.05, 0.1):
        correction, _ = learn(bag, tmp_path / 'c.csv', '--learn-window-s', window_s, capsys=capsys)
        assert samples(correction) == round(window_s / ts)
        assert len(correction.to_negative) == round(window_s / ts)


def rms_nm(printed: str):
    found = re.search(r'RMS of e over (\d+) samples after each: ([\d.]+) nm', printed)
    return int(found.group(1)), float(found.group(2))


def test_the_observe_window_is_the_error_it_sees(tmp_path, bag, scenario, capsys):
    """Over the first 20 ms after each reversal (the glitch) the RMS is larger than over
    300 ms (the glitch and the long settled tail); the observe window is at least the learn
    window."""
    ts = scenario.sample_period_s
    _, short = learn(bag, tmp_path / 'a.csv', '--learn-window-s', 0.02, '--observe-window-s', 0.02,
                     capsys=capsys)
    _, long = learn(bag, tmp_path / 'b.csv', '--learn-window-s', 0.02, '--observe-window-s', 0.3,
                    capsys=capsys)
    assert rms_nm(short)[0] == round(0.02 / ts) and rms_nm(long)[0] == round(0.3 / ts)
    assert rms_nm(short)[1] > rms_nm(long)[1]


def test_a_larger_regularization_damps_the_update(tmp_path, bag, capsys):
    """From no correction the update is (P'P + rho I)^-1 P' e: its size falls as rho grows."""
    peaks = [learn(bag, tmp_path / f'{rho}.csv', '--regularization', rho, capsys=capsys)[0].peak_a()
             for rho in (1e-4, 1e-2, 1.0)]
    assert peaks[0] > peaks[1] > peaks[2] > 0.0


def test_the_scenario_is_the_loop_s(tmp_path, bag, scenario, capsys):
    """The default scenario named by its file gives the same round; one with twice the
    nominal inertia (P_n halved) asks a larger current for the same error."""
    default = scenario_directory() / 'default.yaml'
    same, _ = learn(bag, tmp_path / 'a.csv', '--scenario', default, capsys=capsys)
    plain, _ = learn(bag, tmp_path / 'b.csv', capsys=capsys)
    assert same == plain
    text = default.read_text()
    line = re.search(r'^  inertia_kgm2: .*$', text, re.M).group(0)
    heavy = tmp_path / 'heavy.yaml'
    heavy.write_text(text.replace(line, f'  inertia_kgm2: {2 * scenario.nominal_model.inertia_kgm2!r}', 1)
                     .replace('friction_tables/', f'{scenario_directory()}/friction_tables/'))
    assert load_scenario(heavy).nominal_model.inertia_kgm2 == 2 * scenario.nominal_model.inertia_kgm2
    other, _ = learn(bag, tmp_path / 'c.csv', '--scenario', heavy, capsys=capsys)
    assert other.peak_a() > plain.peak_a()
    assert not np.allclose(other.to_negative, plain.to_negative)


def test_the_namespace(tmp_path, bag, capsys):
    axis = renamed_topics(bag, tmp_path / 'axis', {'/tracking_error': '/axis/tracking_error'})
    assert main([str(axis), '--out', str(tmp_path / 'x.csv')]) == 2
    assert '/tracking_error' in capsys.readouterr().err
    assert learn(axis, tmp_path / 'a.csv', '--namespace', 'axis', capsys=capsys)[0] == \
        learn(bag, tmp_path / 'b.csv', capsys=capsys)[0]


def test_half_period_learns_over_the_whole_half_period_from_a_bag(tmp_path, capsys):
    """--half-period: on a plant 20 % heavier than its model (the feedforward's inertia error
    lasts the half-period) the round spans the 500 ms between reversals, is
    qg_tuner.basis_learning.half_period_update of the recorded run, and, run again, leaves a
    smaller error over the windows than the lobe's round from the same bag."""
    import yaml

    from qg_common.scenario import default_scenario_path
    from qg_controller.design import design_from_scenario
    from qg_stack import sweep
    from qg_tuner.basis_learning import half_period_update, steady_means
    from qg_tuner.learning import LearningOptions
    base = yaml.safe_load(default_scenario_path().read_text())
    heavy = sweep.scenario_for(base, next(m for m in sweep.mismatches(base, quick=False)
                                          if (m.parameter, m.label) == ('J/J_n', '1.2')))
    ts = heavy.sample_period_s
    run = simulate(heavy, 'proposed', step_injections=STEP)
    bag = write_tracking_error_bag(tmp_path / 'proposed', run, 'proposed', ts)
    half, printed = learn(bag, tmp_path / 'half.csv', '--half-period', capsys=capsys)
    lobe, _ = learn(bag, tmp_path / 'lobe.csv', capsys=capsys)
    assert samples(half) == 500 and samples(lobe) == 300
    expected = half_period_update(None, run, design_from_scenario(load_scenario(None)),
                                  load_scenario(None).nominal_model, ts,
                                  heavy.controller.current_limit_a, LearningOptions())
    assert half == expected

    def rms_after(correction):
        again = simulate(heavy, 'proposed', step_injections=STEP, learned_correction=correction)
        windows = steady_means(again, again.error_m, ts, 500)
        return float(np.sqrt(np.mean(np.concatenate(list(windows.values())) ** 2)))
    assert rms_after(half) < 0.5 * rms_after(lobe)
