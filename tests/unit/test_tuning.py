"""Tuning of (tau_s, g_s): Fig. 8 / eqs. (4), (10)-(12), the relaxations of Section V-B, whole
traces, and the result on the real closed loop."""


import numpy as np
import pytest
from planted import G_S0, GLITCH_M, K_Q, K_S0, K_Z, planted_e_c, planted_e_p

from qg_controller.step_injection import StepInjectionSet
from qg_stack.closed_loop import simulate
from qg_tuner.step_response import unit_step_error
from qg_tuner.tuning import (
    RELAXATIONS,
    TuningError,
    predict_error,
    reversal_features,
    split_reversals,
    tune_direction,
    tune_trace,
)

TS = 1e-3
N = 300                  # samples per synthetic window


@pytest.fixture(scope='module')
def e_us(design, model):
    return {m: unit_step_error(design, model, TS, N, m) for m in ('continuous', 'sampled')}


def infeasible_e_c(e_us_model):
    """The planted e_c plus a slow positive tail: (10) then asks a g_s that breaks (11)."""
    k = np.arange(N, dtype=float)
    late = np.maximum(k - K_Z, 0.0)
    tail = np.where(k > K_Z, 50e-9 * (1.0 - np.exp(-late / 5.0)) * np.exp(-late / 60.0), 0.0)
    return planted_e_c(e_us_model) + tail


def fig8_reference(e_m, e_us_model, cut=None, bound=None, floor=0.0, form='window', rounding=0.0):
    """Fig. 8 written plainly with loops (for comparison): (k_s, g_s) or None. cut: last
    sample (10) uses; bound: of (11), default e_q; floor: samples below it are ignored by (10)
    (and end the lobe); form: 'window' (every tau >= tau_i) or 'lobe' (tau_i up to where the
    lobe returns below the floor); rounding: each term taken at e_m - rounding."""
    n = len(e_m)
    k_q = int(np.argmin(e_m))
    e_q = -e_m[k_q]
    k_i = k_q + 1 + int(np.flatnonzero(e_m[k_q + 1:] >= 0.0)[0])
    bound = e_q if bound is None else bound
    last = n - 1 if cut is None else cut
    if form == 'lobe':
        peak = k_i + int(np.argmax(e_m[k_i:]))
        end = next((k for k in range(peak, n) if (e_m[k] < floor if floor > 0 else e_m[k] < 0)), n)
        last = min(last, end - 1)
    peak = np.max(np.abs(e_us_model[:n]))
    for k_s in range(k_q, k_i + 1):
        shifted = np.concatenate([np.zeros(k_s), e_us_model[:n - k_s]])
        terms = [(e_m[k] - rounding) / -shifted[k] for k in range(k_i, last + 1)
                 if -shifted[k] > 1e-9 * peak and (floor == 0 or e_m[k] >= floor)]
        if not terms:
            continue
        g = max(max(terms), 0.0)
        if np.min(e_m + g * shifted) >= -bound * (1.0 + 1e-9):
            return k_s, g
    return None


def tau_grid(n=N):
    return np.arange(n) * TS


def mirrored_features(e_m):
    """(glitch e_q, inverse-response peak) of a mirrored window: -min, and max after tau_i."""
    k_q = int(np.argmin(e_m))
    k_i = k_q + 1 + int(np.flatnonzero(e_m[k_q + 1:] >= 0.0)[0])
    return -float(e_m.min()), float(e_m[k_i:].max())


# -- features and eq. (4) --------------------------------------------------------------------

def test_reversal_features_of_the_planted_window(e_us):
    e_m = planted_e_c(e_us['continuous'])
    features = reversal_features(tau_grid(), e_m)
    assert features.tau_q_s == pytest.approx(K_Q * TS)
    assert features.e_q_m == pytest.approx(GLITCH_M, rel=1e-12)
    assert K_S0 * TS < features.tau_i_s < K_Z * TS
    k_i = int(round(features.tau_i_s / TS))
    assert e_m[k_i] >= 0.0 and np.all(e_m[K_Q:k_i] < 0.0)


def test_reversal_features_errors():
    with pytest.raises(TuningError, match='no quadrant glitch'):
        reversal_features(tau_grid(5), np.array([0.0, 1.0, 2.0, 1.0, 0.0]))
    with pytest.raises(TuningError, match='no zero-cross'):
        reversal_features(tau_grid(4), np.array([0.0, -1.0, -2.0, -1.0]))
    with pytest.raises(TuningError, match='one length'):
        reversal_features(tau_grid(3), np.zeros(4))


