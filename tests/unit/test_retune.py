"""Re-tuning from the measured proposed error (qg_tuner.retune): how steps combine, and the
loop on a plant where superposition with the model's e_us is off by a known factor."""

import numpy as np
import pytest
from planted import G_S0, K_S0, planted_e_c

from qg_common.scenario import load_scenario
from qg_controller.design import design_from_scenario
from qg_controller.step_injection import StepInjection, StepInjectionSet
from qg_recording.axis_recording import AxisRecording
from qg_tuner.retune import RetuneError, direction_windows, retune_direction, retune_loop
from qg_tuner.step_response import unit_step_error
from qg_tuner.tuning import predict_error, tune_direction, tune_trace

TS = 1e-3
N = 500                       # samples per reversal window (0.5 s, the default reference)


@pytest.fixture(scope='module')
def setting():
    scenario = load_scenario()
    design = design_from_scenario(scenario)
    e_us = unit_step_error(design, scenario.nominal_model, TS, N, 'continuous')
    return scenario, design, e_us


def tau():
    return np.arange(N) * TS


def test_the_planted_conventional_error_tunes_to_the_planted_step(setting):
    scenario, design, e_us = setting
    result = tune_direction(tau(), planted_e_c(e_us), -1, design, scenario.nominal_model, TS,
                            relaxation='none')
    assert round(result.tau_s / TS) == K_S0 and result.g_s_a == pytest.approx(G_S0, rel=1e-6)


@pytest.mark.parametrize('direction', [-1, 1])
def test_same_timing_the_sizes_add(setting, direction):
    """A step too small at the right time: tuned on e_p, the increment is at the same tau_s,
    and the total is the planted step."""
    scenario, design, e_us = setting
    e_p_m = predict_error(planted_e_c(e_us), e_us, K_S0, 0.4 * G_S0)   # measured = model here
    step = retune_direction(tau(), -direction * e_p_m, direction,
                            StepInjection(K_S0 * TS, 0.4 * G_S0), design,
                            scenario.nominal_model, TS, relaxation='none')
    assert step.how == 'added'
    assert step.injection.tau_s == pytest.approx(K_S0 * TS)
    assert step.tuning.g_s_a == pytest.approx(0.6 * G_S0, rel=1e-6)     # the increment
    assert step.injection.g_s_a == pytest.approx(G_S0, rel=1e-6)


@pytest.mark.parametrize('previous', [StepInjection(17 * TS, 0.05), StepInjection(K_S0 * TS, 0.3)],
                         ids=['other timing', 'overshoot'])
def test_other_timing_or_overshoot_retunes_the_total(setting, previous):
    """The virtual conventional error e_p - g e_us(tau - tau_s) is e_c again when the model
    holds, so the total is the planted step (tau_s moved / g_s lowered)."""
    scenario, design, e_us = setting
    k_s = int(round(previous.tau_s / TS))
    e_p_m = predict_error(planted_e_c(e_us), e_us, k_s, previous.g_s_a)
    step = retune_direction(tau(), e_p_m, -1, previous, design, scenario.nominal_model, TS,
                            relaxation='none')
    assert step.how == 'retuned total'
    assert round(step.injection.tau_s / TS) == K_S0
    assert step.injection.g_s_a == pytest.approx(G_S0, rel=1e-6)


def synthetic_trace(e_c_m, e_us, injections: StepInjectionSet, gain: float):
    """A 2-cycle trace (start of motion, then reversals at 0.5 s d=-1, 1.0 s d=+1, 1.5 s d=-1)
    of a linear plant whose real e_us is ``gain`` times the model's: e_m = e_c + gain g e_us."""
    t, e, tau_, direction = [], [], [], []
    for index, d in enumerate((1, -1, 1, -1)):
        injection = injections.for_direction(d) if index else None
        e_m = e_c_m.copy()
        if injection is not None:
            e_m = predict_error(e_c_m, e_us, int(round(injection.tau_s / TS)),
                                gain * injection.g_s_a)
        t.append(index * 0.5 + np.arange(N) * TS)
        e.append(-d * e_m)
        tau_.append(np.arange(N) * TS)
        direction.append(np.full(N, d))
    return AxisRecording(t_s=np.concatenate(t), error_m=np.concatenate(e),
                         time_since_reversal_s=np.concatenate(tau_),
                         reversal_direction=np.concatenate(direction), source='synthetic')


