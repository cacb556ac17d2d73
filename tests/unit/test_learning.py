"""Norm-optimal iterative learning of a correction current (qg_tuner.learning)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from identification_data import identification_run

from qg_common.scenario import load_scenario, scenario_directory
from qg_controller.design import design_from_scenario
from qg_controller.friction_table import FrictionTable
from qg_controller.learned_correction import LearnedCorrection
from qg_recording.axis_recording import AxisRecording
from qg_stack.closed_loop import simulate
from qg_stack.sweep import injections_of, tune_step
from qg_tuner.errors import LearningError
from qg_tuner.evaluation import ReversalMetrics, reversal_metrics, window_metrics
from qg_tuner.friction_identification import (
    IdentificationModel,
    IdentificationOptions,
    identify_friction,
    recording_from_samples,
)
from qg_tuner.learning import (
    LearningOptions,
    LearningResult,
    LearningRound,
    error_response_matrix,
    error_weights,
    learn_correction,
    learning_update,
    lifted_response,
    needs_learning,
    secant_response,
    sized_learn_window,
)
from qg_tuner.step_response import unit_step_error

TS = 1e-3


@pytest.fixture(scope='module')
def default_loop():
    scenario = load_scenario(None)
    return scenario, design_from_scenario(scenario)


def test_the_lifted_response_is_the_pulse_response_of_the_step_response(default_loop):
    scenario, design = default_loop
    p = error_response_matrix(design, scenario.nominal_model, TS, 40, 60)
    e_us = unit_step_error(design, scenario.nominal_model, TS, 60, model='sampled')
    assert p.shape == (60, 40)
    assert np.all(np.diag(p) == 0.0) and np.all(np.triu(p[:40]) == 0.0)   # causal, one sample late
    assert np.allclose(p[:40].sum(axis=1), e_us[:40], rtol=0, atol=1e-15)  # pulses sum to a step
    assert np.array_equal(p[5:45, 5], p[0:40, 0])                           # time invariant
    assert np.all(p[1:6, 0] < 0.0)            # a positive current first makes e_m < 0 (eq. 9)


def windows_recording(e_mirrored: np.ndarray, reversals: int = 3) -> AxisRecording:
    """A recording whose every reversal window (alternating directions, 1 s apart) has the
    mirrored error ``e_mirrored``, the start of motion before them."""
    n = 1000
    t = np.arange((reversals + 1) * n) * TS
    tau = np.mod(t, 1.0)
    direction = np.ones(t.size, dtype=np.int8)
    error = np.zeros(t.size)
    for r in range(1, reversals + 1):
        d = -1 if r % 2 else 1
        direction[r * n:(r + 1) * n] = d
        error[r * n:r * n + e_mirrored.size] = -d * e_mirrored
    return AxisRecording(t_s=t, error_m=error, time_since_reversal_s=tau,
                         reversal_direction=direction, source='windows')


def test_one_round_on_an_exact_model_removes_what_the_current_can_reach(default_loop):
    """The textbook identity of norm-optimal ILC: with the plant its model and rho -> 0 the
    update is the least-squares solution, and an error made by a waveform is cancelled."""
    scenario, design = default_loop
    p = error_response_matrix(design, scenario.nominal_model, TS, 50, 80)
    made_by = 0.2 * np.sin(np.linspace(0, 3, 50))
    error = p @ made_by
    options = LearningOptions(regularization=1e-12, learn_window_s=0.05, observe_window_s=0.08)
    c = learning_update(None, windows_recording(error), p, TS, 20.0, options)
    for d in (-1, 1):
        assert np.abs(p @ c.waveform(d) + error).max() < 1e-6 * np.abs(error).max()
    assert np.allclose(c.waveform(-1), -made_by, atol=1e-5)


def test_regularization_shortens_the_update_and_the_current_limit_bounds_it(default_loop):
    scenario, design = default_loop
    p = error_response_matrix(design, scenario.nominal_model, TS, 50, 80)
    error = p @ np.ones(50)
    # Tikhonov: the norm of the regularized least-squares solution falls as rho grows.
    sizes = [np.linalg.norm(learning_update(None, windows_recording(error), p, TS, 20.0,
                                            LearningOptions(regularization=rho, learn_window_s=0.05,
                                                            observe_window_s=0.08)).waveform(1))
             for rho in (1e-6, 1e-2, 1.0)]
    assert sizes[0] > sizes[1] > sizes[2] > 0.0
    clipped = learning_update(None, windows_recording(100 * error), p, TS, 0.5,
                              LearningOptions(regularization=1e-6, learn_window_s=0.05,
                                              observe_window_s=0.08))
    assert clipped.peak_a() == pytest.approx(0.5)


def test_bad_options_are_one_line():
    for options, word in ((LearningOptions(gain=0.0), 'gain'),
                          (LearningOptions(regularization=-1.0), 'regularization'),
                          (LearningOptions(observe_window_s=0.01), 'observe_window_s'),
                          (LearningOptions(rounds=0), 'rounds')):
        with pytest.raises(LearningError, match=word):
            options.check()


def test_a_later_dip_deeper_than_the_glitch_does_not_hide_the_lobe_before_it():
    """The metric the learning is judged on: a step too large makes a second dip; the lobe
    between the dips is still the inverse response, the glitch the deeper dip."""
    tau = np.arange(60)
    e_m = (-1.30 * np.exp(-0.5 * ((tau - 8) / 2.5) ** 2)
           + 0.45 * np.exp(-0.5 * ((tau - 18) / 3) ** 2)
           - 1.33 * np.exp(-0.5 * ((tau - 31) / 4) ** 2))
    # At the paper's reversal (d = -1) e = e_m.
    glitch, tau_q, inverse, tau_p = window_metrics(e_m, -1, TS)
    assert glitch == pytest.approx(1.33, rel=0.01) and tau_q == pytest.approx(0.031)
    assert inverse == pytest.approx(0.45, rel=0.02) and tau_p == pytest.approx(0.018)



@pytest.mark.parametrize('lobe', [0.9, 0.1])
def test_a_lobe_of_the_inverse_sign_before_the_dip_is_the_inverse_response(lobe):
    """A table larger than the stage's friction (6.5 um at J/J_n 1.1 with T_c -20 %), or a
    learned waveform that pushes too early: the error rises the inverse way after the reversal
    and dips after it. That lobe is the inverse response where it is the larger, whether or not
    it exceeds the glitch."""
    tau = np.arange(80)
    e_m = (lobe * np.exp(-0.5 * ((tau - 10) / 3.0) ** 2)
           - 0.3 * np.exp(-0.5 * ((tau - 30) / 4.0) ** 2)
           + 0.05 * np.exp(-0.5 * ((tau - 50) / 5.0) ** 2))
    glitch, tau_q, inverse, tau_p = window_metrics(e_m, -1, TS)
    assert glitch == pytest.approx(0.3, rel=0.02) and tau_q == pytest.approx(0.030)
    assert inverse == pytest.approx(lobe, rel=0.01) and tau_p == pytest.approx(0.010)
    # Mirrored at the other reversal, the same numbers.
    assert window_metrics(-e_m, 1, TS) == (glitch, tau_q, inverse, tau_p)


def test_the_error_carried_to_the_reversal_is_not_its_inverse_response():
    """J/J_n = 0.8: the feedforward's inertia error before the reversal leaves e_m = 37 nm at
    tau = 0, falling into the glitch; the inverse response is the lobe after the dip."""
    tau = np.arange(80)
    e_m = (0.037 * np.exp(-tau / 2.0) - 0.6 * np.exp(-0.5 * ((tau - 8) / 3.0) ** 2)
           + 0.02 * np.exp(-0.5 * ((tau - 30) / 5.0) ** 2))
    glitch, tau_q, inverse, tau_p = window_metrics(e_m, -1, TS)
    assert inverse == pytest.approx(0.02, rel=0.05) and tau_p == pytest.approx(0.030)


def test_learning_refuses_where_the_step_leaves_little(default_loop):
    """On the default scenario the paper's step leaves 0.2 %: no round is run."""
    scenario, design = default_loop
    from qg_stack.closed_loop import simulate as run_core
    conventional = run_core(scenario, 'conventional')
    step = injections_of(tune_step(scenario, conventional))
    proposed = run_core(scenario, 'proposed', step_injections=step)
    runs = []
    with pytest.raises(LearningError, match='already leaves at most'):
        learn_correction(lambda c: runs.append(c), proposed, proposed, conventional, design,
                         scenario.nominal_model, TS, scenario.controller.current_limit_a)
    assert runs == []


