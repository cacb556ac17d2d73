"""Re-tuning of the injected step from the measured error of the proposed run.

The tuning of Section IV (qg_tuner.tuning) predicts the proposed error by superposition,

    e_p(tau) = e_c(tau) + g_s e_us(tau - tau_s)                              (4)

with e_us of the nominal closed loop. On a plant that differs from the design model (inertia,
current lag, two-inertia stage, friction that depends on the path taken, Section V-B) the
measured e_p differs from that prediction, and one tuning can leave much of the inverse
response. A re-tuning round treats the measured e_p as the new e_c and tunes again:

* tuned on e_p, the procedure gives an increment (tau_s', dg). When tau_s' equals the step's
  tau_s, the two steps are one step at tau_s of size g_s + dg (the controller holds one step per
  direction, and two steps at the same time add exactly): ``'added'``;
* otherwise two steps at different times cannot be merged into one, so the total is re-tuned:
  the virtual conventional error e_c* = e_p_measured - g_s e_us(tau - tau_s) (the measured
  e_p with the model's share of the old step taken out again; it is the measured e_c
  corrected by what superposition got wrong) is tuned from scratch, giving the new single
  step (tau_s*, g_s*): ``'retuned total'``. At tau_s* = tau_s this is the same as adding, since
  (10) on e_c* at tau_s is g_s + (10) on e_p. The same is done when e_p gives no tuning (no
  zero-cross left after the glitch, e.g. the step overshot): e_c* can lower g_s again.

Each round is run (by a caller-supplied function, so this module needs no simulator and works
on the node graph too) and measured at the evaluated reversals; it is kept only when the
inverse response fell by at least ``min_improvement`` (relative) without the glitch growing
beyond (1 + glitch_tolerance) times the conventional one (or when it brings the glitch back
within that tolerance). The loop stops at the first round that is not kept, after max_rounds,
or once the inverse response is down to the target (two encoder counts by default);
``rounds_used`` is the number of kept re-tunings.

Which relaxation to re-tune with: where the one-shot step was limited by the procedure itself
(the 'cutoff' relaxation on an e_c whose glitch is small, so that (11) caps g_s), the measured
e_p is what (4) predicted, e_c* is e_c again and a round with the same relaxation reproduces
the same step. Re-tuning then needs a relaxation that uses the whole window ('inverse':
least inverse response subject to (11)); what it corrects round by round is what superposition
got wrong (scripts/sweep.py shows both).

Windows: with both directions injected, the square waveform (qg_controller.step_injection)
starts at half height at the first reversal after the start of motion, so by default the
first reversal window of a trace is not used to re-tune nor to evaluate (skip_first_reversal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign
from qg_controller.step_injection import StepInjection, StepInjectionSet
from qg_recording.axis_recording import AxisRecording

from .errors import RetuneError
from .evaluation import DEFAULT_WINDOW_S, ReversalMetrics, reversal_metrics
from .step_response import StepResponseError, unit_step_error
from .tuning import TuningError, TuningResult, predict_error, split_reversals, tune_direction

__all__ = ['RetuneError', 'RetuneStep', 'RetuneRound', 'RetuneResult', 'direction_windows',
           'retune_direction', 'evaluate_trace', 'retune_loop']

Runner = Callable[[StepInjectionSet], AxisRecording]

# Two timings are the same when they differ by less than this fraction of Ts.
_SAME_TIME_FRACTION = 1e-3


@dataclass(frozen=True)
class RetuneStep:
    """The step of one direction after a round: the injection and how it was obtained
    ('initial', 'added', 'retuned total', 'kept'), with the TuningResult behind it (None for
    'kept')."""

    injection: StepInjection
    how: str
    tuning: Optional[TuningResult] = None


@dataclass(frozen=True, eq=False)
class RetuneRound:
    """One run: its steps per direction, what was measured, and whether it was kept.

    index 0 is the one-shot tuning from e_c. inverse_m / glitch_m [m]: the largest inverse
    response and glitch over the evaluated reversals; glitch_ratio: the largest ratio of a
    reversal's glitch to the conventional one there; metrics: every evaluated reversal.
    """

    index: int
    steps: Dict[int, RetuneStep]
    inverse_m: float
    glitch_m: float
    glitch_ratio: float
    metrics: Tuple[ReversalMetrics, ...]
    kept: bool

    @property
    def injections(self) -> StepInjectionSet:
        return _injection_set({d: s.injection for d, s in self.steps.items()})


@dataclass(frozen=True, eq=False)
class RetuneResult:
    """All rounds run, the conventional reference, and the best kept round."""

    conventional: Tuple[ReversalMetrics, ...]
    conventional_inverse_m: float
    conventional_glitch_m: float
    rounds: Tuple[RetuneRound, ...]
    stop_reason: str
    best: RetuneRound = field(init=False)

    def __post_init__(self) -> None:
        kept = [r for r in self.rounds if r.kept]
        object.__setattr__(self, 'best', kept[-1] if kept else self.rounds[0])

    @property
    def one_shot(self) -> RetuneRound:
        return self.rounds[0]

    @property
    def rounds_used(self) -> int:
        """Kept re-tuning rounds after the one-shot tuning."""
        return sum(1 for r in self.rounds[1:] if r.kept)


def _injection_set(steps: Mapping[int, StepInjection]) -> StepInjectionSet:
    return StepInjectionSet(to_positive=steps.get(1), to_negative=steps.get(-1))


def direction_windows(trace: AxisRecording, sample_period_s: float, *, skip_first_reversal: bool = True,
                      window_s: Optional[float] = None) -> Dict[int, Tuple[np.ndarray, np.ndarray, int]]:
    """{direction: (tau grid [s], mean error [m] of its windows, number of windows)}.

    trace: per-sample 't', 'e' (e = r - x), 'tau', 'direction' as from closed_loop.simulate or
    /tracking_error. The complete reversal windows (tuning.split_reversals) are averaged per
    direction; skip_first_reversal leaves out the first one of the trace.
    """
    windows = split_reversals(trace.time_since_reversal_s, trace.reversal_direction,
                              sample_period_s, t=trace.t_s, window_s=window_s)
    starts, directions = windows.starts, windows.directions
    if skip_first_reversal and starts.size:
        starts, directions = starts[1:], directions[1:]
    n = windows.n_samples
    e = np.asarray(trace.error_m, dtype=float)
    out = {}
    for d in (-1, 1):
        rows = starts[directions == d]
        if rows.size:
            stacked = e[rows[:, None] + np.arange(n)[None, :]]
            out[d] = (np.arange(n) * sample_period_s, stacked.mean(axis=0), int(rows.size))
    if not out:
        raise RetuneError('no complete reversal window to re-tune from '
                          f'(skip_first_reversal={skip_first_reversal})')
    return out


def retune_direction(tau: np.ndarray, e_p: np.ndarray, direction: int, previous: StepInjection,
                     design: PidDesign, nominal_model: NominalModel, sample_period_s: float, *,
                     step_model: str = 'continuous', relaxation: str = 'cutoff',
                     glitch_tolerance: float = 0.05, noise_floor_m: float = 0.0,
                     n_reversals: int = 1) -> RetuneStep:
    """The new single step of one direction from the measured proposed error (module doc).

    tau [s] on the grid k Ts from the reversal; e_p [m] (original sign) measured with the step
    ``previous`` (tau_s [s], g_s [A] in the paper's frame) applied; the other options as
    tuning.tune_direction. Returns a RetuneStep 'added' or 'retuned total', or 'kept' (the
    previous step) when neither e_p nor the virtual e_c* gives a tuning.
    """
    options = dict(step_model=step_model, relaxation=relaxation,
                   glitch_tolerance=glitch_tolerance, noise_floor_m=noise_floor_m,
                   n_reversals=n_reversals)
    tau = np.asarray(tau, dtype=float).reshape(-1)
    e_p = np.asarray(e_p, dtype=float).reshape(-1)
    try:
        increment = tune_direction(tau, e_p, direction, design, nominal_model, sample_period_s,
                                   **options)
    except TuningError:
        increment = None
    if increment is not None and abs(increment.tau_s - previous.tau_s) \
            < _SAME_TIME_FRACTION * sample_period_s:
        total = StepInjection(previous.tau_s, previous.g_s_a + increment.g_s_a)
        return RetuneStep(total, 'added', increment)

    # Re-tune the total on e_c* = e_p - g_s e_us(tau - tau_s) (mirrored frame e_m = -d e).
    try:
        e_us = unit_step_error(design, nominal_model, sample_period_s, max(tau.size, 1),
                               step_model)
    except StepResponseError as exc:
        raise RetuneError(str(exc)) from None
    shift = int(round(previous.tau_s / sample_period_s))
    e_virtual_m = predict_error(-direction * e_p, e_us, shift, -previous.g_s_a)
    try:
        total = tune_direction(tau, -direction * e_virtual_m, direction, design, nominal_model,
                               sample_period_s, **options)
    except TuningError:
        return RetuneStep(previous, 'kept', None)
    return RetuneStep(total.step_injection(), 'retuned total', total)


def evaluate_trace(trace: AxisRecording, sample_period_s: float, *, skip_first_reversal: bool = True,
                   window_s: Optional[float] = DEFAULT_WINDOW_S) -> Tuple[ReversalMetrics, ...]:
    """The metrics (qg_tuner.evaluation) of the evaluated reversals of a trace."""
    metrics = reversal_metrics(trace, sample_period_s, window_s=window_s)
    if skip_first_reversal:
        metrics = metrics[1:]
    if not metrics:
        raise RetuneError('no reversal to evaluate in the trace')
    return tuple(metrics)


def _measure(metrics: Tuple[ReversalMetrics, ...],
             conventional: Tuple[ReversalMetrics, ...]) -> Tuple[float, float, float]:
    inverse = max(m.inverse_peak_m for m in metrics)
    glitch = max(m.glitch_m for m in metrics)
    by_time = {round(m.t_s, 6): m for m in conventional}
    ratios = []
    for m in metrics:
        c = by_time.get(round(m.t_s, 6))
        if c is not None and c.glitch_m > 0.0:
            ratios.append(m.glitch_m / c.glitch_m)
    return inverse, glitch, max(ratios) if ratios else math.nan


def retune_loop(run: Runner, conventional_trace: AxisRecording,
                initial: Mapping[int, TuningResult], design: PidDesign,
                nominal_model: NominalModel, sample_period_s: float, *, max_rounds: int = 6,
                min_improvement: float = 0.05, glitch_tolerance: float = 0.10,
                step_model: str = 'continuous', relaxation: str = 'cutoff',
                tuning_glitch_tolerance: float = 0.05, noise_floor_m: float = 0.0,
                skip_first_reversal: bool = True,
                window_s: Optional[float] = DEFAULT_WINDOW_S,
                target_inverse_m: Optional[float] = None) -> RetuneResult:
    """Run the one-shot tuning, then re-tune on the measured e_p until it stops improving.

    run(StepInjectionSet) -> trace of the proposed mode (keys 't', 'e', 'tau', 'direction').
    conventional_trace: the conventional run the initial tuning came from; initial:
    {direction: TuningResult} of that tuning (tuning.tune_trace). A round is kept when no
    reversal's glitch exceeds (1 + glitch_tolerance) times the conventional one and its largest
    inverse response over the evaluated reversals is below (1 - min_improvement) times the best
    so far (or, when the best so far broke the glitch tolerance, not above (1 +
    min_improvement) times it: getting back within the tolerance is an improvement); the loop
    ends at the first round not kept, after max_rounds re-tunings,
    when no direction's step changed, or once the inverse response is at or below
    target_inverse_m [m] (default: twice noise_floor_m, two encoder counts when the floor is
    the resolution: the tuning itself aims at the floor, so nothing is left to re-tune). Other options go to
    the tuning of each round (tuning_glitch_tolerance is its 'glitch' relaxation's tolerance).
    window_s: of the metrics.
    """
    if not initial:
        raise RetuneError('no initial tuning')
    if not (isinstance(max_rounds, int) and max_rounds >= 0):
        raise RetuneError(f'max_rounds must be an integer >= 0, got {max_rounds!r}')
    if not (math.isfinite(min_improvement) and 0.0 <= min_improvement < 1.0):
        raise RetuneError(f'min_improvement must be in [0, 1), got {min_improvement!r}')
    if not (math.isfinite(glitch_tolerance) and glitch_tolerance >= 0.0):
        raise RetuneError(f'glitch_tolerance must be finite and >= 0, got {glitch_tolerance!r}')
    metric_options = dict(skip_first_reversal=skip_first_reversal, window_s=window_s)
    conventional = evaluate_trace(conventional_trace, sample_period_s, **metric_options)
    conv_inverse, conv_glitch, _ = _measure(conventional, conventional)

    def glitch_ok(ratio: float) -> bool:
        return not ratio > 1.0 + glitch_tolerance

    def improves(inverse: float, ratio: float, best: Optional[RetuneRound]) -> bool:
        if best is None:
            return True
        if not glitch_ok(ratio):
            return False
        if not glitch_ok(best.glitch_ratio):
            # Back within the glitch tolerance, with no more inverse response than before.
            return inverse <= (1.0 + min_improvement) * best.inverse_m
        return inverse < (1.0 - min_improvement) * best.inverse_m

    def measure(index: int, steps: Dict[int, RetuneStep], best: Optional[RetuneRound]):
        trace = run(_injection_set({d: s.injection for d, s in steps.items()}))
        metrics = evaluate_trace(trace, sample_period_s, **metric_options)
        inverse, glitch, ratio = _measure(metrics, conventional)
        kept = improves(inverse, ratio, best)
        return trace, RetuneRound(index, steps, inverse, glitch, ratio, metrics, kept)

    steps = {d: RetuneStep(r.step_injection(), 'initial', r) for d, r in initial.items()}
    trace, first = measure(0, steps, None)
    rounds: List[RetuneRound] = [first]
    best = first
    best_trace = trace
    target = 2.0 * noise_floor_m if target_inverse_m is None else float(target_inverse_m)
    stop = f'max_rounds {max_rounds} reached'
    for index in range(1, max_rounds + 1):
        if target > 0.0 and best.inverse_m <= target and glitch_ok(best.glitch_ratio):
            stop = (f'round {index - 1}: converged (inverse response {best.inverse_m * 1e9:.3g} nm'
                    f' <= {target * 1e9:.3g} nm)')
            break
        windows = direction_windows(best_trace, sample_period_s,
                                    skip_first_reversal=skip_first_reversal)
        new_steps: Dict[int, RetuneStep] = {}
        for d, step in best.steps.items():
            if d not in windows:
                new_steps[d] = RetuneStep(step.injection, 'kept', None)
                continue
            tau, e_p, count = windows[d]
            new_steps[d] = retune_direction(
                tau, e_p, d, step.injection, design, nominal_model, sample_period_s,
                step_model=step_model, relaxation=relaxation,
                glitch_tolerance=tuning_glitch_tolerance, noise_floor_m=noise_floor_m,
                n_reversals=count)
        if all(s.injection == best.steps[d].injection for d, s in new_steps.items()):
            stop = f'round {index}: the re-tuning left every step unchanged'
            break
        trace, candidate = measure(index, new_steps, best)
        rounds.append(candidate)
        if not candidate.kept:
            why = ('the glitch grew beyond tolerance' if not glitch_ok(candidate.glitch_ratio)
                   else 'the inverse response no longer improved')
            stop = f'round {index}: {why}'
            break
        best, best_trace = candidate, trace
    return RetuneResult(conventional, conv_inverse, conv_glitch, tuple(rounds), stop)