def test_direction_windows_skip_the_first_reversal(setting):
    _, _, e_us = setting
    trace = synthetic_trace(planted_e_c(e_us), e_us, StepInjectionSet(), 1.0)
    windows = direction_windows(trace, TS)
    assert windows[-1][2] == 1 and windows[1][2] == 1          # 1.5 s and 1.0 s only
    assert direction_windows(trace, TS, skip_first_reversal=False)[-1][2] == 2
    np.testing.assert_allclose(windows[-1][1], planted_e_c(e_us), rtol=0, atol=1e-20)


def _describe(gain, result):
    return f'\ngain {gain}: ' + '; '.join(
        f'round {r.index}: g_s {r.steps[-1].injection.g_s_a:.4f} A ({r.steps[-1].how}), '
        f'inverse {r.inverse_m * 1e9:.2f} nm, glitch x{r.glitch_ratio:.3f}'
        f'{"" if r.kept else " (not kept)"}' for r in result.rounds) + f'; {result.stop_reason}'


def _loop(setting, gain, **options):
    scenario, design, e_us = setting
    e_c_m = planted_e_c(e_us)
    conventional = synthetic_trace(e_c_m, e_us, StepInjectionSet(), gain)
    initial = tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                         conventional.reversal_direction,
                         design, scenario.nominal_model, TS, t=conventional.t_s,
                         relaxation='inverse')
    assert initial[-1].g_s_a == pytest.approx(G_S0, rel=1e-6)
    result = retune_loop(lambda inj: synthetic_trace(e_c_m, e_us, inj, gain), conventional,
                         initial, design, scenario.nominal_model, TS, relaxation='inverse',
                         glitch_tolerance=0.10, max_rounds=10, **options)
    print(_describe(gain, result))
    return result


@pytest.mark.parametrize('gain', [0.7, 0.85])
def test_loop_converges_where_superposition_is_off_by_a_gain(setting, gain):
    """The real loop answers a step with gain < 1 times the model's e_us (a heavier stage, a
    slower current loop): the one-shot step leaves (1 - gain) of the inverse response, each
    round adds the model's increment at the same tau_s (g <- G + (1 - gain) g, a contraction),
    and the loop stops at its target, 2 nm = twice the 1 nm noise floor the tuning aims at."""
    result = _loop(setting, gain, noise_floor_m=1e-9)
    first, best = result.one_shot, result.best
    assert first.inverse_m > 20e-9
    assert 1 <= result.rounds_used <= 6 and 'converged' in result.stop_reason
    assert best.inverse_m <= 2e-9 and best.glitch_ratio <= 1.1
    assert all(s.how == 'added' for r in result.rounds[1:] for s in r.steps.values())
    # The step approaches the one that cancels the inverse response on the real loop.
    assert best.steps[-1].injection.g_s_a == pytest.approx(G_S0 / gain, rel=0.01)
    assert best.steps[-1].injection.tau_s == pytest.approx(K_S0 * TS)
    assert all(r.kept for r in result.rounds)
    # Without a target it goes on while each round still improves by 5 %, then stops.
    unbounded = _loop(setting, gain)
    assert unbounded.rounds_used > result.rounds_used


def test_loop_keeps_a_one_shot_step_that_already_meets_the_objective(setting):
    """gain > 1: the one-shot step overshoots, which leaves no inverse response and no larger
    glitch here; a re-tuned total (smaller) brings an inverse response back and is not kept."""
    result = _loop(setting, 1.4)
    assert result.one_shot.inverse_m == 0.0 and result.rounds_used == 0
    assert result.best is result.one_shot
    assert len(result.rounds) == 2 and not result.rounds[1].kept
    assert 'no longer improved' in result.stop_reason


def test_loop_rejects_bad_options(setting):
    scenario, design, e_us = setting
    trace = synthetic_trace(planted_e_c(e_us), e_us, StepInjectionSet(), 1.0)
    with pytest.raises(RetuneError):
        retune_loop(lambda inj: trace, trace, {}, design, scenario.nominal_model, TS)
    initial = tune_trace(trace.time_since_reversal_s, trace.error_m, trace.reversal_direction, design,
                         scenario.nominal_model, TS, t=trace.t_s)
    with pytest.raises(RetuneError):
        retune_loop(lambda inj: trace, trace, initial, design, scenario.nominal_model, TS,
                    min_improvement=1.5)