def test_learning_is_asked_only_where_the_step_leaves_much():
    from qg_tuner.evaluation import ReversalMetrics

    def m(inverse):
        return [ReversalMetrics(0.5, -1, 1e-6, 0.008, inverse, 0.02, 1e-7)]
    assert needs_learning(m(0.5e-6), m(1e-6), 0.2) is None
    assert 'already leaves at most 10.0%' in needs_learning(m(0.1e-6), m(1e-6), 0.2)
    assert 'no inverse response above 2 nm' in needs_learning(m(1e-9), m(1e-9), 0.2, 2e-9)


@pytest.fixture(scope='module')
def experiment_identified():
    """The experiment stand-in with the friction table identified on it, as run_stack's
    default flow does (the identification motion, mode none, then identify_friction)."""
    scenario = load_scenario(scenario_directory() / 'experiment.yaml')
    run = identification_run(scenario)
    k = np.arange(run.t_s.size)
    result = identify_friction(
        recording_from_samples(k, run.position_m, k, run.current_total_a, TS, source='run'),
        IdentificationModel.from_scenario(scenario), IdentificationOptions())
    return scenario, FrictionTable(result.displacement_m, result.torque_nm)


def test_on_the_experiment_stand_in_three_rounds_cut_the_inverse_response_by_80_percent(
        experiment_identified):
    """Issue 26's bar, in process: >= 80 % of the conventional inverse response removed at
    every reversal with the glitch at most 5 % larger, in the rounds of the default options;
    each round lowers the error (monotone on this plant)."""
    scenario, table = experiment_identified
    conventional = simulate(scenario, 'conventional', friction_table=table)
    step = injections_of(tune_step(scenario, conventional))
    proposed = simulate(scenario, 'proposed', step_injections=step, friction_table=table)
    conv = reversal_metrics(conventional, TS)

    def run(correction: LearnedCorrection):
        recording = simulate(scenario, 'proposed', step_injections=step, friction_table=table,
                             learned_correction=correction)
        return recording, recording

    result = learn_correction(run, proposed, proposed, conventional, design_from_scenario(scenario),
                              scenario.nominal_model, TS, scenario.controller.current_limit_a)
    rms = [r.rms_m for r in result.rounds]
    assert all(b < a for a, b in zip(rms, rms[1:]))
    best = result.best
    assert best.index == 3 and result.runs == 3
    for before, after in zip(conv, best.metrics):
        assert after.inverse_peak_m <= 0.2 * before.inverse_peak_m
        assert after.glitch_m <= 1.05 * before.glitch_m


