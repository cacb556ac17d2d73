"""Statistics of the bench's samples (stdlib only): percentiles, intervals, slopes."""

from __future__ import annotations

import statistics
from typing import Sequence, Tuple

__all__ = ['percentile', 'interval_stats_ms', 'linear_slope']


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100), linear between closest ranks; NaN when empty."""
    if not values:
        return float('nan')
    data = sorted(values)
    if len(data) == 1:
        return float(data[0])
    pos = (len(data) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(data) - 1)
    return float(data[lo] + (data[hi] - data[lo]) * (pos - lo))


def interval_stats_ms(stamps_ns: Sequence[int]) -> dict:
    """Median, p99, max, mean of the intervals between consecutive stamps [ms]."""
    intervals = [(b - a) * 1e-6 for a, b in zip(stamps_ns, stamps_ns[1:])]
    if not intervals:
        return {'n': 0}
    return {'n': len(intervals), 'median_ms': statistics.median(intervals),
            'p99_ms': percentile(intervals, 99.0), 'p999_ms': percentile(intervals, 99.9),
            'max_ms': max(intervals), 'mean_ms': statistics.fmean(intervals),
            'over_2ms': sum(1 for x in intervals if x > 2.0),
            'over_5ms': sum(1 for x in intervals if x > 5.0)}


def linear_slope(points: Sequence[Tuple[float, float]]) -> float:
    """Least-squares slope dy/dx of (x, y) points; NaN with fewer than two."""
    if len(points) < 2:
        return float('nan')
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx == 0.0:
        return float('nan')
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
