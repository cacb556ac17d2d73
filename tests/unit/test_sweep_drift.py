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
    inverse response, two encoder counts), and never leaves more than without it."""
    monkeypatch.setattr(sweep_drift, 'drift_rows', functools.partial(
        sweep_drift.drift_rows, cases=CASE, changes=CHANGES))
    assert main(['--drift', '--out', str(tmp_path)]) == 0
    rows = json.loads((tmp_path / 'drift.json').read_text())
    assert [(r['change'], r['relearning']) for r in rows] == [
        (name, how) for name, _, _ in CHANGES for how in ('off', 'auto')]
    for off, auto in zip(rows[::2], rows[1::2]):
        assert {'case', 'change', 'inverse_um_conventional', 'inverse_um_left',
                'relearned'} <= set(off)
        assert off['case'] == 'J/J_n 1.1' and not off['relearned']
        assert off['inverse_um_conventional'] == auto['inverse_um_conventional']
        above = off['inverse_um_left'] > max(0.1 * off['inverse_um_conventional'], 2e-3) \
            or off['glitch_um_left'] > off['glitch_um_conventional'] + 1e-3
        assert auto['relearned'] == above
        assert auto['inverse_um_left'] <= off['inverse_um_left'] + 1e-9
        if not auto['relearned']:
            assert auto['inverse_um_left'] == off['inverse_um_left']
    assert any(r['relearned'] for r in rows)          # the option does something here
