"""Learning an error that lasts the whole half-period: the feedforward's own, and the lobe (no rclpy).

``qg_tuner.learning.LearningOptions.feedforward_basis`` (the default; False keeps the lobe alone)
chooses it.

Where the error after a reversal lasts to the end of the learning window
(``qg_tuner.learning.sized_learn_window`` reaches ``learn_window_s``), it is not the friction
lobe alone: a plant whose inertia or viscosity differs from the feedforward's model has an
error all along the motion, e_J ~ (J - J_n) a and e_D ~ (D - D_n) v through the loop's
sensitivity (the sweep's J/J_n and D/D_n rows; their frictionless plant shows it: 0.226 um at
J/J_n 1.2). A waveform that starts at the reversal and stops after 0.3 s cannot cancel it:
the error at the reversal was made before it (measured: the peak left at 3 ms after the
reversal), and what it leaves after 0.3 s is seen in the next window.

A friction level unlike the table's (T_c drifts +-20 % with temperature, lubrication and
wear) acts along the whole motion too: the table's current steps by 2 T_c / K_T at each
reversal and the integrator must move as far; a waveform that stops after 0.3 s only reshapes
that error (the integral of the error the integrator needs is the same), it cannot remove it.

So the correction here is, over the whole half-period of N samples between two reversals,

    w_d[n] = theta_a psi_a[n] + theta_v psi_v[n] + theta_f psi_f[n] + l_d[n]
                                                             (n < N; l_d[n] = 0, n >= L)

with psi_a, psi_v the reference's acceleration and velocity after the reversal and psi_f
the friction table's current, in the mirrored frame (scaled to a peak of 1), the three
coefficients [A] the feedforward's inertia, viscosity and friction-level corrections (ILC
with basis functions: van de Wijdeven and Bosgra 2010, Bolder and Oomen 2015), and l_d the
free lobe of L = ``learn_window_s`` samples per direction. Each update is regularized per
parameter against its own column's curvature (``parameter_update``). The
lifted model of one half-period is periodic: the waveform of the reversal before, applied
with the other direction's sign, acts on this window through the tail of the loop's pulse
response (``period_response``: P[k, j] = p[k - j], Q[k, j] = p[k + N - j]). Rounds as in
``qg_tuner.learning``: the first on the nominal loop, each later one on the response
identified from the rounds (Broyden's secant on the parameters), from the best round so far;
the update weighs the first ``glitch_window_s`` after each reversal ``glitch_weight`` times
(where the glitch is: with the feedforward's error gone, the friction's dip is left).

Only the windows that follow another reversal's window are learned and measured (the first
reversal after the start of motion has no correction before it: it is the transient of the
first repeat, as in any repetitive process). Units: s, A, m.
"""

from __future__ import annotations

from typing import Dict, List, Optional, Set, Tuple

import numpy as np

from qg_controller.learned_correction import LearnedCorrection
from qg_recording.axis_recording import AxisRecording

from .errors import LearningError
from .evaluation import reversal_metrics
from .tuning import split_reversals

__all__ = ['reversal_spacing', 'period_response', 'steady_means', 'feedforward_basis',
           'parameter_update', 'half_period_model', 'half_period_update', 'learn_basis_and_lobe']


def reversal_spacing(recording: AxisRecording, sample_period_s: float) -> Optional[int]:
    """Samples between consecutive reversals when they are all equal, else None."""
    windows = split_reversals(recording.time_since_reversal_s, recording.reversal_direction,
                              sample_period_s, t=recording.t_s)
    gaps = np.diff(np.asarray(windows.starts))
    if gaps.size == 0 or gaps.max() != gaps.min():
        return None
    return int(gaps[0])


def period_response(pulse: np.ndarray, n: int) -> np.ndarray:
    """The lifted response [m/A] of one half-period of n samples, both directions stacked
    (rows: e_m of the window of d = -1, then +1; columns: w_-1[0..n), then w_+1[0..n)) from
    the loop's pulse response ``pulse`` (at least 2n samples): the window's own waveform
    through P, the reversal before's through -Q (its current has the other sign here). Exact
    where the pulse response has died out within a half-period (the reversals before that
    one are then past it; the loop here settles within about 0.1 s of a 0.5 s half-period)."""
    from .learning import lifted_response
    own = lifted_response(np.asarray(pulse, dtype=float)[:n], n)
    before = -pulse[np.arange(n)[:, None] + n - np.arange(n)[None, :]]
    return np.block([[own, before], [before, own]])


def _steady_starts(recording: AxisRecording, sample_period_s: float,
                   n: int) -> List[Tuple[int, int]]:
    """(start, direction) of the complete windows of n samples that follow another one."""
    windows = split_reversals(recording.time_since_reversal_s, recording.reversal_direction,
                              sample_period_s, t=recording.t_s, window_s=n * sample_period_s)
    starts: Set[int] = {int(s) for s in windows.starts}
    return [(int(s), int(d)) for s, d in zip(windows.starts, windows.directions)
            if int(s) - n in starts]


