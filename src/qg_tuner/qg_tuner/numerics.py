"""Generic numerics of a sampled signal (numpy, scipy; no rclpy): runs of valid samples, a
Savitzky-Golay smoother with its velocity, turning points with a hysteresis, an extremum to a
fraction of a sample, and a local quadratic regression with its standard error."""

from __future__ import annotations

import math
from typing import List, Tuple

import numpy as np
from scipy.signal import savgol_filter

__all__ = ['contiguous_runs', 'smooth', 'turning_points', 'refine_extremum', 'local_quadratic']


def contiguous_runs(valid: np.ndarray) -> List[Tuple[int, int]]:
    """[(start, stop), ...] of the runs of True in ``valid``."""
    padded = np.concatenate(([False], valid, [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def smooth(position: np.ndarray, window: int, order: int,
            period: float) -> Tuple[np.ndarray, np.ndarray]:
    """Smoothed position and velocity at the samples (NaN where a run of recorded samples
    is shorter than the window, and over the half window at each end of a run)."""
    xs = np.full(position.shape, np.nan)
    vs = np.full(position.shape, np.nan)
    for start, stop in contiguous_runs(np.isfinite(position)):
        if stop - start < window:
            continue
        chunk = position[start:stop]
        # Relative to the first sample: the filter's arithmetic is then at the nm scale.
        offset = chunk[0]
        xs[start:stop] = savgol_filter(chunk - offset, window, order) + offset
        vs[start:stop] = savgol_filter(chunk, window, order, deriv=1, delta=period)
        # The filter's edges extrapolate a polynomial: not measured, dropped.
        half = window // 2
        for a in (xs, vs):
            a[start:start + half] = np.nan
            a[stop - half:stop] = np.nan
    return xs, vs


def turning_points(x: np.ndarray, hysteresis: float) -> List[int]:
    """Indices of the extrema of ``x`` (NaN skipped) from which the motion retreats by more
    than ``hysteresis``; the start and end of the data are not extrema."""
    idx = np.flatnonzero(np.isfinite(x))
    if idx.size == 0:
        return []
    points: List[int] = []
    direction = 0
    anchor = idx[0]          # start, or the running extremum
    lo = hi = idx[0]
    for k in idx[1:]:
        v = x[k]
        if direction == 0:
            if v > x[hi]:
                hi = k
            if v < x[lo]:
                lo = k
            if x[hi] - x[lo] > hysteresis:
                # The first move from rest: its start is not a reversal.
                direction = 1 if hi > lo else -1
                anchor = hi if direction > 0 else lo
            continue
        if direction > 0:
            if v >= x[anchor]:
                anchor = k
            elif x[anchor] - v > hysteresis:
                points.append(int(anchor))
                direction, anchor = -1, k
        else:
            if v <= x[anchor]:
                anchor = k
            elif v - x[anchor] > hysteresis:
                points.append(int(anchor))
                direction, anchor = 1, k
    return points


def refine_extremum(x: np.ndarray, k: int) -> Tuple[float, float]:
    """(sub-sample index, value) of the extremum of the parabola through x[k-1 .. k+1]."""
    if k <= 0 or k >= x.size - 1 or not np.isfinite(x[k - 1:k + 2]).all():
        return float(k), float(x[k])
    a, b, c = x[k - 1], x[k], x[k + 1]
    curvature = a - 2.0 * b + c
    if curvature == 0.0:
        return float(k), float(b)
    shift = 0.5 * (a - c) / curvature
    shift = min(max(shift, -0.5), 0.5)
    return k + shift, float(b - 0.25 * (a - c) * shift)


def local_quadratic(x: np.ndarray, y: np.ndarray, grid: np.ndarray, min_samples: int,
                    min_bandwidth: float) -> Tuple[np.ndarray, np.ndarray]:
    """Local quadratic regression of y(x) at each grid point (tricube weights).

    The bandwidth at a point is the distance to its ``min_samples``-th nearest sample, at
    least ``min_bandwidth``. Unbiased for a curve that is quadratic over the bandwidth (the
    steep start of a pre-rolling branch is not flattened, as a bin average would). Returns
    (estimate, standard error) per grid point, NaN where fewer than 4 samples fall inside.
    """
    order = np.argsort(x, kind='stable')
    xs = np.asarray(x, dtype=float)[order]
    ys = np.asarray(y, dtype=float)[order]
    est = np.full(grid.shape, np.nan)
    err = np.full(grid.shape, np.nan)
    n = xs.size
    if n < 4:
        return est, err
    k = min(int(min_samples), n)
    for j, g in enumerate(np.asarray(grid, dtype=float)):
        # The k nearest samples lie among the 2k sorted samples around g.
        centre = int(np.searchsorted(xs, g))
        lo = max(0, min(centre - k, n - 2 * k))
        dist = np.partition(np.abs(xs[lo:lo + 2 * k] - g), k - 1)[k - 1]
        h = max(float(dist) * 1.0001, min_bandwidth)
        a = int(np.searchsorted(xs, g - h, side='left'))
        b = int(np.searchsorted(xs, g + h, side='right'))
        if b - a < 4:
            continue
        u = (xs[a:b] - g) / h
        w = (1.0 - np.abs(u) ** 3) ** 3
        design = np.stack([np.ones_like(u), u, u * u])          # 3 x m
        normal = (design * w) @ design.T
        try:
            inverse = np.linalg.inv(normal)
        except np.linalg.LinAlgError:
            continue
        coef = inverse @ ((design * w) @ ys[a:b])
        resid = ys[a:b] - coef @ design
        dof = max(float(w.sum()) - 3.0, 1.0)
        sigma2 = float(np.sum(w * resid ** 2)) / dof
        sandwich = inverse @ ((design * w * w) @ design.T) @ inverse
        est[j] = coef[0]
        err[j] = math.sqrt(max(sigma2 * float(sandwich[0, 0]), 0.0))
    return est, err