def _conventional_like(e_mirrored: np.ndarray) -> AxisRecording:
    """A conventional run whose glitch is large (nothing the learning makes is larger)."""
    return windows_recording(e_mirrored)


DELAY = 1        # samples the 'true' loop lags the model by


def _plant_unlike_its_model(design, scenario, n_learn, n_observe):
    """(nominal P, the 'true' P of a loop unlike the model: its stage 1.5 times heavier and
    one sample slower, the pulse response of another loop) and the error to remove."""
    nominal = error_response_matrix(design, scenario.nominal_model, TS, n_learn, n_observe)
    heavier = type(scenario.nominal_model)(**{**scenario.nominal_model.__dict__,
                                              'inertia_kgm2': 1.5 * scenario.nominal_model
                                              .inertia_kgm2})
    true_pulse = np.concatenate((np.zeros(DELAY), error_response_matrix(
        design, heavier, TS, 1, n_observe)[:-DELAY, 0]))
    true = lifted_response(true_pulse, n_learn)
    # An error the true loop's current can remove (made by a smooth waveform of it).
    tau = np.arange(n_learn)
    e0 = true @ (0.3 * np.exp(-0.5 * ((tau - 12) / 5.0) ** 2) - 0.1 * np.exp(-tau / 20.0))
    return nominal, true, e0


