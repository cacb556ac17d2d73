"""The two-inertia model identified from the learning's runs (qg_stack.stage_identification),
and the learning on its response."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from qg_common.scenario import default_scenario_path
from qg_controller.learned_correction import LearnedCorrection
from qg_stack import sweep
from qg_stack.closed_loop import error_after, paused_loop, simulate
from qg_stack.stage_identification import (
    PROBE_A,
    SCAN_HZ,
    SETTLED_M_PER_A,
    IdentifiedStage,
    identify_two_inertia,
    two_inertia_params,
    two_inertia_stage,
)
from qg_tuner.learning import LearningOptions, error_response_matrix, learn_correction


@pytest.fixture(scope='module')
def base():
    return yaml.safe_load(default_scenario_path().read_text())


def runs_of(base, parameter, label):
    """(the row's scenario, its conventional run, its step, the step's run)."""
    mismatch = next(m for m in sweep.mismatches(base, quick=False)
                    if (m.parameter, m.label) == (parameter, label))
    scenario = sweep.scenario_for(base, mismatch)
    conventional = simulate(scenario, 'conventional')
    step = sweep.injections_of(sweep.tune_step(scenario, conventional))
    return scenario, conventional, step, simulate(scenario, 'proposed', step_injections=step)


def test_the_screw_has_the_anti_resonance_and_damping_ratio_asked():
    """sqrt(k / J_t) = 2 pi f_ar, c = 2 zeta sqrt(k J_m J_t / (J_m + J_t)), the inertias and
    the viscosities add to the stage's, the viscosity split as the inertias."""
    two = two_inertia_params(0.015, 100.0, 1.91e-3, 150.0, 0.05, 0.3, 0.02)
    j_m, j_t = two.motor_inertia_kgm2, two.table_inertia_kgm2
    assert j_t == pytest.approx(100.0 * 1.91e-3 ** 2) and j_m + j_t == pytest.approx(0.015)
    assert math.sqrt(two.stiffness_nm_per_rad / j_t) == pytest.approx(2 * math.pi * 150.0)
    reduced = j_m * j_t / (j_m + j_t)
    assert two.damping_nms_per_rad / (2 * math.sqrt(two.stiffness_nm_per_rad * reduced)) \
        == pytest.approx(0.05)
    assert two.motor_viscosity_nms_per_rad + two.table_viscosity_nms_per_rad \
        == pytest.approx(0.02)
    assert two.motor_viscosity_nms_per_rad / two.table_viscosity_nms_per_rad \
        == pytest.approx(j_m / j_t)
    with pytest.raises(ValueError, match='lighter than the stage'):
        two_inertia_params(0.015, 1e4, 1.91e-3, 150.0, 0.05, 0.3)


def test_the_model_is_the_controllers_stage_not_the_plant(base):
    """The model keeps nothing of the row's plant but what the controller knows: J_n, D_n,
    the table's friction, no noise, no current lag."""
    scenario, *_ = runs_of(base, 'noise [nm]', '10')
    model = two_inertia_stage(scenario, 100.0, (300.0, 0.05, 0.3))
    assert model.plant.encoder_noise_std_m == 0.0
    assert model.plant.friction == scenario.friction_model
    assert model.plant.inertia_kgm2 == scenario.nominal_model.inertia_kgm2
    assert model.plant.two_inertia.motor_side_friction_fraction == 0.3
    assert two_inertia_stage(scenario, 100.0, None).plant.two_inertia is None


def test_a_paused_loop_runs_on_as_the_whole_run_does(base):
    """error_after from sample k is simulate's error there, bit for bit, and leaves the paused
    loop as it was (a second call gives the same)."""
    scenario, _, step, _ = runs_of(base, 'f_ar [Hz]', '300')
    correction = LearnedCorrection.from_arrays(1e-3, {1: np.linspace(1.0, 0.0, 40),
                                                      -1: np.linspace(-2.0, 0.0, 40)})
    whole = simulate(scenario, 'proposed', step_injections=step, learned_correction=correction)
    paused = paused_loop(scenario, 'proposed', 1499, step, correction)
    first = error_after(paused, 300, correction)
    assert np.array_equal(first, whole.error_m[1499:1799])
    assert np.array_equal(error_after(paused, 300, correction), first)


def test_the_screw_is_identified_from_the_conventional_run(base):
    """f_ar 300 Hz (zeta 0.05, 30 % of the friction on the motor side): found within 1 %, 0.02
    and 0.01; the fit predicts the step's run, which it did not see, 1000 times better than
    the rigid stage."""
    scenario, conventional, step, step_run = runs_of(base, 'f_ar [Hz]', '300')
    fit = identify_two_inertia(scenario, sweep.TABLE_MASS_KG, conventional, step_run, step)
    assert fit.anti_resonance_hz == pytest.approx(300.0, rel=0.01)
    assert fit.damping_ratio == pytest.approx(0.05, abs=0.02)
    assert fit.motor_side_friction_fraction == pytest.approx(0.3, abs=0.01)
    assert fit.residual_ratio < 1e-3 and fit.step_residual_ratio < 1e-3
    assert fit.as_json()['model'] == 'two-inertia' and fit.simulations > len(SCAN_HZ)
    # Again in this process, every model run now cached: the same fit, the same count (a
    # sweep's rows are the same whichever process ran which row before).
    again = identify_two_inertia(scenario, sweep.TABLE_MASS_KG, conventional, step_run, step)
    assert again == fit


