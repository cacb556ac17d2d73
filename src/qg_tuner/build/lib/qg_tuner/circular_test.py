"""Circular test metrics (ISO 230-4) and a ballbar-style polar plot, from recorded samples.

Definitions (ISO 230-4:2005, "Test code for machine tools - Part 4: Circular tests for
numerically controlled machine tools"):

* radial deviation: the distance of the actual path from the nominal circle's centre minus the
  nominal radius, at each sample (here from the axes' true positions, as a ballbar measures);
* circular deviation G: the radial range of the actual path about the centre of its
  least-squares circle, G = max rho - min rho, rho the distance of each sample from that centre.
  The centre used is the least-squares circle's, fitted to the samples of the constant-feed part
  (lead-in and lead-out left out, as the standard asks) by minimising the sum of squared
  geometric distances sum (rho_i - R_fit)^2 (Gauss-Newton from the algebraic fit; both give
  the same centre to well below a nanometre here). G about the nominal centre is reported too:
  it is the radial-deviation range;
* per reversal of each axis, on that axis' own error e = r - x: the quadrant glitch
  and the inverse response of ``qg_tuner.evaluation`` (the same definitions as the tuner), from
  the windows that lie wholly in the constant-feed part.

The plot (``polar_figure``) is drawn as a ballbar report draws it: the nominal circle, the
radial deviation magnified about it (rings every division, in micrometres), quadrant marks at
0, 90, 180 and 270 deg naming the axis that reverses there. Matplotlib without a display.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np

from qg_recording.axis_recording import AxisRecording

from .acceleration_table import samples_since_reversal
from .cases import STYLES
from .errors import TuningError
from .evaluation import DEFAULT_WINDOW_S, ReversalMetrics, reversal_metrics

__all__ = ['LeastSquaresCircle', 'least_squares_circle', 'CircularDeviation',
           'circular_deviation', 'axis_reversal_metrics', 'polar_figure',
           'reversal_error_figure']



@dataclass(frozen=True)
class LeastSquaresCircle:
    """Centre (centre_x_m, centre_y_m) [m], radius_m [m], Gauss-Newton iterations used."""

    centre_x_m: float
    centre_y_m: float
    radius_m: float
    iterations: int


def least_squares_circle(x: np.ndarray, y: np.ndarray, *, tolerance_m: float = 1e-15,
                         max_iterations: int = 50) -> LeastSquaresCircle:
    """The circle minimising sum (|p_i - c| - R)^2 over the points (x_i, y_i) [m].

    Start: the algebraic (Kasa) fit, linear in (c, R^2 - |c|^2); then Gauss-Newton on the
    geometric distances until the centre moves less than tolerance_m. TuningError for fewer
    than three points or collinear ones.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if x.size != y.size or x.size < 3 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise TuningError('a least-squares circle needs at least three finite points')
    # Work about the mean: better conditioned (the points are metres off, deviations nanometres).
    mx, my = float(x.mean()), float(y.mean())
    u, v = x - mx, y - my
    a = np.column_stack([u, v, np.ones_like(u)])
    sol, *_ = np.linalg.lstsq(a, u * u + v * v, rcond=None)
    cu, cv = 0.5 * sol[0], 0.5 * sol[1]
    if not np.isfinite(cu) or not np.isfinite(cv):
        raise TuningError('the points are collinear: no circle')
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        du, dv = u - cu, v - cv
        rho = np.hypot(du, dv)
        if np.any(rho == 0.0):
            raise TuningError('a point lies at the fitted centre')
        radius = float(rho.mean())
        # residual rho_i - R; d rho_i / d c = -(p_i - c) / rho_i; R eliminated (its optimum is
        # the mean of rho for any centre)
        ju, jv = -du / rho, -dv / rho
        jac = np.column_stack([ju - ju.mean(), jv - jv.mean()])
        step, *_ = np.linalg.lstsq(jac, -(rho - radius), rcond=None)
        cu, cv = cu + float(step[0]), cv + float(step[1])
        if math.hypot(float(step[0]), float(step[1])) < tolerance_m:
            break
    rho = np.hypot(u - cu, v - cv)
    return LeastSquaresCircle(mx + cu, my + cv, float(rho.mean()), iterations)


@dataclass(frozen=True)
class CircularDeviation:
    """G [m] about the least-squares centre (circle), and the radial deviation about the
    nominal circle: its range G_nominal_m, minimum and maximum [m]."""

    circular_deviation_m: float
    circle: LeastSquaresCircle
    nominal_range_m: float
    radial_min_m: float
    radial_max_m: float


