"""A correction current learned over repeats of the motion: norm-optimal iterative learning (no rclpy).

Where the paper's single step cannot cancel the inverse response (a plant unlike its model, an
identified friction table), the error after each reversal still repeats from one run to the
next. Iterative learning control (the paper's refs. [8], [9]; Amann, Owens and Rogers'
norm-optimal ILC) learns a current waveform w_d[n] per reversal direction d
(qg_controller.learned_correction) from it, run after run.

In the mirrored frame of the tuner (e_m = -d e: the glitch negative, the inverse response
positive) a waveform change dw changes the error of the window by P dw, where P is the lifted
response of the nominal loop to one sample of current (``error_response_matrix``: P[k, j] =
e_us[k - j] - e_us[k - j - 1], e_us of eq. (9) or of the sampled loop, 0 before the sample
that carries the current). Each round takes the mean mirrored error e of the last run's windows
of a direction and moves the waveform by the minimiser of ||e + P dw||^2 + rho ||dw||^2:

    dw = -gain (P^T P + rho I)^-1 P^T e,      rho = regularization x sigma_max(P)^2

The regularization keeps the update off what the nominal model gets wrong (the fast dynamics of
a two-inertia stage and of the current loop, where sigma(P) is small); with the plant equal to
its model and rho -> 0 a single round removes every part of e that P can reach (tested).

The nominal P is only where the learning starts: ``learn_correction`` runs the rounds from a
run with the paper's step (round 0; the conventional run where the step has no tuning), the
first update on the nominal P, every later one on P identified from the rounds themselves
(``secant_response``: each round's change of the waveform against the change of the error it
made), the waveform as long as round 0's error lasts (``sized_learn_window``), each update
from the best round so far (a round worse than it is never built on), and keeps the round of
the smallest inverse response whose glitch at every reversal is at most ``glitch_tolerance``
and ``glitch_slack_m`` above the conventional one; the runs it needs are its rounds. It runs
where the step leaves more than ``needed_above`` of the conventional inverse response and more
than the noise floor, or enlarges the glitch (``needs_learning``). Units: s, A, m.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Protocol, Sequence, Tuple

import numpy as np
from threadpoolctl import threadpool_limits

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign
from qg_controller.learned_correction import LearnedCorrection
from qg_recording.axis_recording import AxisRecording

from .errors import LearningError
from .evaluation import DEFAULT_WINDOW_S, ReversalMetrics, reversal_metrics
from .step_response import STEP_MODELS, unit_step_error
from .tuning import split_reversals

__all__ = ['LearningError', 'LearningOptions', 'LearningRound', 'LearningResult',
           'error_response_matrix', 'mirrored_windows', 'learning_update', 'learn_correction',
           'needs_learning', 'lifted_response', 'secant_response', 'sized_learn_window',
           'error_weights', 'IDENTIFICATIONS', 'StageModel', 'padded_waveforms']


IDENTIFICATIONS = ('secant', 'none')


@dataclass(frozen=True)
class LearningOptions:
    """regularization: rho over sigma_max(P)^2 (module docstring); gain: of each update (0, 1];
    learn_window_s [s]: the waveform's length after the reversal; observe_window_s [s] >= it:
    the error the update minimises (longer, so that the end of the waveform is seen);
    rounds: learning runs at most; glitch_tolerance: a round is kept only when its glitch at
    every reversal is at most this fraction (and glitch_slack_m [m]) above the conventional
    one; needed_above: learn only where the paper's step leaves more than this fraction of
    the conventional inverse response at some reversal (and more than the noise floor);
    step_model: e_us of P ('sampled' or 'continuous'); size_window: the waveform only as long
    as round 0's error lasts (``sized_learn_window``, window_margin_s [s] after it, at most
    learn_window_s); identify 'secant': the rounds after the first on the lifted response
    identified from the rounds recorded (``secant_response``), with identified_regularization
    in place of regularization ('none': the nominal one throughout); tail_weight: the weight
    of the error after the metrics' window (``error_weights``); feedforward_basis: where round
    0's error lasts to the end of learn_window_s, or round 0 ran with a correction learned
    before (re-learning on a changed plant), the correction over the whole half-period: the
    feedforward's inertia, viscosity and friction level as basis functions and the lobe
    (``qg_tuner.basis_learning``, its update weighing the first glitch_window_s [s] after
    the reversal glitch_weight times; reversals evenly spaced, the reference recorded; on by
    default: measured on the sweep it brings J/J_n 1.2 and 1.5 and D/D_n 0.5 within their
    bounds; False: the lobe alone); model_regularization: rho over sigma_max^2 of the rounds
    on a stage model's response (``learn_correction``'s ``stage_model``; measured on the sweep's
    f_ar 150 Hz with the true stage's response: 1e-3 clips at the current limit and leaves
    3.6 um after three rounds, 1e-2 0.23 um, 1e-1 4.4 um)."""

    regularization: float = 0.05
    gain: float = 1.0
    learn_window_s: float = 0.3
    observe_window_s: float = 0.4
    rounds: int = 3
    glitch_tolerance: float = 0.0
    glitch_slack_m: float = 1e-9
    needed_above: float = 0.1
    step_model: str = 'sampled'
    size_window: bool = True
    window_margin_s: float = 0.03
    identify: str = 'secant'
    tail_weight: float = 0.3
    identified_regularization: float = 1e-3
    feedforward_basis: bool = True
    glitch_window_s: float = 0.04
    glitch_weight: float = 2.0
    model_regularization: float = 1e-2

    def check(self) -> None:
        """LearningError naming the first option out of range."""
        def bad(name: str, value: object, what: str) -> LearningError:
            return LearningError(f'learning option {name} must be {what}, got {value!r}')
        for name in ('regularization', 'learn_window_s', 'observe_window_s', 'glitch_tolerance',
                     'needed_above', 'gain', 'glitch_slack_m', 'window_margin_s',
                     'identified_regularization', 'tail_weight', 'glitch_window_s',
                     'glitch_weight', 'model_regularization'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise bad(name, value, 'a finite number')
        for name in ('regularization', 'identified_regularization', 'window_margin_s',
                     'model_regularization'):
            if getattr(self, name) <= 0.0:
                raise bad(name, getattr(self, name), '> 0')
        if not 0.0 < self.gain <= 1.0:
            raise bad('gain', self.gain, 'in (0, 1]')
        if self.learn_window_s <= 0.0:
            raise bad('learn_window_s', self.learn_window_s, '> 0 s')
        if self.observe_window_s < self.learn_window_s:
            raise bad('observe_window_s', self.observe_window_s, '>= learn_window_s')
        for name in ('glitch_tolerance', 'needed_above', 'glitch_slack_m', 'tail_weight',
                     'glitch_window_s'):
            if getattr(self, name) < 0.0:
                raise bad(name, getattr(self, name), '>= 0')
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
            raise bad('rounds', self.rounds, 'an integer >= 1')
        if self.identify not in IDENTIFICATIONS:
            raise bad('identify', self.identify, f'one of {", ".join(IDENTIFICATIONS)}')
        if self.glitch_weight <= 0.0:
            raise bad('glitch_weight', self.glitch_weight, '> 0')
        if not isinstance(self.feedforward_basis, bool):
            raise bad('feedforward_basis', self.feedforward_basis, 'true or false')
        if self.step_model not in STEP_MODELS:
            raise bad('step_model', self.step_model, f'one of {", ".join(STEP_MODELS)}')


def _samples(window_s: float, sample_period_s: float) -> int:
    return max(int(round(window_s / sample_period_s)), 1)


def error_response_matrix(design: PidDesign, nominal_model: NominalModel,
                          sample_period_s: float, n_learn: int, n_observe: int,
                          step_model: str = 'sampled') -> np.ndarray:
    """P [m/A], shape (n_observe, n_learn): the mirrored error at sample k after the reversal
    from 1 A of the waveform at sample j alone (held over [j Ts, (j+1) Ts]), in the nominal
    loop: e_us[k - j] - e_us[k - j - 1] for k >= j, else 0 (e_us[0] = 0: a sample's current
    moves the stage from the next sample on)."""
    if n_learn < 1 or n_observe < n_learn:
        raise LearningError(f'need 1 <= n_learn <= n_observe, got {n_learn}, {n_observe}')
    e_us = unit_step_error(design, nominal_model, sample_period_s, n_observe, model=step_model)
    pulse = np.diff(np.concatenate(([0.0], e_us)))        # pulse[i] = e_us[i] - e_us[i - 1]
    return lifted_response(pulse, n_learn)


def mirrored_windows(recording: AxisRecording, sample_period_s: float,
                     n_samples: int) -> Dict[int, np.ndarray]:
    """{direction: mean of e_m = -d e [m] over the complete reversal windows of that direction,
    n_samples from each reversal on} (the start of motion left out)."""
    recording.require('error_m', 'time_since_reversal_s', 'reversal_direction',
                      purpose='learning a correction')
    windows = split_reversals(recording.time_since_reversal_s, recording.reversal_direction,
                              sample_period_s, t=recording.t_s,
                              window_s=n_samples * sample_period_s)
    e = np.asarray(recording.error_m, dtype=float)
    out = {}
    for d in (-1, 1):
        starts = windows.starts[windows.directions == d]
        if starts.size:
            out[d] = -d * e[starts[:, None] + np.arange(n_samples)[None, :]].mean(axis=0)
    if not out:
        raise LearningError(f'no complete reversal window of {n_samples} samples to learn from')
    return out


def padded_waveforms(correction: Optional[LearnedCorrection], n: int) -> Dict[int, np.ndarray]:
    """{direction: the first n samples of its waveform [A], zero-padded (None: zeros)}."""
    out = {}
    for d in (-1, 1):
        w = np.zeros(n)
        if correction is not None:
            have = correction.waveform(d)[:n]
            w[:have.size] = have
        out[d] = w
    return out


def error_weights(n_observe: int, sample_period_s: float,
                  options: LearningOptions) -> np.ndarray:
    """The weight of each observed sample's error in the update and the RMS: 1 over the
    metrics' window (qg_tuner.evaluation.DEFAULT_WINDOW_S, where the glitch and the inverse
    response are measured), options.tail_weight after it (seen, so that the waveform's end
    does not make an error there, but not bought with the window's)."""
    weights = np.full(n_observe, options.tail_weight)
    weights[:_samples(DEFAULT_WINDOW_S, sample_period_s)] = 1.0
    return weights


def learning_update(correction: Optional[LearnedCorrection], recording: AxisRecording,
                    response: np.ndarray, sample_period_s: float, current_limit_a: float,
                    options: LearningOptions = LearningOptions(),
                    windows: Optional[Dict[int, np.ndarray]] = None) -> LearnedCorrection:
    """One round (module docstring): the waveform of ``correction`` (None: zero) moved by the
    norm-optimal update from the windows of ``recording`` (the run with ``correction``; or
    ``windows``, its ``mirrored_windows``, given); ``response`` is ``error_response_matrix``
    (or an identified one); currents clipped to +-current_limit_a [A]."""
    n_observe, n_learn = response.shape
    weighted = error_weights(n_observe, sample_period_s, options)[:, None] * response
    rho = options.regularization * float(np.linalg.norm(weighted, 2)) ** 2
    normal = weighted.T @ weighted + rho * np.eye(n_learn)
    if windows is None:
        windows = mirrored_windows(recording, sample_period_s, n_observe)
    waveforms = {}
    for d, old in padded_waveforms(correction, n_learn).items():
        if d in windows:
            step = -options.gain * np.linalg.solve(normal, weighted.T @ (
                error_weights(n_observe, sample_period_s, options) * windows[d]))
            waveforms[d] = np.clip(old + step, -current_limit_a, current_limit_a)
        elif correction is not None and old.any():
            waveforms[d] = old
    return LearnedCorrection.from_arrays(sample_period_s, waveforms)


@dataclass(frozen=True)
class LearningRound:
    """One run: its index (0: the paper's step alone), the correction it ran with (None in
    round 0), its metrics per reversal, its error RMS over the observed windows [m], whether
    its glitch passed, the runner's result (a bag, a recording) and the lifted response the
    update to it used ('none' in round 0, 'nominal', 'identified (secant) from N pair(s)')."""

    index: int
    correction: Optional[LearnedCorrection]
    metrics: Tuple[ReversalMetrics, ...]
    rms_m: float
    glitch_ok: bool
    result: object = None
    response: str = 'none'

    def as_json(self) -> dict:
        return {'round': self.index, 'rms_um': self.rms_m * 1e6, 'glitch_ok': self.glitch_ok,
                'response': self.response,
                'peak_current_a': 0.0 if self.correction is None else self.correction.peak_a(),
                'reversals': [m.as_json() for m in self.metrics]}


@dataclass
class LearningResult:
    """The rounds run, the one kept (``best``), why the learning stopped, the windows used
    [s] (the waveform's length, the error observed) and the lifted response identified from
    every round (the nominal one without identification), for re-learning later."""

    rounds: List[LearningRound] = field(default_factory=list)
    stop_reason: str = ''
    window_s: float = math.nan
    observe_window_s: float = math.nan
    response: Optional[np.ndarray] = None      # the lifted response identified from all rounds
    stage_model: Optional[dict] = None         # the stage model's as_json (None: none given)
    floor_m: float = 0.0                       # what the encoder cannot tell from nothing [m]

    @property
    def best(self) -> LearningRound:
        """The round of the smallest inverse response (its largest over the reversals, then
        the RMS) among those whose glitch passed; of the smallest RMS if none passed. Inverse
        responses below ``floor_m`` count as equal: below what the encoder can tell, which is
        smaller is its count and noise, and the RMS decides."""
        kept = [r for r in self.rounds if r.glitch_ok]
        if not kept:
            return min(self.rounds, key=lambda r: r.rms_m)
        return min(kept, key=lambda r: (max([m.inverse_peak_m for m in r.metrics]
                                            + [self.floor_m]), r.rms_m))

    @property
    def runs(self) -> int:
        """Runs of the graph the learning cost beyond the paper's case (round 0 is that one)."""
        return len(self.rounds) - 1

    def as_json(self) -> dict:
        """What the learning used and measured (um, s)."""
        return {'runs': self.runs, 'kept_round': self.best.index, 'stop_reason': self.stop_reason,
                'learn_window_s': self.window_s, 'observe_window_s': self.observe_window_s,
                'responses': [r.response for r in self.rounds[1:]],
                'stage_model': self.stage_model,
                'rounds': [r.as_json() for r in self.rounds]}


def _rms(windows: Dict[int, np.ndarray], weights: np.ndarray) -> float:
    """The weighted RMS of the windows [m] (``error_weights``)."""
    return float(np.sqrt(np.mean(np.concatenate([weights * e for e in windows.values()]) ** 2)))


def _glitch_ok(metrics: Sequence[ReversalMetrics], conventional: Sequence[ReversalMetrics],
               tolerance: float, slack_m: float = 0.0) -> bool:
    limit = {round(m.t_s, 6): m.glitch_m * (1.0 + tolerance) + slack_m for m in conventional}
    return all(m.glitch_m <= limit.get(round(m.t_s, 6), math.inf) for m in metrics)


def needs_learning(step_metrics: Sequence[ReversalMetrics],
                   conventional: Sequence[ReversalMetrics], needed_above: float,
                   floor_m: float = 0.0, glitch_tolerance: float = math.inf,
                   glitch_slack_m: float = 0.0) -> Optional[str]:
    """None when the paper's step (or, where it has none, the conventional compensation)
    leaves more than max(``needed_above`` of the conventional inverse response, ``floor_m``
    [m]) at some reversal whose conventional inverse response is above ``floor_m`` (the noise:
    two encoder counts, three sigma of its noise; below it there is none to remove), or makes
    the glitch larger than the conventional one by more than ``glitch_tolerance`` (a
    fraction) and ``glitch_slack_m`` [m] there; else why no learning is needed (one line)."""
    conv = {round(m.t_s, 6): m for m in conventional}
    pairs = [(m, conv[round(m.t_s, 6)]) for m in step_metrics
             if round(m.t_s, 6) in conv and conv[round(m.t_s, 6)].inverse_peak_m > floor_m]
    if not pairs:
        return (f'the conventional compensation leaves no inverse response above '
                f'{floor_m * 1e9:.3g} nm to remove')
    if any(m.inverse_peak_m > max(needed_above * c.inverse_peak_m, floor_m)
           or m.glitch_m > c.glitch_m * (1.0 + glitch_tolerance) + glitch_slack_m
           for m, c in pairs):
        return None
    pairs = [(m.inverse_peak_m, c.inverse_peak_m) for m, c in pairs]
    worst = max(left / before for left, before in pairs)
    return (f'the paper\'s step already leaves at most {worst:.1%} of the conventional '
            f'inverse response (learning starts above {needed_above:.0%} and '
            f'{floor_m * 1e9:.3g} nm)')


def sized_learn_window(e_mirrored_m: Sequence[np.ndarray], n_max: int, floor_m: float,
                       margin: int) -> int:
    """Samples of the waveform: up to ``margin`` after the last sample of any window where
    |e_m| exceeds max(10 % of its peak, ``floor_m`` [m]) (where the error is), at most
    ``n_max``, at least ``margin``."""
    last = 0
    for e in e_mirrored_m:
        a = np.abs(np.asarray(e, dtype=float))
        above = np.flatnonzero(a > max(0.1 * float(a.max(initial=0.0)), floor_m))
        if above.size:
            last = max(last, int(above[-1]))
    return int(min(max(last + margin, margin), n_max))


def lifted_response(pulse: np.ndarray, n_learn: int) -> np.ndarray:
    """P [m/A], shape (pulse.size, n_learn): P[k, j] = pulse[k - j] for k >= j, else 0."""
    lags = np.arange(pulse.size)[:, None] - np.arange(n_learn)[None, :]
    return np.where(lags >= 0, pulse[np.clip(lags, 0, None)], 0.0)


def secant_response(nominal: np.ndarray,
                    pairs: Sequence[Tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The lifted response identified from measured pairs (dw [A], de [m]): the change of a
    direction's waveform between two runs and the change of its mean mirrored error. From the
    nominal loop's ``nominal``, each pair in turn by Broyden's update, the least change of P
    (in the Frobenius norm) with P dw = de: P += (de - P dw) dw^T / (dw^T dw). Where the pairs
    say nothing (directions of dw never tried) P stays the nominal one; no time invariance is
    assumed (the pre-rolling friction makes the loop about a reversal time-varying)."""
    response = np.array(nominal, dtype=float)
    for dw, de in pairs:
        power = float(dw @ dw)
        if power > 0.0:
            response += np.outer(de - response @ dw, dw) / power
    return response


Runner = Callable[[LearnedCorrection], Tuple[object, AxisRecording]]


class StageModel(Protocol):
    """A model of the stage the rounds can use in place of the rigid loop's lifted response
    (e.g. ``qg_stack.stage_identification.IdentifiedStage``)."""

    @property
    def name(self) -> str:
        """What the rounds' ``response`` says they used."""

    def response(self, correction: Optional[LearnedCorrection], n_learn: int,
                 n_observe: int) -> Optional[np.ndarray]:
        """The lifted response (n_observe, n_learn) [m/A] about the run with ``correction``
        (None: without one); None where the model has none (the rigid one is kept)."""

    def as_json(self) -> dict:
        """What the model is, for the learning's JSON."""


def learn_correction(run: Runner, step_result: object, step_recording: AxisRecording,
                     conventional_recording: AxisRecording, design: PidDesign,
                     nominal_model: NominalModel, sample_period_s: float,
                     current_limit_a: float, options: LearningOptions = LearningOptions(),
                     floor_m: float = 0.0,
                     say: Callable[[str], object] = lambda line: None,
                     initial: Optional[LearnedCorrection] = None,
                     initial_response: Optional[np.ndarray] = None,
                     stage_model: Optional[StageModel] = None) -> LearningResult:
    """Learning rounds from the run with the paper's step (``step_result``, its recording; or
    the conventional run where there is no step): ``run(correction)`` runs the motion again
    with the step and ``correction`` and returns (its result, its recording).
    ``conventional_recording``: the conventional case's run (the glitch bound, and whether
    learning is needed: ``needs_learning`` with ``floor_m`` [m], LearningError with its reason
    where it is not). ``initial``: the correction round 0 already ran with (re-learning a
    correction learned before, on a plant that has changed since); None: none.
    ``initial_response``: a lifted response identified before (``LearningResult.response``,
    observing as many samples) for round 1 in place of the nominal one. ``stage_model``: where
    it has a response, every round of the lobe's path uses it, about the best round's
    correction, with ``options.model_regularization`` (and no secant).

    The waveform's length is sized to where round 0's error is (``sized_learn_window``, at
    most ``options.learn_window_s``). Round 1's update uses the nominal loop's lifted
    response; with ``options.identify`` 'secant' every later one the response identified
    from the rounds recorded so far (``secant_response``: each round's change of the
    waveform against the change of the error). The guard: each update starts from the best
    round so far (its waveform and its error), so that a round worse than it is never built
    on; the round kept is the best whose glitch passed (``LearningResult.best``: inverse
    responses below ``floor_m`` equal). ``options.rounds`` runs at most."""
    # On one BLAS thread: the order of a sum then does not depend on the process (a Dask
    # worker runs BLAS on one thread, an interpreter on every core), so a sweep on a cluster
    # learns the serial run's rounds bit for bit.
    with threadpool_limits(limits=1, user_api='blas'):
        result = _learn_correction(run, step_result, step_recording, conventional_recording,
                                   design, nominal_model, sample_period_s, current_limit_a,
                                   options, floor_m, say, initial, initial_response, stage_model)
    result.floor_m = floor_m
    return result


def _learn_correction(run, step_result, step_recording, conventional_recording, design,
                      nominal_model, sample_period_s, current_limit_a, options, floor_m, say,
                      initial, initial_response, stage_model) -> LearningResult:
    """learn_correction's rounds, on the threads the caller allows."""
    options.check()
    conventional = reversal_metrics(conventional_recording, sample_period_s)
    reason = needs_learning(reversal_metrics(step_recording, sample_period_s), conventional,
                            options.needed_above, floor_m, options.glitch_tolerance,
                            options.glitch_slack_m)
    if reason is not None:
        raise LearningError(reason)
    n_observe = _samples(options.observe_window_s, sample_period_s)
    n_max = _samples(options.learn_window_s, sample_period_s)
    first = mirrored_windows(step_recording, sample_period_s, n_observe)
    n_learn = (sized_learn_window(list(first.values()), n_max, floor_m,
                                  _samples(options.window_margin_s, sample_period_s))
               if options.size_window else n_max)
    n_initial = 0 if initial is None else max(initial.waveform(d).size for d in (-1, 1))
    n_learn = min(max(n_learn, n_initial), n_max)   # never shorter than the one it starts from
    if options.feedforward_basis and step_recording.reference_m is not None and (
            initial is not None or options.size_window and n_learn >= n_max):
        # The error lasts the window, or the plant changed since the correction was learned:
        # the feedforward's own error too, all along the motion (qg_tuner.basis_learning).
        from .basis_learning import learn_basis_and_lobe, reversal_spacing
        spacing = reversal_spacing(step_recording, sample_period_s)
        if spacing is not None and spacing >= n_observe:
            return learn_basis_and_lobe(run, step_result, step_recording, conventional, design,
                                        nominal_model, sample_period_s, current_limit_a,
                                        options, spacing, n_max, say, initial,
                                        initial_response)
    nominal = error_response_matrix(design, nominal_model, sample_period_s, n_learn, n_observe,
                                    options.step_model)

    def measured(index: int, correction: Optional[LearnedCorrection], result: object,
                 recording: AxisRecording, response: str) -> LearningRound:
        metrics = tuple(reversal_metrics(recording, sample_period_s))
        windows[index] = mirrored_windows(recording, sample_period_s, n_observe)
        round_ = LearningRound(index, correction, metrics, _rms(windows[index], weights),
                               _glitch_ok(metrics, conventional, options.glitch_tolerance,
                                          options.glitch_slack_m),
                               result, response)
        say(f'round {index} ({response}): RMS {round_.rms_m * 1e6:.4f} um over {n_observe} '
            'samples, ' + ', '.join(f'{m.t_s:.3f} s glitch {m.glitch_m * 1e6:.4f} um inverse '
                                    f'{m.inverse_peak_m * 1e6:.4f} um' for m in metrics)
            + ('' if round_.glitch_ok else ', glitch above the bound'))
        return round_

    windows: Dict[int, Dict[int, np.ndarray]] = {}
    weights = error_weights(n_observe, sample_period_s, options)
    out = LearningResult([measured(0, initial, step_result, step_recording, 'none')],
                         window_s=n_learn * sample_period_s,
                         observe_window_s=n_observe * sample_period_s, response=nominal)
    if initial_response is not None:
        if initial_response.shape[0] != n_observe:
            raise LearningError(f'the response identified before observes '
                                f'{initial_response.shape[0]} samples, these windows {n_observe}')
        # Its columns where it has them (the waveform may have grown), the nominal ones after.
        nominal = nominal.copy()
        k = min(initial_response.shape[1], n_learn)
        nominal[:, :k] = initial_response[:, :k]
    pairs: List[Tuple[np.ndarray, np.ndarray]] = []
    for index in range(1, options.rounds + 1):
        base = min(out.rounds, key=lambda r: (not r.glitch_ok, r.rms_m))
        response, regularization, used = nominal, options.regularization, 'nominal'
        if initial_response is not None:
            regularization, used = options.identified_regularization, 'identified before'
        modelled = None if stage_model is None else stage_model.response(base.correction,
                                                                         n_learn, n_observe)
        if modelled is not None:
            response, regularization, used = modelled, options.model_regularization, \
                stage_model.name
        elif options.identify == 'secant' and pairs:
            response = secant_response(nominal, pairs)
            regularization = options.identified_regularization
            used = f'identified (secant) from {len(pairs)} pair(s)'
        correction = learning_update(
            base.correction, step_recording, response,
            sample_period_s, current_limit_a,
            dataclasses.replace(options, regularization=regularization), windows[base.index])
        result, recording = run(correction)
        out.rounds.append(measured(index, correction, result, recording, used))
        old, new = padded_waveforms(base.correction, n_learn), padded_waveforms(correction, n_learn)
        for d in windows[index]:
            if d in windows[base.index]:
                pairs.append((new[d] - old[d], windows[index][d] - windows[base.index][d]))
    out.stop_reason = f'{options.rounds} rounds'
    out.stage_model = None if stage_model is None else stage_model.as_json()
    if options.identify == 'secant' and pairs:
        out.response = secant_response(nominal, pairs)
    return out