def _learn_on(true, e0, options, design, scenario, big_glitch=True):
    """learn_correction on a linear 'plant' e = e0 + P_true w (every window alike)."""
    n_learn = true.shape[1]

    def recording_of(correction):
        w = np.zeros(n_learn)
        if correction is not None:
            have = correction.waveform(-1)[:n_learn]
            w[:have.size] = have
        return windows_recording(e0 + true @ w)

    start = recording_of(None)
    conventional = windows_recording(-5e-6 * np.exp(-np.arange(e0.size) / 5.0)
                                     + np.where(np.arange(e0.size) > 10, 2e-7, 0.0)) \
        if big_glitch else start
    runs = []

    def run(correction):
        runs.append(correction)
        r = recording_of(correction)
        return r, r
    result = learn_correction(run, start, start, conventional, design, scenario.nominal_model,
                              TS, 20.0, options)
    return result, runs


def test_learning_converges_on_a_loop_unlike_its_model_with_the_response_identified(
        default_loop):
    """A loop 1.5 times heavier and a sample late: three rounds on the response identified
    from the rounds (Broyden's secant) leave less than 20 % of the error's RMS, and less than
    the nominal response alone does; the secant's textbook properties: after a pair
    P_identified dw = de exactly, and P is unchanged on what is orthogonal to dw."""
    scenario, design = default_loop
    n_learn, n_observe = 60, 90
    nominal, true, e0 = _plant_unlike_its_model(design, scenario, n_learn, n_observe)
    base = LearningOptions(learn_window_s=n_learn * TS, observe_window_s=n_observe * TS,
                           size_window=False, tail_weight=1.0)
    rms0 = float(np.sqrt(np.mean(e0 ** 2)))
    with_identified, runs = _learn_on(true, e0, base, design, scenario)
    nominal_only, _ = _learn_on(true, e0, dataclasses.replace(base, identify='none'), design,
                                scenario)
    assert len(runs) == 3 and with_identified.runs == 3
    assert [r.response for r in with_identified.rounds] == [
        'none', 'nominal', 'identified (secant) from 2 pair(s)',     # a pair per direction
        'identified (secant) from 4 pair(s)']
    assert with_identified.best.rms_m < 0.2 * rms0
    assert with_identified.best.rms_m < 0.9 * nominal_only.best.rms_m
    dw = np.random.default_rng(1).normal(size=n_learn)
    secant = secant_response(nominal, [(dw, true @ dw)])
    assert np.allclose(secant @ dw, true @ dw, rtol=0, atol=1e-12 * np.abs(true @ dw).max())
    other = np.zeros(n_learn)
    other[0] = 1.0
    other -= dw * (dw @ other) / (dw @ dw)          # orthogonal to dw: left as it was
    assert np.allclose(secant @ other, nominal @ other, rtol=0, atol=1e-15)


