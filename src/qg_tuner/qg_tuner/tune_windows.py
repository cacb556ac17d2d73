"""The tuner's reversal windows (no rclpy): the reversals of the reference, cross-checked against
the controller's bookkeeping; where each window starts (tune_recording's docstring); one
``Window`` per reversal up to the next one or a gap, whether it can be tuned and why not; the
usable ones and their common length."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from qg_common.notes import Notes
from qg_recording.axis_recording import AxisRecording, GridTrace

from .errors import TuningError
from .reversals import ReversalScan, cross_check, find_reversals
from .tune_options import TuneOptions
from .tuning import feature_indices, lobe_end_index

__all__ = ['Bookkeeping', 'Window', 'bookkeeping_on_grid', 'reversals', 'window_starts',
           'reversal_windows', 'usable', 'common_length', 'at_time']

# The controller's tau is t - t_rev in floating point: a reversal on a sample gives tau a few
# ulps below 0 there, which is still that sample (this fraction of Ts).
_ON_SAMPLE_FRACTION = 1e-6


class Bookkeeping(NamedTuple):
    """The controller's tau [s] and reversal direction on the grid (NaN / 0 where missing)."""

    tau_s: np.ndarray
    direction: np.ndarray


@dataclass(eq=False)
class Window:
    """One reversal's window: where it starts on the grid (tau = 0 of eq. (4)), its time [s],
    which way, how many samples up to the next reversal or a gap, whether the next reversal
    closed it, whether it is used (and why not), how many samples it starts after the
    reference's extreme, its mirrored error e_m = -d e [m]; the row it is tuned on (cut to the
    common length) and the g_s [A] of it alone, once pooled."""

    index: int
    t_s: float
    direction: int
    length: int
    closed: bool
    used: bool
    reason: str
    shift: int
    e_m: np.ndarray
    row: Optional[np.ndarray] = None
    g_s_alone_a: float = float('nan')


def at_time(grid_t0: float, period: float):
    def describe(index: int) -> str:
        return f't = {grid_t0 + index * period:.6g} s'
    return describe


def bookkeeping_on_grid(trace: AxisRecording, grid: GridTrace) -> Optional[Bookkeeping]:
    """The controller's tau [s] and direction on the grid (NaN / 0 where filled or missing), or
    None when the trace does not have them."""
    if not trace.has_bookkeeping:
        return None
    tau_grid = np.full(len(grid), np.nan)
    dir_grid = np.zeros(len(grid), dtype=np.int8)
    have = grid.source_index >= 0
    tau_grid[have] = trace.time_since_reversal_s[grid.source_index[have]]
    dir_grid[have] = trace.reversal_direction[grid.source_index[have]]
    return Bookkeeping(tau_grid, dir_grid)


def reversals(where: str, grid: GridTrace, booked: Optional[Bookkeeping], resolution_m: float,
              options: TuneOptions, notes: Notes) -> ReversalScan:
    """The reversals of the reference, cross-checked against the controller's bookkeeping
    (booked: tau and direction on the grid) when the trace has it. Raises TuningError when
    there is none."""
    period = grid.sample_period_s
    r = np.asarray(grid.reference_m)
    scan: ReversalScan = find_reversals(r, grid.valid, options.hysteresis_m, resolution_m)
    describe = at_time(0.0, period)
    if scan.first_direction == 0:
        raise TuningError(f'{where}: no reversal: the reference does not move (range '
                          f'{np.nanmax(r) - np.nanmin(r):.3g} m)')
    if not scan.reversals:
        raise TuningError(f'{where}: no reversal: the reference moves one way only '
                          f'({"+" if scan.first_direction > 0 else "-"}, from '
                          f'{describe(scan.start_index or 0)} to the end)')
    notes.say(f'{len(scan.reversals)} reversal(s) of the reference'
                 + (f'; it starts moving at {describe(scan.start_index)} (not a reversal)'
                    if scan.start_index is not None and scan.start_index > 0 else
                    '; the start of motion is not a reversal'))
    if booked is not None:
        for line in cross_check(scan, booked.tau_s, booked.direction, period, describe):
            notes.warn(line)
    return scan


def _controller_first_samples(tau: np.ndarray, direction: np.ndarray,
                              period: float) -> Dict[int, int]:
    """{grid sample: direction} of the controller's first sample after each reversal it booked:
    where its tau falls back or its direction changes, less the whole periods its tau says have
    passed since the reversal (none when tau is in [0, Ts) there, as without missing samples)."""
    ok = np.isfinite(tau) & (direction != 0)
    fell_back = (tau[1:] < tau[:-1] - 0.5 * period) | (direction[1:] != direction[:-1])
    ks = np.flatnonzero(ok[1:] & ok[:-1] & fell_back) + 1
    return {int(k - math.floor(tau[k] / period + _ON_SAMPLE_FRACTION)): int(direction[k])
            for k in ks}


