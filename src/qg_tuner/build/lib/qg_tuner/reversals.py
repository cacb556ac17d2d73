"""Velocity reversals of the position reference, found from the reference itself (no rclpy).

A reversal is where the reference velocity changes sign: the reference stops moving one way
and moves the other way. It is located to the sample: tau = 0 at the last sample before the
reference moves in the new direction, i.e. the extreme sample of the reference (the last one
of a dwell at the turning point). Its direction is the sign of the velocity after it
(the README's sign conventions): the paper's reversal at t = 0.5 s,
 at the top of r = A (1 - cos 2 pi f t), is -1.

Found with hysteresis (a zig-zag on the position): the running extreme of the current motion
is confirmed as a reversal once the reference has moved ``hysteresis_m`` back from it, so a
reference with rounding or dither does not make false reversals, while the reversal sample is
still the extreme itself. The start of motion (the reference leaving the rest it was at when
the recording began) is not a reversal: nothing says which way the axis moved before it.
A stop followed by motion in the same direction is no reversal either. A long gap in the
recording ends what is known about the motion: the search starts again after it.

``cross_check`` compares these reversals with the controller's bookkeeping
(time_since_reversal_s and reversal_direction on qg's /tracking_error), when the recording has
it: a difference is returned as warning lines, and the reference wins.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

__all__ = ['Reversal', 'ReversalScan', 'find_reversals', 'default_hysteresis_m', 'cross_check']


@dataclass(frozen=True)
class Reversal:
    """A reversal at grid sample ``index`` (tau = 0 there); direction +1 / -1 after it."""

    index: int
    direction: int


@dataclass(frozen=True)
class ReversalScan:
    """The reversals of a grid trace, in time order, and how the motion started.

    start_index: the last sample at the first sample's position before the first motion (0:
    moving from the first sample on; None: never moving); first_direction: the direction of that
    first motion (0: the reference never moves). segments: (first, end) of each stretch of
    valid samples searched.
    """

    reversals: Tuple[Reversal, ...]
    start_index: Optional[int]
    first_direction: int
    hysteresis_m: float
    segments: Tuple[Tuple[int, int], ...]


def default_hysteresis_m(reference_m: np.ndarray, resolution_m: float = 0.0) -> float:
    """Motion back from an extreme that confirms a reversal: the larger of two encoder counts
    and 1e-6 of the reference's range (10 nm on the paper's 10 mm stroke)."""
    finite = reference_m[np.isfinite(reference_m)]
    span = float(finite.max() - finite.min()) if finite.size else 0.0
    return max(2.0 * resolution_m, 1e-6 * span, 1e-12)


def _segments(valid: np.ndarray) -> List[Tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], valid.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def _scan_segment(r: List[float], first: int, hysteresis: float
                  ) -> Tuple[List[Reversal], Optional[int], int]:
    """Zig-zag over one segment (r: its values as a list). Returns reversals (global indices),
    the start-of-motion index (or None) and the first motion's direction."""
    reversals: List[Reversal] = []
    rest = r[0]
    rest_tolerance = 0.01 * hysteresis
    moving = 0
    start: Optional[int] = None
    first_direction = 0
    ext_v, ext_k = rest, 0
    last_rest = 0
    for k, v in enumerate(r):
        if moving == 0:
            if abs(v - rest) <= rest_tolerance:
                last_rest = k
            if v > rest + hysteresis or v < rest - hysteresis:
                moving = 1 if v > rest else -1
                first_direction = moving
                start = first + last_rest
                # the extreme of the first motion so far
                ext_v, ext_k = v, k
                for j in range(last_rest, k + 1):
                    if (moving > 0 and r[j] >= ext_v) or (moving < 0 and r[j] <= ext_v):
                        ext_v, ext_k = r[j], j
            continue
        if moving > 0:
            if v >= ext_v:
                ext_v, ext_k = v, k
            elif v < ext_v - hysteresis:
                reversals.append(Reversal(first + ext_k, -1))
                moving = -1
                low_k = min(range(ext_k, k + 1), key=lambda j: (r[j], -j))
                ext_v, ext_k = r[low_k], low_k
        else:
            if v <= ext_v:
                ext_v, ext_k = v, k
            elif v > ext_v + hysteresis:
                reversals.append(Reversal(first + ext_k, 1))
                moving = 1
                high_k = max(range(ext_k, k + 1), key=lambda j: (r[j], j))
                ext_v, ext_k = r[high_k], high_k
    return reversals, start, first_direction