def test_no_model_where_the_runs_show_no_resonance(base):
    """J/J_n 1.2 (a rigid stage heavier than its model): no two-inertia model explains its
    runs much better than the rigid one; the learning keeps the rigid one."""
    scenario, conventional, step, step_run = runs_of(base, 'J/J_n', '1.2')
    stage = IdentifiedStage(scenario, sweep.TABLE_MASS_KG, conventional, step_run, step)
    assert stage.fit is None and stage.response(None, 10, 20) is None
    assert stage.as_json() == {'model': 'rigid', 'why': 'no resonance evident'}


def test_the_models_response_is_its_finite_difference(base):
    """A column of the response: the change of the model's mirrored error over the last
    complete window (the reversal at 1.5 s, direction -1) from two whole runs with the
    waveform's sample changed; to within where a column's run stops (its change settled)."""
    scenario, conventional, step, step_run = runs_of(base, 'f_ar [Hz]', '300')
    stage = IdentifiedStage(scenario, sweep.TABLE_MASS_KG, conventional, step_run, step)
    n_learn, n_observe, j = 8, 300, 5
    response = stage.response(None, n_learn, n_observe)
    assert response.shape == (n_observe, n_learn)
    model = two_inertia_stage(scenario, sweep.TABLE_MASS_KG, stage.fit.parameters)
    probe = np.zeros(n_learn)
    probe[j] = PROBE_A
    runs = [simulate(model, 'proposed', step_injections=step, learned_correction=c)
            for c in (None, LearnedCorrection.from_arrays(1e-3, {1: probe, -1: probe}))]
    column = (runs[1].error_m - runs[0].error_m)[1500:1500 + n_observe] / PROBE_A
    assert np.abs(column).max() > 100 * SETTLED_M_PER_A
    assert np.allclose(response[:, j], column, rtol=0, atol=SETTLED_M_PER_A)
    assert not response[:j + 1, j].any()      # causal: a sample's current acts from the next


def test_the_learning_uses_a_stage_models_response_where_it_has_one(base):
    """A model without a response keeps the rigid rounds; one with a response is used in every
    round, with model_regularization, named in the rounds and in the JSON."""
    scenario, conventional, step, step_run = runs_of(base, 'f_ar [Hz]', '300')
    ts = scenario.sample_period_s

    class Fixed:
        def __init__(self, matrix):
            self.matrix, self.name, self.asked = matrix, 'a fixed model', []

        def response(self, correction, n_learn, n_observe):
            self.asked.append((n_learn, n_observe))
            return None if self.matrix is None else self.matrix[:n_observe, :n_learn]

        def as_json(self):
            return {'model': 'fixed'}

    def learn(model, **options):
        def run(correction):
            recording = simulate(scenario, 'proposed', step_injections=step,
                                 learned_correction=correction)
            return recording, recording
        return learn_correction(run, step_run, step_run, conventional,
                                sweep.design_from_scenario(scenario), scenario.nominal_model, ts,
                                scenario.controller.current_limit_a,
                                LearningOptions(rounds=1, **options), stage_model=model)

    none = learn(Fixed(None))
    assert none.as_json()['responses'] == ['nominal']
    assert none.as_json()['stage_model'] == {'model': 'fixed'}
    n_learn, n_observe = round(none.window_s / ts), round(none.observe_window_s / ts)
    # The rigid loop's own matrix as the model: with the same rho, round 1 is the rigid one's.
    rigid = Fixed(error_response_matrix(sweep.design_from_scenario(scenario),
                                        scenario.nominal_model, ts, n_learn, n_observe))
    same = learn(rigid, model_regularization=LearningOptions().regularization)
    assert same.as_json()['responses'] == ['a fixed model'] and rigid.asked == [
        (n_learn, n_observe)]
    assert np.array_equal(same.rounds[1].result.error_m, none.rounds[1].result.error_m)
    other = learn(rigid, model_regularization=1e-3)
    assert not np.array_equal(other.rounds[1].result.error_m, none.rounds[1].result.error_m)


def test_f_ar_150_hz_is_learned_within_its_bound_in_three_runs(base):
    """The sweep's row the rigid model's rounds could not learn (5.09 um left of 19.9 um):
    on the identified model's response three runs leave less than 10 % of the conventional
    inverse response, with a glitch no larger; the model found is the row's stage."""
    mismatch = next(m for m in sweep.mismatches(base, quick=False)
                    if (m.parameter, m.label) == ('f_ar [Hz]', '150'))
    row = sweep.run_case(base, mismatch, 20.0, 'inverse')
    assert row.learned_runs == 3
    assert row.learned_inverse <= 0.1 * row.conv_inverse
    assert row.learned_glitch <= row.conv_glitch + 1e-9
    assert all(r.startswith('identified two-inertia model') for r in row.learning['responses'])
    model = row.learning['stage_model']
    assert model['anti_resonance_hz'] == pytest.approx(150.0, rel=0.01)
    assert model['motor_side_friction_fraction'] == pytest.approx(0.3, abs=0.01)


def test_model_regularization_is_checked():
    from qg_tuner.errors import LearningError
    with pytest.raises(LearningError, match='model_regularization'):
        dataclasses.replace(LearningOptions(), model_regularization=0.0).check()