def test_predict_error_is_eq4_on_the_grid(e_us):
    e_us_c = e_us['continuous']
    e_c = np.linspace(-1.0, 1.0, N) * 1e-7
    e_p = predict_error(e_c, e_us_c, 7, 0.3)
    np.testing.assert_array_equal(e_p[:7], e_c[:7])
    np.testing.assert_allclose(e_p[7:], e_c[7:] + 0.3 * e_us_c[:N - 7], rtol=0, atol=1e-22)
    np.testing.assert_array_equal(predict_error(e_c, e_us_c, N + 5, 0.3), e_c)
    with pytest.raises(TuningError):
        predict_error(e_c, e_us_c[:10], 0, 1.0)
    with pytest.raises(TuningError):
        predict_error(e_c, e_us_c, -1, 1.0)


# -- planted recovery -------------------------------------------------------------------------

@pytest.mark.parametrize('step_model', ['continuous', 'sampled'])
@pytest.mark.parametrize('direction', [-1, 1])
def test_planted_step_is_recovered(design, model, e_us, step_model, direction):
    e_m = planted_e_c(e_us[step_model])
    e_c = -direction * e_m                       # original sign: flipped at d = +1
    result = tune_direction(tau_grid(), e_c, direction, design, model, TS, step_model,
                            relaxation='none')
    assert result.direction == direction
    assert round(result.tau_s / TS) == K_S0 and result.tau_s == pytest.approx(K_S0 * TS, abs=1e-12)
    assert result.g_s_a == pytest.approx(G_S0, rel=1e-6)
    assert not result.relaxed and result.relaxation == 'none'
    assert step_model in result.method and result.n_reversals == 1
    assert result.tau_q_s == pytest.approx(K_Q * TS) and result.e_q_m == pytest.approx(GLITCH_M)
    np.testing.assert_array_equal(result.e_c_m, e_c)
    np.testing.assert_allclose(result.e_p_m, -direction * planted_e_p(N), rtol=0, atol=1e-15)
    assert result.e_p_min_m >= -result.e_q_m * (1 + 1e-9) and result.e_p_max_m <= 1e-15
    np.testing.assert_array_equal(result.tau_grid_s, tau_grid())
    assert result.step_injection().g_s_a == result.g_s_a
    assert f'{direction:+d}' in result.describe()


def test_no_earlier_timing_keeps_the_glitch(e_us):
    """The planted timing is the first one of Fig. 8 and equals the loop reference."""
    e_m = planted_e_c(e_us['continuous'])
    k_s, g = fig8_reference(e_m, e_us['continuous'])
    assert k_s == K_S0 and g == pytest.approx(G_S0, rel=1e-6)


# -- relaxations ------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def infeasible(e_us):
    e_m = infeasible_e_c(e_us['continuous'])
    assert fig8_reference(e_m, e_us['continuous']) is None      # (10)-(12) has no solution
    return e_m


def test_relaxation_none_raises(design, model, infeasible):
    with pytest.raises(TuningError, match='choose a relaxation') as info:
        tune_direction(tau_grid(), infeasible, -1, design, model, TS, relaxation='none')
    assert '\n' not in str(info.value)


def test_relaxation_cutoff_finds_the_largest_cut(design, model, e_us, infeasible):
    result = tune_direction(tau_grid(), infeasible, -1, design, model, TS, relaxation='cutoff')
    assert result.relaxed and result.relaxation.startswith('cutoff ')
    cut = int(round(float(result.relaxation.split()[1]) / TS))
    reference = fig8_reference(infeasible, e_us['continuous'], cut=cut)
    assert reference is not None
    assert round(result.tau_s / TS) == reference[0]
    assert result.g_s_a == pytest.approx(reference[1], rel=1e-12)
    assert fig8_reference(infeasible, e_us['continuous'], cut=cut + 1) is None
    # (11) over the whole window; (5) up to the cut.
    e_p = result.e_p_m                  # direction -1: the original sign is the mirrored one
    assert e_p.min() >= -result.e_q_m * (1 + 1e-9)
    k_i = int(round(result.tau_i_s / TS))
    assert e_p[k_i:cut + 1].max() <= 1e-9 * result.e_q_m


