"""A friction-compensation time offset."""

import math

import numpy as np
import pytest

from qg_controller.law import Controller, ControllerError
from qg_stack.closed_loop import scenario_friction_table, simulate
from qg_tuner.time_offset import OffsetTrial, next_trial_offset, tune_time_offset


def test_offset_zero_is_the_conventional_compensation_bit_for_bit(scenario):
    plain = simulate(scenario, 'conventional', steps=700)
    zero = simulate(scenario, 'conventional', steps=700, friction_table_time_offset_s=0.0)
    for key in ('error_m', 'current_total_a', 'current_friction_compensation_a'):
        assert np.array_equal(getattr(plain, key), getattr(zero, key))


@pytest.mark.parametrize('offset_s', [1e-4, 5e-4, 9.99e-4])
def test_the_table_is_read_at_the_reference_of_t_plus_offset(scenario, offset_s):
    """Independent oracle: r(t) = A (1 - cos 2 pi f t), reversals at m / 2f."""
    table = scenario_friction_table(scenario)
    ref = scenario.reference
    k_t = scenario.nominal_model.torque_constant_nm_per_a
    controller = Controller(scenario, 'conventional', friction_table=table,
                            friction_table_time_offset_s=offset_s)
    for k in range(480, 530):    # across the reversal at 0.5 s
        out = controller.update(k, 0.0)
        t = k * scenario.sample_period_s + offset_s
        r = ref.amplitude_m * (1 - math.cos(2 * math.pi * ref.frequency_hz * t))
        m = math.floor(2 * ref.frequency_hz * t + 1e-9)
        direction = -1 if m % 2 else 1
        r_rev = 2 * ref.amplitude_m if m % 2 else 0.0
        expected = table.torque_nm(abs(r - r_rev), direction) / k_t
        assert out.current_friction_compensation_a == pytest.approx(expected, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize('bad', [-1e-4, 0.02, float('nan'), float('inf')])
def test_out_of_range_offset_is_refused_and_the_old_one_kept(scenario, bad):
    controller = Controller(scenario, 'conventional', friction_table_time_offset_s=3e-4)
    with pytest.raises(ControllerError, match='friction_table_time_offset_s'):
        controller.set_friction_table_time_offset(bad)
    assert controller.friction_table_time_offset_s == 3e-4


def test_secant_step_hits_the_zero_of_a_linear_measure():
    trials = [OffsetTrial(0.0, 2e-7, 0.0, 0.0), OffsetTrial(5e-4, 4e-8, 0.0, 0.0)]
    assert next_trial_offset(trials, 1e-3) == pytest.approx(6.25e-4)
    # clipped to one period
    assert next_trial_offset([OffsetTrial(0.0, 2e-7, 0, 0), OffsetTrial(1e-4, 1.9e-7, 0, 0)],
                             1e-3) == 1e-3


def test_tuned_offset_reduces_inverse_response_and_glitch_on_the_default_scenario(scenario):
    """Measured direction of the effect (no modelling error): a lead near Ts/2 removes most of
    both; the procedure needs at most three runs beyond the conventional one."""
    short = scenario.with_reference(cycles=1)
    runs = []

    def run(offset_s):
        runs.append(offset_s)
        return simulate(short, 'conventional', friction_table_time_offset_s=offset_s)

    tuning = tune_time_offset(run, short.sample_period_s, max_runs=3)
    chosen = next(t for t in tuning.trials if t.offset_s == tuning.offset_s)
    assert 0.0 < tuning.offset_s <= short.sample_period_s
    assert len(runs) <= 4
    assert chosen.inverse_m < 0.2 * tuning.conventional.inverse_m
    assert chosen.glitch_m <= tuning.conventional.glitch_m
