"""The learned correction: its file, its signs, and how the control law adds it."""

from __future__ import annotations

import numpy as np
import pytest

from qg_common.scenario import load_scenario
from qg_controller.law import Controller
from qg_controller.learned_correction import (
    LearnedCorrection,
    LearnedCorrectionError,
    load_learned_correction,
    save_learned_correction,
)
from qg_controller.step_injection import StepInjection, StepInjectionSet


def test_the_current_is_the_paper_sign_mirrored_per_direction_and_zero_outside():
    c = LearnedCorrection(1e-3, to_positive=(0.1, 0.2), to_negative=(0.3,))
    # Paper's reversal (d = -1): +w; the other (d = +1): -w, as -d g_s for the step.
    assert c.current_a(0.0, -1) == 0.3 and c.current_a(0.0, 1) == -0.1
    assert c.current_a(0.001, 1) == -0.2 and c.current_a(0.0009999999, 1) == -0.2  # on the grid
    assert c.current_a(0.002, 1) == 0.0 and c.current_a(0.001, -1) == 0.0
    assert c.current_a(-0.001, 1) == 0.0
    # Between samples (a reversal between two of the controller's): linear in tau, 0 after.
    assert c.current_a(0.0004, 1) == pytest.approx(-(0.1 + 0.4 * (0.2 - 0.1)))
    assert c.current_a(0.0015, 1) == pytest.approx(-0.5 * 0.2)       # toward 0 after the last
    assert c.current_a(0.0004, -1) == pytest.approx(0.6 * 0.3)
    assert c.peak_a() == 0.3


def test_the_file_round_trips_at_full_precision(tmp_path):
    c = LearnedCorrection.from_arrays(1e-3, {1: np.array([0.1, 1 / 3]), -1: np.array([2 / 7])})
    path = save_learned_correction(tmp_path / 'c.csv', c, comments=['learned by a test'])
    assert path.read_text().startswith('# learned by a test\ndirection,tau_s,current_a\n')
    assert load_learned_correction(path) == c


@pytest.mark.parametrize('body, reason', [
    ('direction,tau_s,current_a\n+1,0.0,0.1\n', 'at least two samples'),
    ('direction,tau_s,current_a\n+1,0.0,0.1\n+1,0.002,0.1\n-1,0.0,1\n-1,0.001,1\n',
     'expected 0.002'),
    ('direction,tau_s,current_a\n+2,0.0,0.1\n', 'direction must be +1 or -1'),
    ('direction,tau_s,current_a\n+1,0.0,nan\n', 'not finite'),
    ('direction,tau_s,current_a\n+1,0.0,x\n', 'not a number'),
    ('tau_s,current_a\n', 'header must be'),
    ('direction,tau_s,current_a\n', 'no sample'),
])
def test_a_bad_file_is_one_line_naming_it(tmp_path, body, reason):
    path = tmp_path / 'bad.csv'
    path.write_text(body)
    with pytest.raises(LearnedCorrectionError) as err:
        load_learned_correction(path)
    assert reason in str(err.value) and str(path) in str(err.value)
    assert '\n' not in str(err.value)


def test_the_law_adds_it_to_the_step_in_mode_proposed_only_after_real_reversals():
    scenario = load_scenario(None)
    ts = scenario.sample_period_s
    step = StepInjectionSet(StepInjection(0.009, 0.1), StepInjection(0.009, 0.1))
    correction = LearnedCorrection(ts, to_positive=(0.5,) * 20, to_negative=(0.25,) * 20)
    plain = Controller(scenario, 'proposed', step_injections=step)
    learned = Controller(scenario, 'proposed', step_injections=step, learned_correction=correction)
    k_reversal = int(round(0.5 / ts))           # the paper's reversal, d = -1
    for k in range(k_reversal + 5):
        a, b = plain.update(k, 0.0), learned.update(k, 0.0)
        extra = b.current_step_injection_a - a.current_step_injection_a
        # the start of motion is no reversal: nothing there; after 0.5 s: +0.25 A (d = -1)
        assert extra == pytest.approx(0.25 if k >= k_reversal else 0.0), k
    learned.set_mode('conventional')
    assert learned.update(k_reversal + 5, 0.0).current_step_injection_a == 0.0


def test_the_law_refuses_a_correction_it_cannot_apply_and_keeps_the_last_good():
    scenario = load_scenario(None)
    good = LearnedCorrection(scenario.sample_period_s, to_positive=(0.1, 0.2))
    law = Controller(scenario, 'proposed', learned_correction=good)
    with pytest.raises(LearnedCorrectionError, match='current limit'):
        law.set_learned_correction(LearnedCorrection(scenario.sample_period_s, (1e3,)))
    with pytest.raises(LearnedCorrectionError, match='controller runs at'):
        law.set_learned_correction(LearnedCorrection(2e-3, (0.1,)))
    assert law.learned_correction == good
