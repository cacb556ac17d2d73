"""The tuner's first steps on a recording (no rclpy): the controller's mode checked, the
samples put on a grid (period from the times, short gaps filled), the loop period checked, and
what the positions say about the encoder and the noise (floor, rounding interval)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from qg_common.notes import Notes
from qg_recording.axis_recording import AxisRecording, GridTrace, describe_period, is_close_period, on_grid

from .errors import TuningError
from .loop_model import LoopModel
from .tune_options import TuneOptions

__all__ = ['EncoderNoise', 'mode_filter', 'sample_grid', 'check_loop_period', 'encoder_noise']

_QUANTIZED_FRACTION = 0.99     # this share of positions on the grid: the trace is quantized
_ON_GRID_COUNTS = 1e-3         # a position within this many counts of the grid is on it
_ROUNDING_NOISE_COUNTS = 0.317  # what _noise_estimate gives for rounding alone [counts]


def mode_filter(trace: AxisRecording, require: bool) -> Tuple[AxisRecording, List[str]]:
    """The conventional samples only (or all, not required), and the warnings on the rest."""
    if trace.modes is None:
        return trace, []
    modes = set(trace.modes) - {''}
    if not modes or modes == {'conventional'}:
        return trace, []
    where = trace.source or 'trace'
    if not require:
        return trace, [f'warning: the controller says mode(s) {", ".join(sorted(modes))}; tuned '
                       'anyway (--any-mode)']
    keep = np.array([m == 'conventional' for m in trace.modes], dtype=bool)
    if not keep.any():
        raise TuningError(f'{where}: the tuner needs e_c of the conventional compensation; the '
                          f'controller says mode(s) {", ".join(sorted(modes))} (--any-mode tunes '
                          'anyway)')
    return trace.select(keep), [
        f'warning: {int((~keep).sum())} sample(s) of the controller in mode(s) '
        f'{", ".join(sorted(modes - {"conventional"}))} left out (only conventional kept)']


def _grid_positions(trace: AxisRecording, grid: GridTrace) -> np.ndarray:
    """x on the grid (NaN where filled or missing): the recorded position, else r - e."""
    x_source = (trace.position_m if trace.position_m is not None
                else trace.reference_m - trace.error_m)
    out = np.full(len(grid), np.nan)
    have = grid.source_index >= 0
    out[have] = x_source[grid.source_index[have]]
    return out


def _is_quantized(x: np.ndarray, resolution_m: float) -> bool:
    finite = x[np.isfinite(x)]
    if resolution_m <= 0.0 or finite.size == 0:
        return False
    with np.errstate(over='ignore', invalid='ignore'):     # a huge position is off the grid
        counts = finite / resolution_m
        off = np.abs(counts - np.rint(counts))
    return float(np.mean(off <= _ON_GRID_COUNTS)) >= _QUANTIZED_FRACTION


def _noise_estimate(e: np.ndarray, valid: np.ndarray) -> float:
    """Standard deviation of the error's noise: a robust (MAD) spread of its second difference,
    divided by sqrt(6) (white noise), over the valid samples."""
    ok = valid[2:] & valid[1:-1] & valid[:-2]
    d2 = (e[2:] - 2.0 * e[1:-1] + e[:-2])[ok]
    if d2.size < 10:
        return 0.0
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / math.sqrt(6.0)


@dataclass(frozen=True)
class EncoderNoise:
    """What the positions say about the encoder and the noise [m]."""

    quantized: bool
    resolution_m: float
    noise_m: float
    floor_m: float
    rounding_m: float


def sample_grid(trace: AxisRecording, loop: LoopModel, options: TuneOptions,
                notes: Notes) -> GridTrace:
    """The samples on a grid (period from the times, short gaps filled); says so."""
    consecutive = trace.time_source == 'bag receive time'
    grid = on_grid(trace, expected_period_s=options.loop_period_s or loop.sample_period_s,
                   sample_period_s=options.sample_period_s, max_gap_samples=options.max_gap_samples,
                   consecutive=consecutive and options.sample_period_s is None)
    period = grid.sample_period_s
    for line in grid.notes:
        notes.say(line)
    notes.say(f'{len(grid)} samples at {describe_period(period)}, period from the '
                 f'{grid.period_source}' + (f'; time 0 = {trace.time_origin_s:.9g} s'
                                            if trace.time_origin_s else ''))
    if grid.n_filled:
        shown = ', '.join(f'{t:.6g}' for t in grid.filled_at_s[:3])
        notes.say(f'{grid.n_filled} missing sample(s) filled by interpolation (t = {shown}'
                     f'{" ..." if grid.n_filled > 3 else ""} s)')
    if grid.n_long_gaps:
        notes.warn(f'warning: {grid.n_long_gaps} gap(s) of more than '
                        f'{options.max_gap_samples} samples ({grid.missing_in_long_gaps} missing): '
                        'a reversal window with a gap is not used')
    return grid


def check_loop_period(where: str, period: float, loop: LoopModel, options: TuneOptions,
                      notes: Notes) -> None:
    """The loop period [s]: the scenario's unless the data say otherwise; a --loop-period-s
    other than the data's is refused."""
    if options.loop_period_s is not None and not is_close_period(options.loop_period_s, period):
        raise TuningError(f'{where}: the samples are {describe_period(period)} apart but the loop '
                          f'period is {describe_period(options.loop_period_s)} (--loop-period-s): '
                          'tau_s and e_us need the data at the loop period; resample the data')
    if not is_close_period(period, loop.sample_period_s):
        notes.say(f'the samples are {describe_period(period)} apart, the scenario\'s loop '
                     f'{describe_period(loop.sample_period_s)}: the PID and e_us are taken at '
                     f'{period * 1e3:.6g} ms, the period of the loop that made this recording '
                     '(--loop-period-s refuses data at another period)')


