"""The sweep's report: the table, the figure (sweep.png) and the JSON (sweep.json).

Columns, at the reversal at 1.5 s: the glitch and the inverse response of each case (metrics
of qg_tuner.evaluation, 0.2 s window), the tuned (tau_s, g_s) and relaxation (cut-off in ms),
the inverse response superposition (4) predicted (inv_pred) and the largest difference between
the measured and the predicted e_p (sup_err), the spectral radius of the linearised sampled
loop (rho, >= 1: unstable), the largest error of the same plant without friction and without
compensation in the window (lin: the feedforward's model mismatch, which a friction-compensation
step cannot cancel and the metric counts as inverse response or glitch: J and D rows), the
inverse response the encoder's noise alone reads (inv_n, qg_stack.sweep.noise_alone_inverse_m:
what a compensation that leaves nothing of the friction's shows; noise rows), and the
re-tuning rounds with their result (rounds, tau_s, g_s, inv_r, red, dgl).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import List

from .sweep import Mismatch, Row

__all__ = ['table', 'figure', 'summary']


def _f(value: float, fmt: str, width: int) -> str:
    """value in a column of ``width`` with ``fmt`` ('.3f', '+.1f'); '-' for NaN / None."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return f'{"-":>{width}}'
    sign = '+' if fmt.startswith('+') else ''
    return f'{value:>{sign}{width}{fmt.lstrip("+")}}'


def table(rows: List[Row]) -> str:
    head = (f'{"parameter":<14}{"value":>6}{"rho":>7}{"lin":>7}{"inv_n":>7}{"glitch_c":>9}'
            f'{"inv_c":>7}{"relax":>8}'
            f'{"tau_s":>6}{"g_s":>7}{"inv_pred":>9}{"sup_err":>8}{"glitch_p":>9}{"dgl":>7}'
            f'{"inv_p":>7}{"red":>5}{"rounds":>7}{"tau_s":>6}{"g_s":>7}{"inv_r":>7}{"red":>5}'
            f'{"dgl":>7}')
    units = (f'{"":<14}{"":>6}{"":>7}{"[um]":>7}{"[um]":>7}{"[um]":>9}{"[um]":>7}{"[ms]":>8}'
             f'{"[ms]":>6}{"[A]":>7}'
             f'{"[um]":>9}{"[um]":>8}{"[um]":>9}{"[%]":>7}{"[um]":>7}{"[%]":>5}{"":>7}'
             f'{"[ms]":>6}{"[A]":>7}{"[um]":>7}{"[%]":>5}{"[%]":>7}')
    lines = [head, units]
    for r in rows:
        relax = r.relaxation
        if relax.startswith('cutoff'):
            relax = f'{float(relax.split()[1]) * 1e3:.0f}'
        elif relax.startswith('inverse'):
            relax = 'inverse'
        line = (f'{r.mismatch.parameter:<14}{r.mismatch.label:>6}{r.radius:>7.3f}'
                f'{_f(r.linear_error * 1e6, ".3f", 7)}{_f(r.noise_inverse * 1e6, ".3f", 7)}'
                f'{_f(r.conv_glitch * 1e6, ".3f", 9)}{_f(r.conv_inverse * 1e6, ".3f", 7)}'
                f'{relax:>8}{_f(r.tau_s * 1e3, ".0f", 6)}{_f(r.g_s, ".3f", 7)}'
                f'{_f(r.predicted_inverse * 1e6, ".3f", 9)}'
                f'{_f(r.superposition_error * 1e6, ".3f", 8)}{_f(r.prop_glitch * 1e6, ".3f", 9)}'
                f'{_f(r.glitch_change, "+.1f", 7)}{_f(r.prop_inverse * 1e6, ".3f", 7)}'
                f'{_f(r.reduction, ".0f", 5)}')
        if r.rounds is not None:
            line += (f'{r.rounds:>7d}{_f(r.final_tau_s * 1e3, ".0f", 6)}{_f(r.final_g_s, ".3f", 7)}'
                     f'{_f(r.final_inverse * 1e6, ".3f", 7)}{_f(r.final_reduction, ".0f", 5)}'
                     f'{_f(r.final_glitch_change, "+.1f", 7)}')
        if r.note.startswith('no tuning'):
            line += f'   {r.note}'
        lines.append(line)
    return '\n'.join(lines)


