"""The tuner's windows averaged and tuned (no rclpy): the rows pooled where they agree within the
noise (both directions, else per direction), eq. (10) on each group's mean, and what averaging,
encoder rounding and the other form of (10) do to g_s."""

from __future__ import annotations

from dataclasses import replace
from typing import Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from qg_common.directions import direction_label
from qg_common.notes import Notes

from .errors import TuningError
from .tune_options import TuneOptions
from .tune_prepare import EncoderNoise
from .tune_windows import Window
from .tuning import TuningResult, tune_mirrored

__all__ = ['Pooled', 'GroupTunings', 'pool_windows', 'window_tuner', 'tune_groups']


class Pooled(NamedTuple):
    """The windows' rows by the directions averaged together ({(-1, 1): rows} or {(d,): rows}),
    their spread [m] by name ('all', '+ to -', '- to +'), the agreement tolerance [m], and
    whether both directions were pooled."""

    groups: Dict[Tuple[int, ...], np.ndarray]
    spread_m: Dict[str, float]
    tolerance_m: float
    both_directions: bool


class GroupTunings(NamedTuple):
    """Per direction: the tuning, g_s [A] on the samples as recorded (with a rounding interval
    only), and the line on the other form of eq. (10)."""

    results: Dict[int, TuningResult]
    g_s_as_recorded_a: Dict[int, float]
    other_form: Dict[int, str]


def _frame(result: TuningResult, direction: int) -> TuningResult:
    """The same tuning seen from a reversal of the other direction (arrays' signs flipped)."""
    if result.direction == direction:
        return result
    flipped = []
    for array in (result.e_c_m, result.e_p_m):
        copy = -array
        copy.setflags(write=False)
        flipped.append(copy)
    return replace(result, direction=direction, e_c_m=flipped[0], e_p_m=flipped[1])


def _spread(rows: np.ndarray) -> float:
    return float(np.max(rows.max(axis=0) - rows.min(axis=0))) if rows.shape[0] > 1 else 0.0


def pool_windows(used: List[Window], enc: EncoderNoise, options: TuneOptions,
                 notes: Notes) -> Pooled:
    """The mirrored windows' rows averaged where they agree (Pooled)."""
    all_rows = np.array([w.row for w in used])
    by_direction = {d: np.array([w.row for w in used if w.direction == d])
                    for d in (-1, 1) if any(w.direction == d for w in used)}
    e_q_guess = float(-all_rows.mean(axis=0).min())
    tolerance = (max(2.0 * enc.resolution_m if enc.quantized else 0.0, 6.0 * enc.noise_m)
                 + 2e-3 * max(e_q_guess, 0.0))
    spread = {'all': _spread(all_rows)}
    spread.update({direction_label(d): _spread(v) for d, v in by_direction.items()})
    pool_all = (options.pooling == 'all' or (options.pooling == 'auto' and len(by_direction) == 2
                                             and spread['all'] <= tolerance))
    groups: Dict[Tuple[int, ...], np.ndarray] = {}
    if pool_all and len(by_direction) == 2:
        groups[(-1, 1)] = all_rows
        notes.say(f'both directions agree within {spread["all"] * 1e9:.3g} nm (tolerance '
                     f'{tolerance * 1e9:.3g} nm): {len(used)} windows averaged into one e_c'
                     if spread['all'] <= tolerance else
                     f'both directions averaged as asked (--pool all), although they differ by '
                     f'{spread["all"] * 1e9:.3g} nm (tolerance {tolerance * 1e9:.3g} nm)')
        return Pooled(groups, spread, tolerance, True)
    if len(by_direction) == 2:
        notes.say(f'the directions differ by up to {spread["all"] * 1e9:.3g} nm (more than '
                     f'the noise tolerance {tolerance * 1e9:.3g} nm): tuned per direction'
                     if options.pooling == 'auto' else 'tuned per direction (--pool per-direction)')
    for d, block in by_direction.items():
        groups[(d,)] = block
        name = direction_label(d)
        if block.shape[0] > 1 and spread[name] > tolerance:
            notes.warn(f'warning: the {block.shape[0]} windows {name} differ by up to '
                            f'{spread[name] * 1e9:.3g} nm (noise tolerance '
                            f'{tolerance * 1e9:.3g} nm): tuned on their mean')
    return Pooled(groups, spread, tolerance, False)