def window_starts(scan: ReversalScan, booked: Optional[Bookkeeping], period: float,
                  options: TuneOptions, notes: Notes) -> List[int]:
    """The first sample of each reversal's window (module docstring): the controller's first
    sample of the reversal where its bookkeeping has it within one sample of the reference's
    extreme (same direction), else the extreme sample."""
    extremes = [rev.index for rev in scan.reversals]
    if options.window_start == 'reference' or booked is None:
        return extremes
    first = _controller_first_samples(booked.tau_s, booked.direction, period)
    starts = []
    for rev in scan.reversals:
        near = [k for k in (rev.index, rev.index + 1, rev.index - 1)
                if first.get(k) == rev.direction]
        starts.append(near[0] if near else rev.index)
    if any(b <= a for a, b in zip(starts, starts[1:])):
        return extremes     # reversals a sample apart: no sample-exact count to keep
    moved = sum(s != e for s, e in zip(starts, extremes))
    unmatched = sum(first.get(s) != rev.direction for s, rev in zip(starts, scan.reversals))
    notes.say(f"windows start at the controller's first sample of each reversal, where it "
                 f'counts tau_s from (window_start {options.window_start}): {moved} of '
                 f"{len(starts)} one sample off the reference's extreme sample"
                 + (f', {unmatched} at the extreme (the bookkeeping disagrees)' if unmatched
                    else ''))
    return starts


def _unusable_reason(e_m: np.ndarray, floor_m: float, cut_by: str, after_ms: float) -> Optional[str]:
    """Why a mirrored window e_m [m] cannot be tuned (None if it can). cut_by: what ended it
    early ('' for the next reversal); after_ms: its length [ms]."""
    try:
        k_q, _, k_i = feature_indices(e_m)
        lobe_open = lobe_end_index(e_m, k_i, floor_m) is None
    except TuningError as exc:
        if cut_by:
            what = 'no glitch yet' if 'glitch' in str(exc) and 'zero-cross' not in str(exc) \
                else 'e_c has not crossed zero after the glitch yet'
            return f'too close to {cut_by} ({after_ms:.4g} ms of data after it: {what})'
        return str(exc)
    if lobe_open and cut_by:
        return (f'too close to {cut_by} ({after_ms:.4g} ms of data after it; '
                f'the inverse lobe has not returned below the noise floor '
                f'{floor_m * 1e9:.3g} nm)')
    # Closed by the next reversal, a lobe still above the floor (the feedforward's own error on
    # a plant unlike its model) runs to that reversal, as in the paper's eq. (10) over tau >= tau_i.
    return None


def reversal_windows(grid: GridTrace, scan: ReversalScan, starts: List[int],
                     floor_m: float) -> List[Window]:
    """One window per reversal, from its start (window_starts) up to the next one or a gap:
    where, which way, how long, whether it can be tuned (used, reason), its mirrored error."""
    period = grid.sample_period_s
    e = np.asarray(grid.error_m)
    valid = np.asarray(grid.valid)
    infos: List[Window] = []
    for i, (rev, start) in enumerate(zip(scan.reversals, starts)):
        nxt = starts[i + 1] if i + 1 < len(starts) else len(grid)
        bad = np.flatnonzero(~valid[start:nxt])
        end = start + int(bad[0]) if bad.size else nxt
        closed = end == nxt and i + 1 < len(starts)
        cut_by = ('the end of the recording' if end == len(grid) and not closed
                  else 'a gap in the recording' if bad.size else '')
        reason = _unusable_reason(-rev.direction * e[start:end], floor_m, cut_by,
                                  (end - start) * period * 1e3)
        infos.append(Window(index=start, t_s=start * period, direction=rev.direction,
                            length=end - start, closed=closed, used=reason is None,
                            reason=reason or '', shift=start - rev.index,
                            e_m=-rev.direction * e[start:end]))
    return infos


def usable(where: str, infos: List[Window], describe) -> List[Window]:
    """The usable windows; raises TuningError (with the reasons) when there is none."""
    used = [w for w in infos if w.used]
    if not used:
        if len(infos) == 1:
            w = infos[0]
            raise TuningError(f'{where}: the only reversal, at {describe(w.index)} '
                              f'({w.direction:+d}), is not usable: {w.reason}')
        reasons = '; '.join(f'{describe(w.index)}: {w.reason}' for w in infos[:3])
        raise TuningError(f'{where}: no usable reversal window ({reasons}'
                          f'{"; ..." if len(infos) > 3 else ""})')
    return used


def common_length(infos: List[Window], used: List[Window], options: TuneOptions, period: float,
                  notes: Notes, describe) -> Tuple[List[Window], int]:
    """(used windows, common length n [samples]); the literal window form keeps whole windows
    only. Says which reversals were left out."""
    closed_lengths = [w.length for w in used if w.closed]
    if options.eq10 == 'window' and closed_lengths:
        shortest_closed = min(closed_lengths)
        for w in used:
            if not w.closed and w.length < shortest_closed:
                w.used = False
                w.reason = (f'shorter than the other windows ({w.length * period * 1e3:.4g} '
                               f'ms, the whole-window form needs {shortest_closed * period * 1e3:.4g})')
        used = [w for w in infos if w.used]
    shortest = min(w.length for w in used)
    n = shortest
    if options.window_s is not None:
        n = min(n, max(int(round(options.window_s / period)), 2))
    notes.say(f'windows of {n} samples ({n * period * 1e3:.4g} ms: '
                 + ('the shortest usable window' if n == shortest else
                    f'window_s {options.window_s * 1e3:.4g} ms') + ')')
    for w in [w for w in infos if not w.used]:
        notes.say(f'reversal at {describe(w.index)} ({w.direction:+d}) left out: {w.reason}')
    return used, n
