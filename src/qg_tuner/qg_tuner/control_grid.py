"""A recording placed on the control grid (no rclpy): the encoder position and the commanded
current of an identification run, one sample per control period, by the steps where the
recording has them, else by its times; the sample period checked against the model's."""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from qg_recording.axis_recording import AxisRecording, join_by_step

from .errors import IdentificationError

__all__ = ['PERIOD_TOLERANCE', 'recording_from_samples', 'on_control_grid']

# The sample period of the data must be the model's within this fraction.
PERIOD_TOLERANCE = 0.01
# More samples than this between the first and the last step is not one recording.
_MAX_GRID_SAMPLES = 100_000_000


def _check_finite(name: str, values: np.ndarray, source: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        raise IdentificationError(f'{source}: {int(bad.sum())} {name} value(s) are NaN or infinite '
                                  f'(first at sample {int(np.argmax(bad))})')


def recording_from_samples(encoder_steps: Sequence[int], encoder_position_m: Sequence[float],
                           command_steps: Sequence[int], command_current_a: Sequence[float],
                           sample_period_s: float, *, t0_s: float = 0.0,
                           source: str = 'the recording') -> AxisRecording:
    """The encoder samples and the current commands joined by their step (a command answers
    the encoder sample of its step; ``qg_recording.axis_recording.join_by_step``): one sample per step
    either has, position_m or current_total_a NaN where the other lacks it; a repeated step
    keeps its last value. t_s = (k - k_first) Ts from ``t0_s``, the time of the first step."""
    enc_k = np.asarray(encoder_steps, dtype=np.int64)
    cmd_k = np.asarray(command_steps, dtype=np.int64)
    enc_x = np.asarray(encoder_position_m, dtype=float)
    cmd_i = np.asarray(command_current_a, dtype=float)
    if enc_k.size == 0 or cmd_k.size == 0:
        raise IdentificationError(f'{source}: no {"encoder" if enc_k.size == 0 else "current"} '
                                  'samples')
    _check_finite('encoder position', enc_x, source)
    _check_finite('current', cmd_i, source)
    steps, (position, current) = join_by_step((enc_k, enc_x), (cmd_k, cmd_i))
    return AxisRecording(t_s=(steps - steps[0]) * float(sample_period_s), step=steps,
                         position_m=position, current_total_a=current, time_origin_s=float(t0_s),
                         time_source='step x sample period', source=source)


def _check_period(period_s: float, sample_period_s: float, source: str) -> None:
    """A recording of another axis or rate is refused."""
    if abs(period_s - sample_period_s) > PERIOD_TOLERANCE * sample_period_s:
        raise IdentificationError(f'{source}: the samples are {period_s:.6g} s apart, the '
                                  f'scenario\'s sample period is {sample_period_s:g} s')


def _period_of_steps(steps: np.ndarray, times: np.ndarray) -> Optional[float]:
    """The time per step [s] (median), or None when the times do not advance (a single
    sample, or stamps not filled in: the steps alone place the samples then)."""
    order = np.argsort(steps, kind='stable')
    dk = np.diff(steps[order]).astype(float)
    dt = np.diff(times[order])
    ok = (dk > 0) & np.isfinite(dt)
    if not ok.any() or not np.any(dt[ok] != 0.0):
        return None
    return float(np.median(dt[ok] / dk[ok]))


def _grid_steps(recording: AxisRecording, sample_period_s: float, source: str) -> np.ndarray:
    """Each sample's index k on the control grid (k = 0 at the first): its step when the
    recording has steps (the times then only check the period), else its time / Ts."""
    t = np.asarray(recording.t_s, dtype=float)
    if recording.step is not None:
        k = recording.step - recording.step.min()
        period = _period_of_steps(k, t)
        if period is not None:
            _check_period(period, sample_period_s, source)
        return k
    _check_finite('time', t, source)
    if np.any(np.diff(t) <= 0.0):
        raise IdentificationError(f'{source}: the time column does not increase')
    # The spacing itself: steps rounded from the times would follow any rate.
    if t.size > 1:
        _check_period(float(np.median(np.diff(t))), sample_period_s, source)
    k_float = (t - t[0]) / sample_period_s
    k = np.round(k_float).astype(np.int64)
    if np.max(np.abs(k_float - k)) > 0.25:
        raise IdentificationError(f'{source}: the samples are not on a grid of the sample period '
                                  f'{sample_period_s:g} s (irregular sampling)')
    return k


def on_control_grid(recording: AxisRecording, sample_period_s: float, source: str
                     ) -> Tuple[float, np.ndarray, np.ndarray]:
    """(t0 [s], position [m], current [A]) on the control grid t_k = t0 + k Ts, k = 0 .. n-1:
    position[k] the encoder at t_k, current[k] the current held over [t_k, t_k + Ts); NaN
    where the recording has no sample."""
    lacking = [name for name in ('position_m', 'current_total_a')
               if getattr(recording, name) is None]
    if lacking:
        raise IdentificationError(f'{source}: no {" and no ".join(lacking)} (the identification '
                                  'needs the encoder position and the commanded current)')
    if len(recording) == 0:
        raise IdentificationError(f'{source}: no samples')
    k = _grid_steps(recording, sample_period_s, source)
    n = int(k.max()) + 1
    if n > _MAX_GRID_SAMPLES:
        raise IdentificationError(f'{source}: steps span {n} samples: not one recording')
    position = np.full(n, np.nan)
    current = np.full(n, np.nan)
    position[k] = recording.position_m
    current[k] = recording.current_total_a
    t0_s = recording.time_origin_s + float(recording.t_s[int(np.argmin(k))])
    return t0_s, position, current