def find_reversals(reference_m: np.ndarray, valid: Optional[np.ndarray] = None,
                   hysteresis_m: Optional[float] = None, resolution_m: float = 0.0) -> ReversalScan:
    """The reversals of a reference on a grid (see the module docstring). valid: samples that
    exist (a long gap splits the search); hysteresis_m: default ``default_hysteresis_m``."""
    r = np.asarray(reference_m, dtype=float)
    if valid is None:
        valid = np.isfinite(r)
    h = default_hysteresis_m(r, resolution_m) if hysteresis_m is None else float(hysteresis_m)
    reversals: List[Reversal] = []
    start: Optional[int] = None
    first_direction = 0
    segments = _segments(np.asarray(valid, dtype=bool))
    for index, (a, b) in enumerate(segments):
        if b - a < 2:
            continue
        found, seg_start, seg_dir = _scan_segment(r[a:b].tolist(), a, h)
        reversals.extend(found)
        if index == 0:
            start, first_direction = seg_start, seg_dir
    return ReversalScan(tuple(reversals), start, first_direction, h, tuple(segments))


def _bookkeeping_reversals(tau: np.ndarray, direction: np.ndarray, period: float
                           ) -> List[Reversal]:
    """Where the controller's tau falls back or its direction changes (grid arrays; NaN tau
    and direction 0 where missing); the reversal is where its tau is 0: k - round(tau / Ts)."""
    ok = np.isfinite(tau) & (direction != 0)
    both = ok[1:] & ok[:-1]
    change = both & ((tau[1:] < tau[:-1] - 0.5 * period) | (direction[1:] != direction[:-1]))
    ks = np.flatnonzero(change) + 1
    return [Reversal(int(k - round(tau[k] / period)), int(direction[k])) for k in ks]


def cross_check(scan: ReversalScan, tau_grid: np.ndarray, direction_grid: np.ndarray,
                period_s: float, describe_time) -> List[str]:
    """Warning lines where the controller's bookkeeping disagrees with the reference.

    tau_grid, direction_grid: the bookkeeping on the grid (NaN / 0 where missing).
    describe_time(index) -> str names a grid sample for the user.
    """
    booked = _bookkeeping_reversals(np.asarray(tau_grid, dtype=float),
                                    np.asarray(direction_grid), period_s)
    found = {rev.index: rev.direction for rev in scan.reversals}
    booked_map = {rev.index: rev.direction for rev in booked}
    problems: List[str] = []
    for index, d in found.items():
        if index in booked_map:
            if booked_map[index] != d:
                problems.append(f'direction {d:+d} at {describe_time(index)}, the controller '
                                f'says {booked_map[index]:+d}')
            continue
        # not booked there: booked nearby?
        near = [b for b in booked_map if abs(b - index) <= 5]
        if near:
            problems.append(f'reversal at {describe_time(index)}, the controller has it at '
                            f'{describe_time(near[0])}')
        elif booked:
            problems.append(f'reversal at {describe_time(index)} that the controller does not '
                            'have')
    for index in booked_map:
        if index not in found and not any(abs(index - f) <= 5 for f in found):
            problems.append(f'the controller has a reversal at {describe_time(index)} where the '
                            'reference does not reverse')
    if not problems:
        return []
    shown = '; '.join(problems[:3]) + (f'; and {len(problems) - 3} more' if len(problems) > 3 else '')
    return [f"warning: the controller's bookkeeping disagrees with the reference: {shown} "
            '(the reversals of the reference are used)']