def figure(rows: List[Row], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    parameters = [p for p in dict.fromkeys(r.mismatch.parameter for r in rows) if p != 'nominal']
    nominal = next((r for r in rows if r.mismatch.nominal), None)
    nominal_x = {'J/J_n': 1.0, 'D/D_n': 1.0, 'Tc/Tc_n': 1.0, 'n/n_n': 1.0,
                 'Tc_pos/Tc_neg': 1.0, 'tau_i [ms]': 0.0, 'noise [nm]': 0.0}
    cols = 3
    nrows = math.ceil(len(parameters) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.6 * cols, 3.4 * nrows), squeeze=False)
    legend = None
    for ax, parameter in zip(axes.flat, parameters):
        group = [r for r in rows if r.mismatch.parameter == parameter]
        if nominal is not None and parameter in nominal_x:
            group = sorted(group + [Row(Mismatch(parameter, 'nominal', nominal_x[parameter], {}),
                                        nominal.radius, **{k: getattr(nominal, k) for k in (
                                            'conv_glitch', 'conv_inverse', 'prop_glitch',
                                            'prop_inverse')})], key=lambda r: r.mismatch.value)
        x = [r.mismatch.value for r in group]
        ax.plot(x, [r.reduction for r in group], 'o-', color='tab:blue',
                label='inverse-response reduction, one-shot')
        ax.plot(x, [r.final_reduction if r.rounds is not None else r.reduction for r in group],
                's--', color='tab:green', label='... after re-tuning')
        ax.plot(x, [r.glitch_change for r in group], '^-', color='magenta',
                label='glitch change, one-shot')
        ax.plot(x, [r.final_glitch_change if r.rounds is not None else r.glitch_change
                    for r in group], 'v--', color='tab:purple', label='... after re-tuning')
        ax.axhline(0.0, color='grey', linewidth=0.6)
        ax.axhline(50.0, color='grey', linewidth=0.6, linestyle=':')
        ax.set_title(parameter)
        ax.set_ylabel('%')
        ax.set_ylim(-60, 105)
        if parameter == 'f_ar [Hz]':
            ax.set_xscale('log')
        ax2 = ax.twinx()
        ax2.plot(x, [r.conv_inverse * 1e6 for r in group], 'x:', color='black',
                 label='conventional inverse response [um] (right axis)')
        ax2.set_ylim(bottom=0.0, top=max(1.1 * max(r.conv_inverse * 1e6 for r in group), 0.5))
        ax2.set_ylabel('conventional inverse [um]', fontsize=8)
        if legend is None:
            legend = ax.get_legend_handles_labels(), ax2.get_legend_handles_labels()
    for ax in list(axes.flat)[len(parameters):]:
        ax.axis('off')
    (h1, l1), (h2, l2) = legend
    fig.legend(h1 + h2, l1 + l2, loc='lower center', ncol=3, fontsize=8)
    fig.suptitle('Proposed compensation on a plant that differs from P_n: reversal at 1.5 s')
    fig.tight_layout(rect=(0, 0.07, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(rows: List[Row]) -> List[dict]:
    """One entry per case: the mismatch, and each stage's glitch and inverse response [um]."""
    return [{
        'parameter': r.mismatch.parameter, 'value': r.mismatch.value, 'plant': r.mismatch.plant,
        'loop_spectral_radius': r.radius, 'linear_error_um': r.linear_error * 1e6,
        'noise_alone_inverse_um': r.noise_inverse * 1e6,
        'conventional': {'glitch_um': r.conv_glitch * 1e6, 'inverse_um': r.conv_inverse * 1e6},
        'tuned': {'tau_s': r.tau_s, 'g_s_a': r.g_s, 'relaxation': r.relaxation,
                  'predicted_inverse_um': r.predicted_inverse * 1e6,
                  'superposition_error_um': r.superposition_error * 1e6},
        'proposed': {'glitch_um': r.prop_glitch * 1e6, 'inverse_um': r.prop_inverse * 1e6,
                     'inverse_reduction_pct': r.reduction, 'glitch_change_pct': r.glitch_change},
        'retuned': None if r.rounds is None else {
            'rounds': r.rounds, 'tau_s': r.final_tau_s, 'g_s_a': r.final_g_s,
            'glitch_um': r.final_glitch * 1e6, 'inverse_um': r.final_inverse * 1e6,
            'inverse_reduction_pct': r.final_reduction,
            'glitch_change_pct': r.final_glitch_change, 'stop': r.note},
        'note': r.note if r.rounds is None else '',
        'time_offset': {'offset_s': r.offset_s, 'glitch_um': r.offset_glitch * 1e6,
                        'inverse_um': r.offset_inverse * 1e6},
        'time_offset_and_step': {'tau_s': r.offset_step_tau_s, 'g_s_a': r.offset_step_g_s,
                                 'glitch_um': r.offset_step_glitch * 1e6,
                                 'inverse_um': r.offset_step_inverse * 1e6},
        'proposed_learned': {'runs': r.learned_runs, 'glitch_um': r.learned_glitch * 1e6,
                             'inverse_um': r.learned_inverse * 1e6,
                             'inverse_reduction_pct': r.learned_reduction,
                             'glitch_change_pct': r.learned_glitch_change,
                             'left_out': r.learned_note,
                             'learning': r.learning},
    } for r in rows]


def methods_table(rows: List[Row]) -> str:
    """Each method against the conventional compensation at the evaluated reversal: the
    inverse response left [um], its cut [%], the glitch's change [%] and the runs it needs
    after the conventional one (the step 1; the re-tuning 1 + its rounds; the learned
    correction 1 + its rounds; '-': not run, the learned case where the step leaves little)."""
    def cell(inverse: float, cut: float, glitch: float, runs: object) -> str:
        return (f'{_f(inverse * 1e6, ".3f", 7)}{_f(cut, ".0f", 5)}{_f(glitch, "+.1f", 7)}'
                f'{runs if runs is not None else "-":>5}')
    head = (f'{"parameter":<14}{"value":>6}{"inv_c":>7}{"glitch_c":>9} |'
            + ' |'.join(f'{name:^24}' for name in ("paper's step", 're-tuned step',
                                                   'learned correction')))
    units = (f'{"":<14}{"":>6}{"[um]":>7}{"[um]":>9} |'
             + ' |'.join(f'{"inv":>7}{"cut":>5}{"dgl":>7}{"runs":>5}' for _ in range(3)))
    lines = [head, units]
    for r in rows:
        conv = r.conv_glitch
        lines.append(
            f'{r.mismatch.parameter:<14}{r.mismatch.label:>6}{_f(r.conv_inverse * 1e6, ".3f", 7)}'
            f'{_f(conv * 1e6, ".3f", 9)} |'
            + cell(r.prop_inverse, r.reduction, r.glitch_change, 1) + ' |'
            + (cell(r.final_inverse, r.final_reduction, r.final_glitch_change, 1 + r.rounds)
               if r.rounds is not None else cell(math.nan, math.nan, math.nan, None)) + ' |'
            + (cell(r.learned_inverse, r.learned_reduction, r.learned_glitch_change,
                    1 + r.learned_runs)
               if r.learned_runs is not None else cell(math.nan, math.nan, math.nan, None)))
    return '\n'.join(lines)


def offset_table(rows: List[Row]) -> str:
    """Issue 17: glitch / inverse response [um] of conventional, step, offset, offset + step."""
    lines = [f'{"parameter":<14}{"value":>6}{"conv gl/inv":>15}{"step gl/inv":>15}'
             f'{"offset [ms]":>12}{"offset gl/inv":>15}{"off+step gl/inv":>17}']
    for r in rows:
        def pair(g: float, i: float) -> str:
            return f'{_f(g * 1e6, ".3f", 7)}/{_f(i * 1e6, ".3f", 6).strip():<6}'
        lines.append(f'{r.mismatch.parameter:<14}{r.mismatch.label:>6}'
                     f'{pair(r.conv_glitch, r.conv_inverse):>15}'
                     f'{pair(r.prop_glitch, r.prop_inverse):>15}{_f(r.offset_s * 1e3, ".3f", 12)}'
                     f'{pair(r.offset_glitch, r.offset_inverse):>15}'
                     f'{pair(r.offset_step_glitch, r.offset_step_inverse):>17}')
    return '\n'.join(lines)