def window_tuner(options: TuneOptions, e_us: np.ndarray, period: float, enc: EncoderNoise):
    """tune(e_m, direction, count, **changes): eq. (10) on a mirrored e_m [m] with the options."""
    def tune(e_m: np.ndarray, direction: int, count: int, **changes) -> TuningResult:
        kwargs = dict(step_model=options.step_model, relaxation=options.relaxation,
                      glitch_tolerance=options.glitch_tolerance, noise_floor_m=enc.floor_m,
                      rounding_m=enc.rounding_m, eq10=options.eq10, n_reversals=count)
        kwargs.update(changes)
        return tune_mirrored(e_m, e_us, direction, period, **kwargs)
    return tune


def _g_s_or_nan(tune, e_m: np.ndarray, direction: int, count: int, **changes) -> float:
    """g_s [A] of a tuning, NaN where it fails."""
    try:
        return tune(e_m, direction, count, **changes).g_s_a
    except TuningError:
        return float('nan')


def _other_form_text(tune, mean: np.ndarray, direction: int, count: int, eq10: str) -> str:
    """The line on what the other form of eq. (10) gives."""
    other = 'window' if eq10 == 'lobe' else 'lobe'
    over = 'whole window' if other == 'window' else 'inverse lobe'
    try:
        alt = tune(mean, direction, count, eq10=other)
    except TuningError as exc:
        return f'eq. (10) over the {over}: {exc}'
    return (f'eq. (10) over the {over}: '
            f'tau_s = {alt.tau_s * 1e3:.4g} ms, g_s = {alt.g_s_a:.4f} A, relaxed: '
            f'{alt.relaxation if alt.relaxed else "no"}')


def _group_lines(label: str, result: TuningResult, g_alone: List[float], n_members: int,
                 g_raw: Optional[float], rounding_m: float, other_text: str) -> List[str]:
    """What averaging, encoder rounding and the other form of (10) do to g_s of a group."""
    out = []
    if n_members > 1 and g_alone:
        move = (result.g_s_a / np.mean(g_alone) - 1.0) * 100.0 if np.mean(g_alone) else 0.0
        out.append(f'{label}: g_s of the {n_members} windows alone '
                   f'{min(g_alone):.4f}..{max(g_alone):.4f} A; averaged {result.g_s_a:.4f} A '
                   f'(averaging moves g_s by {move:+.1f} % from their mean)')
    if rounding_m and np.isfinite(g_raw) and result.g_s_a:
        out.append(f'{label}: encoder rounding: g_s {g_raw:.4f} A on the samples as recorded,'
                   f' {result.g_s_a:.4f} A with the rounding interval +-{rounding_m * 1e9:g} nm '
                   f'({(g_raw / result.g_s_a - 1.0) * 100.0:+.1f} %)')
    out.append(f'{label}: {other_text}')
    return out


def tune_groups(where: str, groups: Dict[Tuple[int, ...], np.ndarray], used: List[Window],
                tune, options: TuneOptions, rounding_m: float, notes: Notes) -> GroupTunings:
    """Eq. (10) on each group's mean (GroupTunings); each window's g_s alone on the window
    (``g_s_alone_a``)."""
    results: Dict[int, TuningResult] = {}
    as_recorded: Dict[int, float] = {}
    other_form: Dict[int, str] = {}
    for directions, block in groups.items():
        mean, count = block.mean(axis=0), block.shape[0]
        label = ' and '.join(direction_label(d) for d in directions)
        try:
            result = tune(mean, directions[0], count)
        except TuningError as exc:
            raise TuningError(f'{where}: {label}: {exc}') from None
        members = [w for w in used if w.direction in directions]
        for w in members:
            w.g_s_alone_a = _g_s_or_nan(tune, w.row, w.direction, 1)
        g_raw = _g_s_or_nan(tune, mean, directions[0], count, rounding_m=0.0) if rounding_m else None
        text = _other_form_text(tune, mean, directions[0], count, options.eq10)
        for d in directions:
            results[d] = _frame(result, d)
            other_form[d] = text
            if rounding_m:
                as_recorded[d] = g_raw
        g_alone = [w.g_s_alone_a for w in members if np.isfinite(w.g_s_alone_a)]
        for line in _group_lines(label, result, g_alone, len(members), g_raw, rounding_m, text):
            notes.say(line)
    return GroupTunings(results, as_recorded, other_form)
