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

``learn_correction`` runs the rounds from a run with the paper's step (round 0) and keeps the
round with the smallest error whose glitch at every reversal is at most ``glitch_tolerance``
above the conventional one; the runs it needs are its rounds. Units: s, A, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign
from qg_controller.learned_correction import LearnedCorrection
from qg_recording.axis_recording import AxisRecording

from .errors import LearningError
from .evaluation import ReversalMetrics, reversal_metrics
from .step_response import STEP_MODELS, unit_step_error
from .tuning import split_reversals

__all__ = ['LearningError', 'LearningOptions', 'LearningRound', 'LearningResult',
           'error_response_matrix', 'mirrored_windows', 'learning_update', 'learn_correction',
           'needs_learning']


@dataclass(frozen=True)
class LearningOptions:
    """regularization: rho over sigma_max(P)^2 (module docstring); gain: of each update (0, 1];
    learn_window_s [s]: the waveform's length after the reversal; observe_window_s [s] >= it:
    the error the update minimises (longer, so that the end of the waveform is seen);
    rounds: learning runs at most; glitch_tolerance: a round is kept only when its glitch at
    every reversal is at most this fraction above the conventional one; needed_above: learn
    only where the paper's step leaves more than this fraction of the conventional inverse
    response at some reversal; step_model: e_us of P ('sampled' or 'continuous')."""

    regularization: float = 0.05
    gain: float = 1.0
    learn_window_s: float = 0.15
    observe_window_s: float = 0.3
    rounds: int = 3
    glitch_tolerance: float = 0.05
    needed_above: float = 0.2
    step_model: str = 'sampled'

    def check(self) -> None:
        """LearningError naming the first option out of range."""
        def bad(name: str, value: object, what: str) -> LearningError:
            return LearningError(f'learning option {name} must be {what}, got {value!r}')
        for name in ('regularization', 'learn_window_s', 'observe_window_s', 'glitch_tolerance',
                     'needed_above', 'gain'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise bad(name, value, 'a finite number')
        if self.regularization <= 0.0:
            raise bad('regularization', self.regularization, '> 0')
        if not 0.0 < self.gain <= 1.0:
            raise bad('gain', self.gain, 'in (0, 1]')
        if self.learn_window_s <= 0.0:
            raise bad('learn_window_s', self.learn_window_s, '> 0 s')
        if self.observe_window_s < self.learn_window_s:
            raise bad('observe_window_s', self.observe_window_s, '>= learn_window_s')
        if self.glitch_tolerance < 0.0 or self.needed_above < 0.0:
            raise bad('glitch_tolerance / needed_above',
                      (self.glitch_tolerance, self.needed_above), '>= 0')
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
            raise bad('rounds', self.rounds, 'an integer >= 1')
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
    lags = np.arange(n_observe)[:, None] - np.arange(n_learn)[None, :]
    return np.where(lags >= 0, pulse[np.clip(lags, 0, None)], 0.0)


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


def learning_update(correction: Optional[LearnedCorrection], recording: AxisRecording,
                    response: np.ndarray, sample_period_s: float, current_limit_a: float,
                    options: LearningOptions = LearningOptions()) -> LearnedCorrection:
    """One round (module docstring): the waveform of ``correction`` (None: zero) moved by the
    norm-optimal update from the windows of ``recording`` (the run with ``correction``);
    ``response`` is ``error_response_matrix``; currents clipped to +-current_limit_a [A]."""
    n_observe, n_learn = response.shape
    rho = options.regularization * float(np.linalg.norm(response, 2)) ** 2
    normal = response.T @ response + rho * np.eye(n_learn)
    windows = mirrored_windows(recording, sample_period_s, n_observe)
    waveforms = {}
    for d in (-1, 1):
        old = np.zeros(n_learn)
        if correction is not None:
            w = correction.waveform(d)[:n_learn]
            old[:w.size] = w
        if d in windows:
            step = -options.gain * np.linalg.solve(normal, response.T @ windows[d])
            waveforms[d] = np.clip(old + step, -current_limit_a, current_limit_a)
        elif correction is not None and old.any():
            waveforms[d] = old
    return LearnedCorrection.from_arrays(sample_period_s, waveforms)


@dataclass(frozen=True)
class LearningRound:
    """One run: its index (0: the paper's step alone), the correction it ran with (None in
    round 0), its metrics per reversal, its error RMS over the observed windows [m], whether
    its glitch passed, and the runner's result (a bag, a recording)."""

    index: int
    correction: Optional[LearnedCorrection]
    metrics: Tuple[ReversalMetrics, ...]
    rms_m: float
    glitch_ok: bool
    result: object = None

    def as_json(self) -> dict:
        return {'round': self.index, 'rms_um': self.rms_m * 1e6, 'glitch_ok': self.glitch_ok,
                'peak_current_a': 0.0 if self.correction is None else self.correction.peak_a(),
                'reversals': [m.as_json() for m in self.metrics]}


@dataclass
class LearningResult:
    """The rounds run, the one kept (``best``) and why the learning stopped."""

    rounds: List[LearningRound] = field(default_factory=list)
    stop_reason: str = ''

    @property
    def best(self) -> LearningRound:
        kept = [r for r in self.rounds if r.glitch_ok] or self.rounds
        return min(kept, key=lambda r: r.rms_m)

    @property
    def runs(self) -> int:
        """Runs of the graph the learning cost beyond the paper's case (round 0 is that one)."""
        return len(self.rounds) - 1


def _rms(recording: AxisRecording, sample_period_s: float, n_samples: int) -> float:
    windows = mirrored_windows(recording, sample_period_s, n_samples)
    return float(np.sqrt(np.mean(np.concatenate(list(windows.values())) ** 2)))


def _glitch_ok(metrics: Sequence[ReversalMetrics], conventional: Sequence[ReversalMetrics],
               tolerance: float) -> bool:
    limit = {round(m.t_s, 6): m.glitch_m * (1.0 + tolerance) for m in conventional}
    return all(m.glitch_m <= limit.get(round(m.t_s, 6), math.inf) for m in metrics)


def needs_learning(step_metrics: Sequence[ReversalMetrics],
                   conventional: Sequence[ReversalMetrics], needed_above: float,
                   floor_m: float = 0.0) -> Optional[str]:
    """None when the paper's step leaves more than ``needed_above`` of the conventional
    inverse response at some reversal whose conventional inverse response is above
    ``floor_m`` [m] (two encoder counts, say: below it there is none to remove), else why no
    learning is needed (one line)."""
    conv = {round(m.t_s, 6): m.inverse_peak_m for m in conventional}
    left = [m.inverse_peak_m / conv[round(m.t_s, 6)] for m in step_metrics
            if conv.get(round(m.t_s, 6), 0.0) > floor_m]
    if not left:
        return (f'the conventional compensation leaves no inverse response above '
                f'{floor_m * 1e9:.3g} nm to remove')
    if max(left) > needed_above:
        return None
    return (f'the paper\'s step already leaves at most {max(left):.1%} of the conventional '
            f'inverse response (learning starts above {needed_above:.0%})')


Runner = Callable[[LearnedCorrection], Tuple[object, AxisRecording]]


def learn_correction(run: Runner, step_result: object, step_recording: AxisRecording,
                     conventional_recording: AxisRecording, design: PidDesign,
                     nominal_model: NominalModel, sample_period_s: float,
                     current_limit_a: float, options: LearningOptions = LearningOptions(),
                     floor_m: float = 0.0,
                     say: Callable[[str], object] = lambda line: None) -> LearningResult:
    """Learning rounds from the run with the paper's step (``step_result``, its recording):
    ``run(correction)`` runs the motion again with the step and ``correction`` and returns
    (its result, its recording). ``conventional_recording``: the conventional case's run (the
    glitch bound, and whether learning is needed: ``needs_learning`` with ``floor_m`` [m],
    LearningError with its reason where it is not). Stops after ``options.rounds`` runs, or
    earlier when a round made the error larger than the best so far by more than 10 % (the
    model no longer predicts the plant)."""
    options.check()
    conventional = reversal_metrics(conventional_recording, sample_period_s)
    reason = needs_learning(reversal_metrics(step_recording, sample_period_s), conventional,
                            options.needed_above, floor_m)
    if reason is not None:
        raise LearningError(reason)
    n_learn = _samples(options.learn_window_s, sample_period_s)
    n_observe = _samples(options.observe_window_s, sample_period_s)
    response = error_response_matrix(design, nominal_model, sample_period_s, n_learn, n_observe,
                                     options.step_model)

    def measured(index: int, correction: Optional[LearnedCorrection], result: object,
                 recording: AxisRecording) -> LearningRound:
        metrics = tuple(reversal_metrics(recording, sample_period_s))
        round_ = LearningRound(index, correction, metrics,
                               _rms(recording, sample_period_s, n_observe),
                               _glitch_ok(metrics, conventional, options.glitch_tolerance),
                               result)
        say(f'round {index}: RMS {round_.rms_m * 1e6:.4f} um over {n_observe} samples, '
            + ', '.join(f'{m.t_s:.3f} s glitch {m.glitch_m * 1e6:.4f} um inverse '
                        f'{m.inverse_peak_m * 1e6:.4f} um' for m in metrics)
            + ('' if round_.glitch_ok else ', glitch above the bound'))
        return round_

    out = LearningResult([measured(0, None, step_result, step_recording)])
    recording = step_recording
    for index in range(1, options.rounds + 1):
        correction = learning_update(out.rounds[-1].correction, recording, response,
                                     sample_period_s, current_limit_a, options)
        result, recording = run(correction)
        out.rounds.append(measured(index, correction, result, recording))
        if out.rounds[-1].rms_m > 1.1 * min(r.rms_m for r in out.rounds[:-1]):
            out.stop_reason = f'round {index} made the error larger: stopped'
            break
    else:
        out.stop_reason = f'{options.rounds} rounds'
    return out