def test_relaxation_inverse_minimises_the_inverse_response(design, model, e_us, infeasible):
    result = tune_direction(tau_grid(), infeasible, -1, design, model, TS, relaxation='inverse')
    assert result.relaxed and result.relaxation.startswith('inverse ')
    assert result.e_p_min_m >= -result.e_q_m * (1 + 1e-9)
    assert 0.0 < result.e_p_max_m < mirrored_features(infeasible)[1]
    # No (tau_s, g_s) of (12) that keeps (11) does better (coarse brute force).
    e_us_c = e_us['continuous']
    k_i = int(round(result.tau_i_s / TS))
    best = np.inf
    for k_s in range(K_Q, k_i + 1):
        for g in np.linspace(0.0, 1.0, 2001):
            e_p = predict_error(infeasible, e_us_c, k_s, g)
            if e_p.min() >= -result.e_q_m:
                best = min(best, e_p[k_i:].max())
    assert result.e_p_max_m <= best + 1e-12


def test_relaxation_glitch_trades_glitch_for_inverse_response(design, model, infeasible):
    inverse = tune_direction(tau_grid(), infeasible, -1, design, model, TS, relaxation='inverse')
    result = tune_direction(tau_grid(), infeasible, -1, design, model, TS, relaxation='glitch',
                            glitch_tolerance=0.1)
    assert result.relaxed and result.relaxation.startswith('glitch ')
    assert 'tolerance 10 %' in result.relaxation
    assert result.e_p_min_m >= -1.1 * result.e_q_m * (1 + 1e-9)
    assert result.e_p_max_m <= inverse.e_p_max_m + 1e-15


def test_a_feasible_window_is_never_relaxed(design, model, e_us):
    e_m = planted_e_c(e_us['continuous'])
    for relaxation in RELAXATIONS:
        result = tune_direction(tau_grid(), e_m, -1, design, model, TS, relaxation=relaxation)
        assert not result.relaxed and round(result.tau_s / TS) == K_S0


@pytest.mark.parametrize('kwargs, match', [
    ({'relaxation': 'some'}, 'relaxation'),
    ({'step_model': 'exact'}, 'step_model'),
    ({'direction': 0}, 'direction'),
    ({'glitch_tolerance': -0.1}, 'glitch_tolerance'),
    ({'noise_floor_m': float('nan')}, 'noise_floor_m'),
    ({'tau': tau_grid() * 2.0}, 'grid'),
])
def test_bad_options_raise(design, model, e_us, kwargs, match):
    args = {'tau': tau_grid(), 'direction': -1}
    args.update(kwargs)
    tau, direction = args.pop('tau'), args.pop('direction')
    with pytest.raises(TuningError, match=match):
        tune_direction(tau, planted_e_c(e_us['continuous']), direction, design, model, TS, **args)


# -- whole traces -----------------------------------------------------------------------------

def synthetic_trace(e_us_model, n_pairs=3, last_samples=N):
    """start window (d=+1 at t=0), then reversals -1, +1, -1, ... each with the planted e_c."""
    e_m = planted_e_c(e_us_model)
    taus, errors, directions = [tau_grid()], [np.full(N, 3e-9)], [np.ones(N, dtype=np.int8)]
    for index in range(2 * n_pairs):
        d = -1 if index % 2 == 0 else 1
        length = last_samples if index == 2 * n_pairs - 1 else N
        taus.append(tau_grid(length))
        errors.append(-d * e_m[:length])
        directions.append(np.full(length, d, dtype=np.int8))
    tau, e, direction = map(np.concatenate, (taus, errors, directions))
    return tau, e, direction, np.arange(tau.size) * TS


def test_tune_trace_skips_the_start_and_averages_each_direction(design, model, e_us):
    tau, e, direction, t = synthetic_trace(e_us['continuous'])
    results = tune_trace(tau, e, direction, design, model, TS, t=t, relaxation='none')
    assert set(results) == {-1, 1}
    for d, result in results.items():
        assert result.n_reversals == 3
        assert round(result.tau_s / TS) == K_S0 and result.g_s_a == pytest.approx(G_S0, rel=1e-6)
        assert result.direction == d