def test_the_guard_builds_every_update_on_the_best_round_so_far(default_loop):
    """A loop whose sign is the model's opposite: round 1 makes the error worse; round 2 is
    built on round 0 (its waveform, its error), never on round 1, and round 0 is kept."""
    scenario, design = default_loop
    n_learn, n_observe = 40, 60
    nominal, _, e0 = _plant_unlike_its_model(design, scenario, n_learn, n_observe)
    options = LearningOptions(learn_window_s=n_learn * TS, observe_window_s=n_observe * TS,
                              size_window=False, identify='none', rounds=2)
    result, runs = _learn_on(-nominal, e0, options, design, scenario)
    assert result.rounds[1].rms_m > result.rounds[0].rms_m
    assert result.best.index == 0
    # Built on round 0: the same update again (round 1's waveform), not one from round 1.
    assert np.allclose(runs[1].waveform(-1), runs[0].waveform(-1))


def test_below_the_floor_the_rms_decides_which_round_is_kept():
    """The kept round: the smallest inverse response, then the RMS; inverse responses below
    the floor (what the encoder cannot tell from nothing) are equal, so a round 0.02 nm
    'better' under a 2 nm floor does not win over one of half the RMS."""
    def round_(index, inverse_nm, rms_nm, glitch_ok=True):
        metric = ReversalMetrics(1.5, -1, 500e-9, 0.01, inverse_nm * 1e-9, 0.1, rms_nm * 1e-9)
        return LearningRound(index, None, (metric,), rms_nm * 1e-9, glitch_ok)

    rounds = [round_(0, 40.0, 300.0), round_(1, 0.60, 100.0), round_(2, 0.62, 50.0),
              round_(3, 0.1, 10.0, glitch_ok=False)]
    assert LearningResult(rounds).best.index == 1                 # no floor: 0.60 < 0.62
    assert LearningResult(rounds, floor_m=2e-9).best.index == 2   # both below 2 nm: the RMS
    above = [round_(0, 40.0, 300.0), round_(1, 3.0, 100.0), round_(2, 3.5, 50.0)]
    assert LearningResult(above, floor_m=2e-9).best.index == 1    # above it the inverse decides


def test_the_learning_window_ends_where_the_error_does():
    e = np.zeros(300)
    e[10:50] = 1e-7                     # the error lasts 50 samples; a noise of 1 nm after it
    e[50:] = 1e-9 * np.sin(np.arange(250))
    assert sized_learn_window([e], 300, 2e-9, 30) == 49 + 30
    assert sized_learn_window([e], 60, 2e-9, 30) == 60                 # at most the longest
    assert sized_learn_window([np.zeros(300)], 300, 2e-9, 30) == 30    # at least the margin
    later = e.copy()
    later[120] = -5e-8                  # another direction's error lasts longer
    assert sized_learn_window([e, later], 300, 2e-9, 30) == 150


def test_the_weights_count_the_metrics_window_whole_and_the_tail_less():
    w = error_weights(400, TS, LearningOptions(tail_weight=0.3))
    assert np.all(w[:200] == 1.0) and np.all(w[200:] == 0.3)


def test_learning_is_asked_where_the_step_leaves_nanometres_above_the_noise_or_a_larger_glitch():
    from qg_tuner.evaluation import ReversalMetrics

    def m(inverse, glitch=1e-6):
        return [ReversalMetrics(0.5, -1, glitch, 0.008, inverse, 0.02, 1e-7)]
    assert needs_learning(m(0.15e-6), m(1e-6), 0.1) is None               # 15 % > 10 %
    assert needs_learning(m(0.05e-6), m(1e-6), 0.1) is not None           # 5 %
    assert needs_learning(m(5e-9), m(20e-9), 0.1, 3e-9) is None           # 25 %, above 3 nm
    assert needs_learning(m(2.5e-9), m(20e-9), 0.1, 3e-9) is not None     # under the noise
    assert needs_learning(m(1e-9, 1.2e-6), m(1e-6), 0.1, 2e-9, 0.0, 1e-9) is None  # glitch
