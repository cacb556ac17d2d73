"""Figures like Fig. 6 and Fig. 9 of the paper, from recorded runs (matplotlib, no display).

Colours follow the paper: no compensation black solid, conventional magenta dash-dot,
proposed blue dotted. Errors in micrometres, currents in amperes (friction torque divided by
K_T, as the paper does), time in milliseconds after the reversal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Tuple

import matplotlib
import numpy as np

from qg_common.directions import direction_label
from qg_recording.axis_recording import AxisRecording

from .cases import STYLES

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ['STYLES', 'error_figure', 'friction_figure', 'overview_figure',
           'tuning_figure', 'compensation_figure']


def _substeps(case: AxisRecording) -> Tuple[np.ndarray, np.ndarray]:
    """The true friction at every substep [A] and its times [s], flattened (NaN rows out)."""
    friction = case.friction_substeps_a
    n_sub = friction.shape[1]
    period = float(np.median(np.diff(case.t_s))) if len(case) > 1 else 0.0
    t_sub = case.t_s[:, None] + np.arange(n_sub)[None, :] * (period / n_sub)
    known = np.isfinite(friction).all(axis=1)
    return t_sub[known].ravel(), friction[known].ravel()


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _window(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0 - 1e-12) & (t <= t1 + 1e-12)


def error_figure(cases: Dict[str, AxisRecording], reversal_s: float, direction: int,
                 path: Path, before_s: float = 0.02, after_s: float = 0.15,
                 title: str = '') -> Path:
    """Fig. 9(a)-(b): the tracking error of each case around one reversal, and a zoom."""
    fig, (ax_full, ax_zoom) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True)
    zoom = 0.0
    for name, case in cases.items():
        sel = _window(case.t_s, reversal_s - before_s, reversal_s + after_s)
        tau_ms = (case.t_s[sel] - reversal_s) * 1e3
        e_um = case.error_m[sel] * 1e6
        style = STYLES.get(name, dict(label=name))
        ax_full.plot(tau_ms, e_um, drawstyle='steps-post', **style)
        ax_zoom.plot(tau_ms, e_um, drawstyle='steps-post', **style)
        if name != 'none' and e_um.size:
            zoom = max(zoom, float(np.abs(e_um).max()))
    for ax in (ax_full, ax_zoom):
        ax.axhline(0.0, color='0.6', linewidth=0.8)
        ax.axvline(0.0, color='0.6', linewidth=0.8, linestyle='--')
        ax.grid(True, alpha=0.3)
        ax.set_ylabel('tracking error e = r - x [µm]')
    if zoom > 0.0:
        ax_zoom.set_ylim(-1.3 * zoom, 1.3 * zoom)
    kind = 'positive to negative' if direction < 0 else 'negative to positive'
    ax_full.set_title(title or f'Tracking error around the reversal at t = {reversal_s:.3f} s '
                      f'(velocity {kind})')
    ax_zoom.set_title('zoom on the compensated cases: quadrant glitch, then inverse response')
    ax_zoom.set_xlabel('time after the reversal of the reference τ [ms]')
    ax_full.legend(loc='best')
    return _save(fig, path)


def compensation_figure(cases: Dict[str, AxisRecording], reversal_s: float, path: Path,
                        before_s: float = 0.02, after_s: float = 0.15) -> Path:
    """Fig. 9(c) / 10(c): the compensation input of each case (friction compensation plus the
    injected step [A], held over each sample), around one reversal, and the injected step alone."""
    fig, (ax_c, ax_s) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True)
    for name, case in cases.items():
        sel = _window(case.t_s, reversal_s - before_s, reversal_s + after_s)
        tau_ms = (case.t_s[sel] - reversal_s) * 1e3
        style = STYLES.get(name, dict(label=name))
        total = case.current_friction_compensation_a[sel] + case.current_step_injection_a[sel]
        ax_c.plot(tau_ms, total, drawstyle='steps-post', **style)
        ax_s.plot(tau_ms, case.current_step_injection_a[sel], drawstyle='steps-post', **style)
    for ax in (ax_c, ax_s):
        ax.axhline(0.0, color='0.6', linewidth=0.8)
        ax.axvline(0.0, color='0.6', linewidth=0.8, linestyle='--')
        ax.grid(True, alpha=0.3)
    ax_c.set_ylabel('compensation input [A]')
    ax_c.set_title(f'Compensation input (friction + injected step), reversal at '
                   f't = {reversal_s:.3f} s (Fig. 9(c))')
    ax_s.set_ylabel('injected step [A]')
    ax_s.set_title('the injected step alone')
    ax_s.set_xlabel('time after the reversal of the reference τ [ms]')
    ax_c.legend(loc='best', fontsize=8)
    return _save(fig, path)


def friction_figure(cases: Dict[str, AxisRecording], reversal_s: float, path: Path,
                    before_s: float = 0.005, after_s: float = 0.03) -> Optional[Path]:
    """Fig. 6(d)-(f): applied friction vs its compensation, and the equivalent input
    disturbance (friction minus compensation) between the samples, which the ZOH makes
    spike-like (Section III-B)."""
    shown = {n: c for n, c in cases.items() if c.friction_substeps_a is not None}
    if not shown:
        return None
    fig, (ax_f, ax_d, ax_z) = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
    for name, case in shown.items():
        substep_t_s, substep_friction_a = _substeps(case)
        sub = _window(substep_t_s, reversal_s - before_s, reversal_s + after_s)
        tau_sub_ms = (substep_t_s[sub] - reversal_s) * 1e3
        friction = substep_friction_a[sub]
        # The compensation is held over each period (ZOH): expand it onto the substep grid.
        idx = np.searchsorted(case.t_s, substep_t_s[sub], side='right') - 1
        held = (case.current_friction_compensation_a + case.current_step_injection_a)[np.clip(idx, 0, None)]
        style = STYLES.get(name, dict(label=name))
        if name == 'conventional':  # Fig. 6(d): the friction that acts, and what compensates it
            ax_f.plot(tau_sub_ms, friction, color='tab:orange', linewidth=1.5,
                      label='applied rolling friction T_rf / K_T (every 10 µs)')
            ax_f.plot(tau_sub_ms, held, drawstyle='steps-post',
                      **dict(style, label='compensation input (held over each 1 ms)'))
        ax_d.plot(tau_sub_ms, friction - held, **style)
        if name != 'none':
            ax_z.plot(tau_sub_ms, friction - held, **style)
    for ax in (ax_f, ax_d, ax_z):
        ax.axvline(0.0, color='0.6', linewidth=0.8, linestyle='--')
        ax.axhline(0.0, color='0.6', linewidth=0.8)
        ax.grid(True, alpha=0.3)
    ax_f.set_ylabel('current [A]')
    ax_f.set_title(f'Conventional compensation: applied friction and its compensation, '
                   f't = {reversal_s:.3f} s')
    ax_d.set_ylabel('equivalent input disturbance [A]')
    ax_d.set_title('equivalent input disturbance = applied friction - compensation: a step '
                   'without compensation')
    ax_z.set_ylabel('equivalent input disturbance [A]')
    ax_z.set_title('zoom, compensated: small at the samples, spike-like between them (ZOH)')
    ax_z.set_xlabel('time after the reversal of the reference τ [ms]')
    ax_f.legend(loc='best', fontsize=8)
    ax_d.legend(loc='best', fontsize=8)
    return _save(fig, path)


def overview_figure(cases: Dict[str, AxisRecording], reversals_s: List[float], path: Path,
                    title: str = '') -> Path:
    """Fig. 6(a)-(b): the reference and the tracking error of each case over the whole run,
    the reversals at reversals_s [s] dashed."""
    fig, (ax_r, ax_e) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    first = next(iter(cases.values()))
    ax_r.plot(first.t_s, first.reference_m * 1e3, color='black')
    ax_r.set_ylabel('reference r [mm]')
    ax_r.set_title(title or 'Position reference r = A (1 - cos 2πft) and the tracking error of '
                   'each case')
    for name, case in cases.items():
        ax_e.plot(case.t_s, case.error_m * 1e6, **STYLES.get(name, dict(label=name)))
    for ax in (ax_r, ax_e):
        for t_rev in reversals_s:
            ax.axvline(t_rev, color='0.7', linewidth=0.8, linestyle='--')
        ax.grid(True, alpha=0.3)
    ax_e.set_ylabel('tracking error e [µm]')
    ax_e.set_xlabel('time t [s]')
    ax_e.legend(loc='best')
    return _save(fig, path)


def tuning_figure(results: Dict[int, object], path: Path, title: str = '',
                  after_s: Optional[float] = None) -> Path:
    """Fig. 7 / Fig. 9(c) of one tuning: e_c, the injected step's error g_s e_us(tau - tau_s)
    and the predicted e_p = e_c + g_s e_us(tau - tau_s) of eq. (4), in the paper's frame (the
    glitch negative; the '- to +' reversal mirrored), one panel per distinct result.

    results: {direction: TuningResult}; directions tuned together (the same e_c) share a panel.
    """
    panels: List[tuple] = []
    for direction in sorted(results):
        r = results[direction]
        same = [p for p in panels if p[1].tau_s == r.tau_s and p[1].g_s_a == r.g_s_a
                and np.array_equal(p[1].e_c_mirrored_m, r.e_c_mirrored_m)]
        if same:
            same[0][0].append(direction)
        else:
            panels.append(([direction], r))
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 4.2 * len(panels)), squeeze=False)
    for ax, (directions, r) in zip(axes[:, 0], panels):
        tau_ms = r.tau_grid_s * 1e3
        end_s = after_s
        if end_s is None:
            lobe = r.lobe_end_s if np.isfinite(r.lobe_end_s) else 4.0 * r.tau_i_s
            end_s = min(float(r.tau_grid_s[-1]), max(1.5 * lobe, 5.0 * r.tau_i_s))
        sel = r.tau_grid_s <= end_s + 1e-12
        ax.plot(tau_ms[sel], r.e_c_mirrored_m[sel] * 1e6, drawstyle='steps-post',
                **dict(STYLES['conventional'], label='e_c: conventional compensation (measured)'))
        model = 'eq. (9)' if r.step_model == 'continuous' else 'the sampled loop'
        ax.plot(tau_ms[sel], r.step_error_m[sel] * 1e6, color='tab:green', linestyle='--',
                drawstyle='steps-post', label=f'g_s e_us(τ - τ_s): {r.g_s_a:.4f} A at '
                f'{r.tau_s * 1e3:.4g} ms, e_us of {model}')
        ax.plot(tau_ms[sel], r.e_p_mirrored_m[sel] * 1e6, drawstyle='steps-post',
                **dict(STYLES['proposed'], label='e_p = e_c + g_s e_us(τ - τ_s): predicted, eq. (4)'))
        ax.axhline(0.0, color='0.6', linewidth=0.8)
        ax.axhline(-r.e_q_m * 1e6, color='0.6', linewidth=0.8, linestyle=':')
        ax.annotate('-e_q', (tau_ms[sel][-1], -r.e_q_m * 1e6), fontsize=8, color='0.4',
                    ha='right', va='bottom')
        top = ax.get_ylim()[1]
        marks = (('τ_q', r.tau_q_s, ':', 'right'), ('τ_i', r.tau_i_s, '--', 'left'),
                 ('τ_s', r.tau_s, '-', 'left'))
        for name, value, style, side in marks:
            ax.axvline(value * 1e3, color='0.45', linewidth=0.8, linestyle=style)
            ax.annotate(f' {name} ', (value * 1e3, top), fontsize=8, color='0.3',
                        ha=side, va='top')
        if np.isfinite(r.lobe_end_s):
            ax.axvspan(r.tau_i_s * 1e3, r.lobe_end_s * 1e3, color='tab:orange', alpha=0.08,
                       label=f'inverse lobe: eq. (10) over τ_i..{r.lobe_end_s * 1e3:.4g} ms')
        names = ' and '.join(direction_label(d) + ('' if d < 0 else ' (mirrored)')
                             for d in sorted(directions))
        ax.set_title(title or f'Tuned step, reversal {names} ({r.n_reversals} window(s) averaged)\n'
                     f'τ_q = {r.tau_q_s * 1e3:.4g} ms, e_q = {r.e_q_m * 1e6:.4g} µm, '
                     f'τ_i = {r.tau_i_s * 1e3:.4g} ms, τ_s = {r.tau_s * 1e3:.4g} ms, '
                     f'g_s = {r.g_s_a:.4f} A ({r.eq10} form of eq. (10))', fontsize=10)
        ax.set_ylabel('tracking error, paper frame [µm]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='center right', fontsize=8)
    axes[-1, 0].set_xlabel('time after the reversal of the reference τ [ms]')
    return _save(fig, path)