def test_split_reversals_drops_incomplete_windows(e_us):
    tau, e, direction, t = synthetic_trace(e_us['continuous'], last_samples=N // 2)
    windows = split_reversals(tau, direction, TS, t=t)
    assert windows.n_samples == N and windows.n_start_of_motion == 1
    assert windows.n_incomplete == 1                           # the open last window, cut short
    assert list(windows.directions) == [-1, 1, -1, 1, -1]
    np.testing.assert_array_equal(windows.starts, N * np.arange(1, 6))
    # A missing sample inside a window, and a recording that starts after a reversal.
    gap = np.delete(np.arange(tau.size), N + 50)
    windows = split_reversals(tau[gap], direction[gap], TS)
    assert windows.n_incomplete == 2 and windows.starts.size == 4
    windows = split_reversals(tau[N + 5:], direction[N + 5:], TS)
    assert windows.n_start_of_motion == 0 and windows.n_incomplete == 2
    # Explicit start flags, and a fixed window length.
    flags = np.zeros(tau.size, dtype=bool)
    flags[:N] = True
    assert split_reversals(tau, direction, TS, is_start=flags).n_start_of_motion == 1
    windows = split_reversals(tau, direction, TS, window_s=0.1)
    assert windows.n_samples == 100 and windows.starts.size == 6


def test_a_trace_that_starts_at_a_reversal_is_not_the_start_of_motion(e_us):
    tau, e, direction, t = synthetic_trace(e_us['continuous'])
    windows = split_reversals(tau[N:], direction[N:], TS, t=t[N:])
    assert windows.n_start_of_motion == 0 and windows.starts[0] == 0


def test_tune_trace_without_a_complete_window_raises(design, model):
    with pytest.raises(TuningError, match='no complete reversal window'):
        tune_trace(tau_grid(), np.zeros(N), np.ones(N), design, model, TS, t=tau_grid())


# -- the real closed loop ---------------------------------------------------------------------

@pytest.fixture(scope='module')
def conventional(scenario):
    return simulate(scenario, 'conventional')


def _window(trace, direction, start_s):
    k0 = int(round(start_s / TS))
    return -direction * trace.error_m[k0:k0 + 500]


@pytest.mark.parametrize('form', ['lobe', 'window'])
def test_vectorised_procedure_matches_the_loop_reference(design, model, conventional, form):
    e_us_s = unit_step_error(design, model, TS, 500, 'sampled')
    for direction, start in ((1, 1.0), (-1, 1.5)):
        e_m = _window(conventional, direction, start)
        e_c = -direction * e_m
        for floor, rounding in ((1e-9, 0.0), (1e-9, 0.5e-9), (0.0, 0.0)):
            try:
                strict = tune_direction(tau_grid(500), e_c, direction, design, model, TS, 'sampled',
                                        relaxation='none', noise_floor_m=floor, eq10=form,
                                        rounding_m=rounding)
            except TuningError:
                strict = None
            reference = fig8_reference(e_m, e_us_s, floor=floor, form=form, rounding=rounding)
            if reference is None:
                assert strict is None
                # Then the cut-off relaxation finds the largest cut with a solution.
                cutoff = tune_direction(tau_grid(500), e_c, direction, design, model, TS,
                                        'sampled', noise_floor_m=floor, eq10=form,
                                        rounding_m=rounding)
                cut = int(round(float(cutoff.relaxation.split()[1]) / TS))
                k_s, g = fig8_reference(e_m, e_us_s, cut=cut, floor=floor, form=form,
                                        rounding=rounding)
                assert round(cutoff.tau_s / TS) == k_s and cutoff.g_s_a == pytest.approx(g, rel=1e-12)
                assert fig8_reference(e_m, e_us_s, cut=cut + 1, floor=floor, form=form,
                                      rounding=rounding) is None
                continue
            k_s, g = reference
            assert round(strict.tau_s / TS) == k_s and strict.g_s_a == pytest.approx(g, rel=1e-12)
    # The literal window form without a floor on a quantized trace: (10) is decided by the
    # counts far in the tail and has no solution (the reason for the lobe form).
    e_m = _window(conventional, -1, 1.5)
    assert fig8_reference(e_m, e_us_s, form='window') is None


def test_samples_below_the_floor_are_ignored_not_shifted(design, model, e_us):
    """The lobe's tail below the floor does not enter (10), and the samples above it are used as
    they are: a planted lobe whose tail is cut by the floor still gives the planted g_s."""
    e_m = planted_e_c(e_us['continuous'])
    floor = 2e-9
    result = tune_direction(tau_grid(), e_m, -1, design, model, TS, relaxation='none',
                            noise_floor_m=floor)
    assert result.g_s_a == pytest.approx(G_S0, rel=1e-9) and round(result.tau_s / TS) == K_S0
    lobe_end = int(round(result.lobe_end_s / TS))
    assert e_m[lobe_end] < floor <= e_m[lobe_end - 1]
    # the old shifted form would have asked e_p <= -floor: a smaller g_s
    shifted = fig8_reference(e_m - floor, e_us['continuous'], form='lobe')
    assert shifted[1] < (1.0 - 1e-3) * G_S0


@pytest.mark.parametrize('step_model', ['continuous', 'sampled'])
@pytest.mark.parametrize('noise_floor', ['encoder', 'none'])
def test_tuned_step_suppresses_the_inverse_response(scenario, design, model, conventional,
                                                    step_model, noise_floor):
    """Tune from the conventional run, inject each direction's step alone, and compare the
    reversals at 1.0 s (d = +1) and 1.5 s (d = -1) with the conventional run."""
    floor = scenario.plant.encoder_resolution_m if noise_floor == 'encoder' else 0.0
    results = tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                         conventional.reversal_direction,
                         design, model, TS, t=conventional.t_s, step_model=step_model,
                         noise_floor_m=floor)
    assert set(results) == {-1, 1}
    assert results[-1].n_reversals == 2 and results[1].n_reversals == 1
    for direction, start in ((1, 1.0), (-1, 1.5)):
        result = results[direction]
        if noise_floor == 'encoder':
            assert not result.relaxed                  # the paper's case: no relaxation needed
        assert result.tau_q_s <= result.tau_s <= result.tau_i_s and result.g_s_a > 0.0
        injection = result.step_injection()
        injections = (StepInjectionSet(to_positive=injection) if direction > 0
                      else StepInjectionSet(to_negative=injection))
        proposed = simulate(scenario, 'proposed', step_injections=injections)
        glitch_c, inverse_c = mirrored_features(_window(conventional, direction, start))
        glitch_p, inverse_p = mirrored_features(_window(proposed, direction, start))
        print(f'{step_model}, floor {floor * 1e9:g} nm, d={direction:+d} at {start} s: '
              f'tau_s={result.tau_s * 1e3:.0f} ms g_s={result.g_s_a:.4f} A '
              f'({result.relaxation}); glitch {glitch_c * 1e9:.1f} -> {glitch_p * 1e9:.1f} nm, '
              f'inverse {inverse_c * 1e9:.1f} -> {inverse_p * 1e9:.2f} nm')
        assert inverse_p <= 0.1 * inverse_c
        assert glitch_p <= 1.02 * glitch_c