def steady_means(recording: AxisRecording, values: np.ndarray, sample_period_s: float,
                 n: int) -> Dict[int, np.ndarray]:
    """{d: the mean of -d values over the windows of d that follow another window}."""
    values = np.asarray(values, dtype=float)
    out = {}
    for d in (-1, 1):
        mine = [s for s, dd in _steady_starts(recording, sample_period_s, n) if dd == d]
        if mine:
            out[d] = -d * np.mean([values[s:s + n] for s in mine], axis=0)
    return out


def stacked(per_direction: Dict[int, np.ndarray]) -> np.ndarray:
    """Both directions' windows in the order of ``period_response``: d = -1, then +1."""
    return np.concatenate([per_direction[-1], per_direction[1]])


def steady_errors(recording: AxisRecording, sample_period_s: float,
                  n: int) -> Dict[int, np.ndarray]:
    """``steady_means`` of the error [m]; LearningError where a direction has no window that
    follows another."""
    windows = steady_means(recording, recording.error_m, sample_period_s, n)
    if set(windows) != {-1, 1}:
        raise LearningError('learning over the half-period needs reversals of both directions '
                            'after the first')
    return windows


def feedforward_basis(recording: AxisRecording, sample_period_s: float, n: int) -> np.ndarray:
    """(2n, k): the feedforward's model terms after the reversal, mirrored, both directions
    stacked, each scaled to a peak of 1: the reference's acceleration (inertia) and velocity
    (viscosity), and the friction table's current (the Coulomb level) where the recording
    has it (``current_friction_compensation_a``) and it is not zero."""
    velocity = np.gradient(np.asarray(recording.reference_m, dtype=float), sample_period_s)
    signals = [np.gradient(velocity, sample_period_s), velocity]
    if recording.current_friction_compensation_a is not None:
        signals.append(np.asarray(recording.current_friction_compensation_a, dtype=float))
    columns = []
    for signal in signals:
        means = steady_means(recording, signal, sample_period_s, n)
        column = stacked(means)
        peak = float(np.max(np.abs(column)))
        if peak > 0.0:
            columns.append(column / peak)
    return np.array(columns).T


def parameter_update(response: np.ndarray, error_m: np.ndarray, weights: np.ndarray,
                     regularization: float, gain: float = 1.0) -> np.ndarray:
    """The change of the parameters [A] that minimises ||W (e + R dp)||^2 + dp^T Rho dp, with
    W = diag(weights) and Rho = regularization diag(||W R_i||^2): each parameter regularized
    against its own column's curvature (Marquardt's scaling). A single rho over sigma_max^2
    would be set by the basis functions, whose half-period columns are far larger than one
    sample of the lobe's, and would freeze the lobe and the weaker basis functions."""
    weighted = weights[:, None] * response
    normal = weighted.T @ weighted
    return -gain * np.linalg.solve(normal + regularization * np.diag(np.diag(normal)),
                                   weighted.T @ (weights * error_m))