def encoder_noise(trace: AxisRecording, grid: GridTrace, loop: LoopModel, options: TuneOptions,
                  notes: Notes) -> EncoderNoise:
    """Encoder grid, noise estimate, noise floor and rounding interval (module docstring)."""
    x = _grid_positions(trace, grid)
    resolution = loop.encoder_resolution_m
    quantized = _is_quantized(x, resolution)
    noise = _noise_estimate(np.asarray(grid.error_m), np.asarray(grid.valid))
    if options.noise_floor_m is not None:
        floor = options.noise_floor_m
        floor_why = 'given'
    elif quantized:
        # The estimate of pure rounding is 0.317 counts (MAD of the second difference of
        # uniform rounding errors); only the noise beyond it raises the floor.
        beyond = math.sqrt(max(noise ** 2 - (_ROUNDING_NOISE_COUNTS * resolution) ** 2, 0.0))
        floor = max(resolution, 3.0 * beyond)
        floor_why = ('one encoder count' if floor == resolution
                     else f'3 x the noise {beyond * 1e9:.3g} nm beyond the rounding')
    else:
        floor = 3.0 * noise
        floor_why = f'3 x the noise {noise * 1e9:.3g} nm estimated from the trace'
    rounding = 0.5 * resolution if (quantized and options.rounding == 'auto') else 0.0
    notes.say(
        (f'positions on the {resolution * 1e9:g} nm encoder grid: rounding +-{rounding * 1e9:g} nm '
         'taken into (10)' if rounding else
         f'positions on the {resolution * 1e9:g} nm encoder grid (rounding interval off)' if quantized
         else 'positions not on an encoder grid (no rounding interval)')
        + f'; noise floor {floor * 1e9:.3g} nm ({floor_why}); noise estimated {noise * 1e9:.3g} nm')
    return EncoderNoise(quantized=quantized, resolution_m=resolution, noise_m=noise,
                         floor_m=floor, rounding_m=rounding)