def test_sampled_model_predicts_the_closed_loop(scenario, design, model, conventional):
    """Superposition (4) with the sampled e_us holds on the real loop to a few encoder counts."""
    results = tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                         conventional.reversal_direction,
                         design, model, TS, t=conventional.t_s, step_model='sampled',
                         noise_floor_m=scenario.plant.encoder_resolution_m)
    result = results[1]
    proposed = simulate(scenario, 'proposed',
                        step_injections=StepInjectionSet(to_positive=result.step_injection()))
    actual = proposed.error_m[1000:1500]
    assert np.max(np.abs(actual - result.e_p_m)) < 5e-9


def test_both_directions_injected_keep_the_glitch(scenario, design, model, conventional):
    results = tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                         conventional.reversal_direction,
                         design, model, TS, t=conventional.t_s, step_model='sampled',
                         noise_floor_m=scenario.plant.encoder_resolution_m)
    injections = StepInjectionSet(results[1].step_injection(), results[-1].step_injection())
    proposed = simulate(scenario, 'proposed', step_injections=injections)
    literal = simulate(scenario, 'proposed', step_injections=injections, step_waveform='step')
    for direction, start in ((1, 1.0), (-1, 1.5)):
        glitch_c, inverse_c = mirrored_features(_window(conventional, direction, start))
        glitch_p, inverse_p = mirrored_features(_window(proposed, direction, start))
        assert glitch_p <= 1.02 * glitch_c
        assert inverse_p <= 0.1 * inverse_c
        # Fig. 7 literally (the step released at the next reversal) adds a step at tau = 0:
        # that is why the square waveform is the default.
        glitch_l, _ = mirrored_features(_window(literal, direction, start))
        assert glitch_l > 1.1 * glitch_c


def test_a_60_s_trace_tunes_every_complete_reversal(scenario, design, model):
    """60 cycles: 119 reversals after the start, each direction tuned once (the cost of this is
    measured by scripts/bench.py, not asserted here)."""
    long_scenario = scenario.with_reference(cycles=60)
    trace = simulate(long_scenario, 'conventional')
    assert trace.t_s.size == 60000
    for step_model in ('continuous', 'sampled'):
        results = tune_trace(trace.time_since_reversal_s, trace.error_m, trace.reversal_direction,
                             design, model, TS,
                             t=trace.t_s, step_model=step_model,
                             noise_floor_m=scenario.plant.encoder_resolution_m)
        assert results[-1].n_reversals + results[1].n_reversals == 119
        assert not results[-1].relaxed and not results[1].relaxed
