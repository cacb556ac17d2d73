"""The tuner's result as plain rows and as a table (no rclpy): ``results_as_dicts`` (the JSON of
``qg tune --json`` and run_stack's ``tuning``), ``result_table`` (what the command prints)."""

from __future__ import annotations

import math
from typing import Dict, List, Optional

from qg_common.directions import direction_label

from .tune_recording import TuningReport
from .tuning import TuningResult

__all__ = ['results_as_dicts', 'result_table']


def _finite(value: float) -> Optional[float]:
    return float(value) if value is not None and math.isfinite(value) else None


def results_as_dicts(results: Dict[int, TuningResult],
                     report: Optional[TuningReport] = None) -> List[dict]:
    """Plain numbers per direction (for JSON and the parameter file's comments).

    predicted_error_min_m / _max_m: e_p of eq. (4) over the window in the original sign
    (e = r - x); e_p_min_m / e_p_max_m: in the paper's frame (glitch negative): the predicted
    glitch, and the inverse response left over the range eq. (10) used.
    """
    rows = []
    for direction in sorted(results, reverse=True):
        r = results[direction]
        row = {
            'direction': direction, 'tau_q_s': r.tau_q_s, 'e_q_m': r.e_q_m, 'tau_i_s': r.tau_i_s,
            'tau_s': r.tau_s, 'g_s_a': r.g_s_a, 'relaxed': r.relaxed, 'relaxation': r.relaxation,
            'method': r.method, 'predicted_error_min_m': float(r.e_p_m.min()),
            'predicted_error_max_m': float(r.e_p_m.max()), 'n_reversals': r.n_reversals,
            'e_p_min_m': r.e_p_min_m, 'e_p_max_m': r.e_p_max_m, 'eq10': r.eq10,
            'lobe_end_s': _finite(r.lobe_end_s), 'noise_floor_m': r.noise_floor_m,
            'rounding_m': r.rounding_m, 'step_model': r.step_model,
        }
        if report is not None:
            windows = [w for w in report.windows if w.used and
                       (w.direction == direction or report.pooled_directions)]
            row.update({
                'sample_period_s': report.sample_period_s,
                'pooled_directions': report.pooled_directions,
                'reversal_times_s': [w.t_s for w in windows],
                'g_s_windows_a': [_finite(w.g_s_alone_a) for w in windows],
                'g_s_as_recorded_a': _finite(report.g_s_as_recorded_a.get(direction)),
                'other_form': report.other_form.get(direction, ''),
                'quantized': report.quantized, 'resolution_m': report.resolution_m,
                'noise_estimate_m': report.noise_estimate_m,
                'time_origin_s': report.time_origin_s,
                'warnings': list(report.warnings),
            })
        rows.append(row)
    return rows


def result_table(results: Dict[int, TuningResult]) -> str:
    """One row per direction; e_p in the paper's frame (the glitch negative, the
    inverse response positive, at both reversals)."""
    header = (f'{"reversal":<14}{"tau_q":>7}{"e_q":>9}{"tau_i":>7}{"tau_s":>7}{"g_s":>9}'
              f'{"e_p min":>9}{"e_p max":>9}  relaxed')
    units = (f'{"":<14}{"[ms]":>7}{"[um]":>9}{"[ms]":>7}{"[ms]":>7}{"[A]":>9}{"[um]":>9}'
             f'{"[um]":>9}')
    lines = [header, units]
    for row in results_as_dicts(results):
        name = direction_label(row['direction']) + f' (x{row["n_reversals"]})'
        relaxed = row['relaxation'] if row['relaxed'] else 'no'
        lines.append(
            f'{name:<14}{row["tau_q_s"] * 1e3:>7.4g}'
            f'{row["e_q_m"] * 1e6:>9.4f}{row["tau_i_s"] * 1e3:>7.4g}{row["tau_s"] * 1e3:>7.4g}'
            f'{row["g_s_a"]:>9.5f}{row["e_p_min_m"] * 1e6:>9.4f}{row["e_p_max_m"] * 1e6:>9.4f}'
            f'  {relaxed}')
    lines.append('e_p: eq. (4) prediction in the paper\'s frame (glitch negative, inverse response '
                 'positive; the - to + reversal mirrored); e_p max over the range of eq. (10)')
    return '\n'.join(lines)