def half_period_model(recording: AxisRecording, design, nominal_model, sample_period_s: float,
                      options, n: int, n_lobe: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the basis (2n, k + 2 n_lobe) [A per parameter]: the feedforward's terms of
    ``recording`` and the lobe's samples; the nominal loop's lifted response of the parameters
    (2n, k + 2 n_lobe) [m]; the update's weight of each of the 2n errors: the metrics' window
    1, the tail ``options.tail_weight``, the first ``glitch_window_s`` ``glitch_weight`` times)."""
    from .learning import error_response_matrix, error_weights
    ts = sample_period_s
    pulse = error_response_matrix(design, nominal_model, ts, 1, 2 * n, options.step_model)[:, 0]
    lobe = np.zeros((2 * n, 2 * n_lobe))
    lobe[:n_lobe, :n_lobe] = np.eye(n_lobe)
    lobe[n:n + n_lobe, n_lobe:] = np.eye(n_lobe)
    basis = np.hstack([feedforward_basis(recording, ts, n), lobe])
    # The glitch's part of the window counts more: removing the feedforward's error there
    # exposes the friction's dip, which the lobe must then take too.
    weights = error_weights(n, ts, options)
    weights[:int(round(options.glitch_window_s / ts))] *= options.glitch_weight
    return basis, period_response(pulse, n) @ basis, np.concatenate([weights, weights])


def half_period_update(correction: Optional[LearnedCorrection], recording: AxisRecording,
                       design, nominal_model, sample_period_s: float, current_limit_a: float,
                       options) -> LearnedCorrection:
    """One round over the half-period from a recorded run (``qg_tuner.learn_cli
    --half-period``): ``correction`` (None: none) moved by ``parameter_update`` on the nominal
    loop's response, from the mean mirrored error of the windows that follow another; currents
    clipped to +-current_limit_a [A]. LearningError (one line) where the reversals are not
    evenly spaced, the reference is not recorded or a direction has no such window."""
    from .learning import _samples, padded_waveforms
    ts = sample_period_s
    if recording.reference_m is None:
        raise LearningError('learning over the half-period needs the reference recorded')
    n = reversal_spacing(recording, ts)
    if n is None:
        raise LearningError('learning over the half-period needs evenly spaced reversals')
    n_lobe = min(_samples(options.learn_window_s, ts), n)
    basis, nominal, weights = half_period_model(recording, design, nominal_model, ts, options,
                                                n, n_lobe)
    step = parameter_update(nominal, stacked(steady_errors(recording, ts, n)), weights,
                            options.regularization, options.gain)
    old = padded_waveforms(correction, n)
    waveform = np.clip(stacked(old) + basis @ step, -current_limit_a, current_limit_a)
    return LearnedCorrection.from_arrays(ts, {-1: waveform[:n], 1: waveform[n:]})


def learn_basis_and_lobe(run, step_result, step_recording: AxisRecording, conventional,
                         design, nominal_model, sample_period_s: float, current_limit_a: float,
                         options, n: int, n_lobe: int, say, initial: Optional[LearnedCorrection],
                         initial_response: Optional[np.ndarray]):
    """``qg_tuner.learning.learn_correction``'s rounds with the correction of the module
    docstring over half-periods of n samples (the lobe n_lobe); ``conventional``: the
    conventional run's metrics. ``initial``: the correction round 0 ran with (re-learning);
    the basis and the lobe are added to it. ``initial_response``: a response identified
    before in this parametrisation (``LearningResult.response``)."""
    from .learning import (
        LearningResult,
        LearningRound,
        _glitch_ok,
        _rms,
        error_weights,
        padded_waveforms,
        secant_response,
    )
    ts = sample_period_s
    basis, nominal, stacked_weights = half_period_model(step_recording, design, nominal_model,
                                                        ts, options, n, n_lobe)
    if initial_response is not None:
        if initial_response.shape != nominal.shape:
            raise LearningError(f'the response identified before has the shape '
                                f'{initial_response.shape}, this learning {nominal.shape}')
        nominal = initial_response
    old = padded_waveforms(initial, n)
    start = stacked(old)
    weights = error_weights(n, ts, options)
    steady = {round(float(step_recording.t_s[s] - step_recording.time_since_reversal_s[s]), 6)
              for s, _ in _steady_starts(step_recording, ts, n)}
    conventional = [m for m in conventional if round(m.t_s, 6) in steady]
    errors: Dict[int, np.ndarray] = {}

    def measured(index, correction, result, recording, response) -> LearningRound:
        metrics = tuple(m for m in reversal_metrics(recording, ts) if round(m.t_s, 6) in steady)
        windows = steady_errors(recording, ts, n)
        errors[index] = stacked(windows)
        round_ = LearningRound(index, correction, metrics, _rms(windows, weights),
                               _glitch_ok(metrics, conventional, options.glitch_tolerance,
                                          options.glitch_slack_m), result, response)
        say(f'round {index} ({response}): RMS {round_.rms_m * 1e6:.4f} um over {n} samples, '
            + ', '.join(f'{m.t_s:.3f} s glitch {m.glitch_m * 1e6:.4f} um inverse '
                        f'{m.inverse_peak_m * 1e6:.4f} um' for m in metrics)
            + ('' if round_.glitch_ok else ', glitch above the bound'))
        return round_

    out = LearningResult([measured(0, initial, step_result, step_recording, 'none')],
                         window_s=n * ts, observe_window_s=n * ts, response=nominal)
    parameters = {0: np.zeros(basis.shape[1])}
    pairs: List[Tuple[np.ndarray, np.ndarray]] = []
    for index in range(1, options.rounds + 1):
        base = min(out.rounds, key=lambda r: (not r.glitch_ok, r.rms_m))
        response, regularization = nominal, options.regularization
        used = ('identified before' if initial_response is not None else 'nominal') + \
            ', feedforward basis and lobe'
        if pairs:
            response = secant_response(nominal, pairs)
            regularization = options.identified_regularization
            used = f'identified (secant) from {len(pairs)} pair(s), feedforward basis and lobe'
        step = parameter_update(response, errors[base.index], stacked_weights, regularization,
                                options.gain)
        parameters[index] = parameters[base.index] + step
        waveform = np.clip(start + basis @ parameters[index], -current_limit_a, current_limit_a)
        correction = LearnedCorrection.from_arrays(ts, {-1: waveform[:n], 1: waveform[n:]})
        result, recording = run(correction)
        out.rounds.append(measured(index, correction, result, recording, used))
        pairs.append((step, errors[index] - errors[base.index]))
    out.stop_reason = f'{options.rounds} rounds (feedforward basis and lobe, half-period)'
    if pairs:
        out.response = secant_response(nominal, pairs)
    return out