def circular_deviation(x: np.ndarray, y: np.ndarray, nominal_radius_m: float,
                       nominal_centre_m: Tuple[float, float] = (0.0, 0.0)) -> CircularDeviation:
    """ISO 230-4 circular deviation G of the actual path (x_i, y_i) [m] (module docstring)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    circle = least_squares_circle(x, y)
    rho = np.hypot(x - circle.centre_x_m, y - circle.centre_y_m)
    radial = np.hypot(x - nominal_centre_m[0], y - nominal_centre_m[1]) - nominal_radius_m
    return CircularDeviation(float(rho.max() - rho.min()), circle, float(np.ptp(radial)),
                             float(radial.min()), float(radial.max()))


def axis_reversal_metrics(recording: AxisRecording, sample_period_s: float, *,
                          constant_feed_s: Tuple[float, float],
                          window_s: float = DEFAULT_WINDOW_S) -> List[ReversalMetrics]:
    """Glitch and inverse response of each reversal of one axis whose window [t_rev, t_rev +
    window_s] lies in the constant-feed part constant_feed_s = (start, end) [s].

    recording: one axis with the controller's bookkeeping. The windows are cut on the samples
    since each reversal (qg_tuner.acceleration_table.samples_since_reversal), so a reversal
    between samples is measured from the first sample after it; t_s of each result is that
    sample's time.
    """
    grid = samples_since_reversal(recording.time_since_reversal_s, recording.reversal_direction,
                                  sample_period_s)
    metrics = reversal_metrics(replace(recording, time_since_reversal_s=grid), sample_period_s,
                               window_s=window_s)
    start, end = constant_feed_s
    half = 0.5 * sample_period_s
    return [m for m in metrics if m.t_s >= start - half and m.t_s + window_s <= end + half]


# -- figures ---------------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _division_um(span_um: float) -> float:
    """A round division (1, 2, 5 x 10^k um) giving about 4 divisions over span_um."""
    raw = max(span_um, 1e-6) / 4.0
    power = 10.0 ** math.floor(math.log10(raw))
    for step in (1.0, 2.0, 5.0, 10.0):
        if raw <= step * power:
            return step * power
    return 10.0 * power


def _polar_panel(ax, traces: Dict[str, Tuple[np.ndarray, np.ndarray]], title: str,
                 direction: str, axis_names: Tuple[str, str] = ('X', 'Y')) -> None:
    """One ballbar plot: traces name -> (theta [rad], radial deviation [m])."""
    values = np.concatenate([dev for _, dev in traces.values()]) * 1e6
    div = _division_um(2.0 * float(np.max(np.abs(values))) if values.size else 1.0)
    rings = int(math.ceil(float(np.max(np.abs(values))) / div)) if values.size else 1
    rings = max(rings, 1)
    outer = rings * div
    base = 1.5 * outer            # the nominal circle's radius on the plot, in um of deviation
    phi = np.linspace(0.0, 2.0 * math.pi, 721)
    for ring in range(-rings, rings + 1):
        rr = base + ring * div
        ax.plot(rr * np.cos(phi), rr * np.sin(phi), color='black' if ring == 0 else '0.85',
                linewidth=1.2 if ring == 0 else 0.6, zorder=1)
        if ring:
            ax.text(rr * math.cos(math.radians(60)), rr * math.sin(math.radians(60)),
                    f'{ring * div:+g}', fontsize=6, color='0.5', ha='center', va='center')
    for name, (theta, dev) in traces.items():
        rr = base + dev * 1e6
        style = dict(STYLES.get(name, dict(label=name)))
        style['linestyle'] = '-'
        ax.plot(rr * np.cos(theta), rr * np.sin(theta), zorder=3, **style)
    reach = base + outer
    for angle, label in ((0, f'0° {axis_names[0]} reverses'), (90, f'90° {axis_names[1]}'),
                         (180, f'180° {axis_names[0]}'), (270, f'270° {axis_names[1]}')):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        ax.plot([(base - outer) * c, reach * 1.04 * c], [(base - outer) * s, reach * 1.04 * s],
                color='0.4', linewidth=0.8, zorder=2)
        ax.text(reach * 1.12 * c, reach * 1.12 * s, label, fontsize=7, ha='center',
                va='center', rotation=0)
    arrow = '↺ ccw' if direction == 'ccw' else '↻ cw'
    ax.set_title(f'{title}\n{arrow}; reference circle black, rings every {div:g} µm '
                 f'(outward +)', fontsize=8)
    ax.set_aspect('equal')
    ax.set_xlim(-1.3 * reach, 1.3 * reach)
    ax.set_ylim(-1.3 * reach, 1.3 * reach)
    ax.axis('off')


def polar_figure(panels: Sequence[Tuple[str, str, Dict[str, Tuple[np.ndarray, np.ndarray]]]],
                 path: Path, suptitle: str = '', columns: int = 2) -> Path:
    """Ballbar polar plots: panels of (title, 'ccw' | 'cw', {case: (theta, radial dev [m])})."""
    plt = _plt()
    rows = int(math.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 5.4 * rows), squeeze=False)
    for ax, (title, direction, traces) in zip(axes.flat, panels):
        _polar_panel(ax, traces, title, direction)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis('off')
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc='lower center', ncol=min(4, len(labels)), fontsize=8)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def reversal_error_figure(panels: Sequence[Tuple[str, Dict[str, Tuple[np.ndarray, np.ndarray]]]],
                          path: Path, suptitle: str = '', columns: int = 2,
                          zoom_without: Sequence[str] = ('none',)) -> Path:
    """The error around reversals: panels of (title, {case: (tau [s], e [m])}); the y range
    is that of the cases not in zoom_without (the uncompensated glitch is ~50x larger)."""
    plt = _plt()
    rows = int(math.ceil(len(panels) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(6.0 * columns, 3.6 * rows), squeeze=False)
    for ax, (title, traces) in zip(axes.flat, panels):
        zoom = 0.0
        for name, (tau, e) in traces.items():
            ax.plot(tau * 1e3, e * 1e6, drawstyle='steps-post',
                    **STYLES.get(name, dict(label=name)))
            if name not in zoom_without and e.size:
                zoom = max(zoom, float(np.max(np.abs(e))) * 1e6)
        if zoom > 0.0:
            ax.set_ylim(-1.25 * zoom, 1.25 * zoom)
        ax.axhline(0.0, color='0.6', linewidth=0.8)
        ax.axvline(0.0, color='0.6', linewidth=0.8, linestyle='--')
        ax.grid(True, alpha=0.3)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel('time after the reversal τ [ms]')
        ax.set_ylabel('axis error e = r - x [µm]')
    for ax in list(axes.flat)[len(panels):]:
        ax.axis('off')
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=min(4, len(labels)), fontsize=8)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
