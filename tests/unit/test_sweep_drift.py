"""The drift study (qg_stack.sweep_drift, ``scripts/sweep.py --drift``)."""

from __future__ import annotations

import functools
import json

import pytest
import yaml

import qg_stack.sweep_drift as sweep_drift
from qg_common.scenario import default_scenario_path
from qg_stack.sweep import Mismatch
from qg_stack.sweep_cli import main

CASE = (('J/J_n', '1.1'),)
CHANGES = (('T_c +20 %', 'coulomb', 1.2), ('J +20 %', 'inertia', 1.2),
           ('D +50 %', 'viscosity', 1.5))


@pytest.fixture(scope='module')
def base():
    return yaml.safe_load(default_scenario_path().read_text())


def test_a_change_scales_one_quantity_of_the_rows_plant(base):
    rigid = Mismatch('J/J_n', '1.1', 1.1, {'inertia_kgm2': 0.0165})
    tc = base['friction_model']['coulomb_torque_nm']
    assert sweep_drift.changed_mismatch(base, rigid, 'coulomb', 0.8).plant == {
        'inertia_kgm2': 0.0165, 'friction': {'coulomb_torque_nm': pytest.approx(0.8 * tc)}}
    assert sweep_drift.changed_mismatch(base, rigid, 'inertia', 1.2).plant['inertia_kgm2'] \
        == pytest.approx(1.2 * 0.0165)
    assert sweep_drift.changed_mismatch(base, rigid, 'viscosity', 0.5).plant[
        'viscosity_nms_per_rad'] == pytest.approx(0.5 * base['nominal_model']['viscosity_nms_per_rad'])
    two = Mismatch('f_ar [Hz]', '300', 300.0, {'two_inertia': {'motor_inertia_kgm2': 0.01,
                                                               'table_inertia_kgm2': 0.005}})
    heavier = sweep_drift.changed_mismatch(base, two, 'inertia', 1.2).plant['two_inertia']
    assert heavier == {'motor_inertia_kgm2': pytest.approx(0.012),
                       'table_inertia_kgm2': pytest.approx(0.006)}
    assert two.plant['two_inertia']['motor_inertia_kgm2'] == 0.01      # not changed in place


def test_drift_json_has_each_change_without_and_with_the_automatic_round(base, tmp_path,
                                                                        monkeypatch):
    """``--drift`` writes the rows; re-learning runs exactly where the correction as learned
    leaves more than the learning's bound on the changed plant (10 % of the conventional
    inverse response, two encoder counts, or a larger glitch), and where its round is kept
    the peak error about the reversal (glitch or inverse response) is smaller than without it."""
    monkeypatch.setattr(sweep_drift, 'drift_rows', functools.partial(
        sweep_drift.drift_rows, cases=CASE, changes=CHANGES))
    assert main(['--drift', '--out', str(tmp_path)]) == 0
    rows = json.loads((tmp_path / 'drift.json').read_text())
    assert [(r['change'], r['relearning']) for r in rows] == [
        (name, how) for name, _, _ in CHANGES for how in ('off', 'auto')]
    for off, auto in zip(rows[::2], rows[1::2]):
        assert {'case', 'change', 'inverse_um_conventional', 'inverse_um_left',
                'relearned', 'relearning_kept'} <= set(off)
        assert off['case'] == 'J/J_n 1.1' and not off['relearned']
        assert off['inverse_um_conventional'] == auto['inverse_um_conventional']
        above = off['inverse_um_left'] > max(0.1 * off['inverse_um_conventional'], 2e-3) \
            or off['glitch_um_left'] > off['glitch_um_conventional'] + 1e-3
        assert auto['relearned'] == above
        assert auto['relearning_kept'] <= auto['relearned']
        if auto['relearning_kept']:
            assert max(auto['inverse_um_left'], auto['glitch_um_left']) \
                < max(off['inverse_um_left'], off['glitch_um_left'])
        else:
            assert (auto['inverse_um_left'], auto['glitch_um_left']) \
                == (off['inverse_um_left'], off['glitch_um_left'])
    assert any(r['relearning_kept'] for r in rows)     # the option does something here


def test_one_round_over_the_half_period_brings_back_the_cut_of_a_coulomb_level_20_percent_low(
        base):
    """T_c -20 %: the table over-compensates, a lobe of 6.6 um at J/J_n 1.1, which the
    correction as learned keeps (a waveform after the reversal cannot move the integrator's
    share); one automatic round over the half-period, with the friction level as a basis
    function, cuts it by more than 90 % (the issue's bar) with a peak error smaller."""
    off, auto = sweep_drift.drift_rows(base, cases=CASE, changes=(('T_c -20 %', 'coulomb', 0.8),))
    assert off['inverse_um_conventional'] > 5.0
    assert off['cut_pct'] < 80.0
    assert auto['relearned'] and auto['relearning_kept']
    assert auto['cut_pct'] >= 90.0
    assert max(auto['inverse_um_left'], auto['glitch_um_left']) < 0.1 * off['inverse_um_left']


def test_the_peak_error_is_the_larger_of_glitch_and_inverse_response_at_the_worst_reversal():
    from qg_tuner.evaluation import ReversalMetrics
    from qg_tuner.learning import LearningRound

    def metrics(glitch, inverse):
        return ReversalMetrics(1.0, 1, glitch, 0.01, inverse, 0.02, 0.0)
    round_ = LearningRound(1, None, (metrics(0.3e-6, 0.1e-6), metrics(0.2e-6, 0.5e-6)), 0.0,
                           True)
    assert sweep_drift.peak_error_m(round_) == pytest.approx(0.5e-6)
