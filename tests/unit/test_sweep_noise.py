"""The sweep's noise rows: what the encoder's noise alone reads at the evaluated reversal
(qg_stack.sweep.noise_alone_inverse_m), against what the compensations leave there."""

from __future__ import annotations

import pytest
import yaml

from qg_common.scenario import default_scenario_path
from qg_stack import sweep
from qg_stack.closed_loop import simulate
from qg_stack.sweep_report import summary


@pytest.fixture(scope='module')
def base():
    return yaml.safe_load(default_scenario_path().read_text())


def noise_row(base, sigma_nm: float) -> sweep.Mismatch:
    return next(m for m in sweep.mismatches(base, quick=False)
                if m.parameter == 'noise [nm]' and m.value == sigma_nm)


def reading_nm(base, sigma_nm: float) -> float:
    scenario = sweep.scenario_for(base, noise_row(base, sigma_nm))
    return sweep.noise_alone_inverse_m(scenario, simulate(scenario, 'conventional')) * 1e9


def test_without_noise_the_noise_reads_nothing(base):
    scenario = sweep.scenario_for(base, sweep.mismatches(base, quick=True)[0])
    assert scenario.plant.encoder_noise_std_m == 0.0
    assert sweep.noise_alone_inverse_m(scenario, simulate(scenario, 'conventional')) == 0.0


def test_the_noise_reading_grows_in_proportion_to_the_noise(base):
    """The same seed's draws scaled: the loop is linear in the noise away from the reversal, so
    the reading scales with sigma, to the encoder's 1 nm count; and it is the peak of some 150
    samples, so between 2 and 4 sigma."""
    at_3, at_10 = reading_nm(base, 3.0), reading_nm(base, 10.0)
    assert at_10 == pytest.approx(at_3 * 10.0 / 3.0, abs=2.0)
    assert 20.0 < at_10 < 40.0


def test_on_the_10_nm_row_the_step_leaves_what_the_noise_alone_reads_above_the_bound(base):
    """Why the row is over issue 33's bound, max(10 %, 2 nm, 3 sigma): the paper's step leaves
    the noise's own reading (to a count), and that reading is above the bound, so no
    compensation that does not know the noise can meet it on this seed."""
    row = sweep.run_case(base, noise_row(base, 10.0), 20.0, 'inverse', time_offset=False)
    bound = max(0.1 * row.conv_inverse, 2e-9, 3.0 * 10e-9)
    assert row.prop_inverse == pytest.approx(row.noise_inverse, abs=1.5e-9)
    assert row.noise_inverse > bound
    assert summary([row])[0]['noise_alone_inverse_um'] == pytest.approx(row.noise_inverse * 1e6)
