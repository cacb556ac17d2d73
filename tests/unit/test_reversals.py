"""Reversals found from the reference, and samples put on a grid from their times."""

from __future__ import annotations

import numpy as np
import pytest

from qg_recording.axis_recording import AxisRecording, TraceError, on_grid
from qg_tuner.reversals import Reversal, cross_check, find_reversals

TS = 1e-3


def cosine(n=2000, ts=TS, amplitude=5e-3):
    t = np.arange(n) * ts
    return t, amplitude * (1.0 - np.cos(2.0 * np.pi * t))


def test_the_papers_reference():
    _, r = cosine()
    scan = find_reversals(r, resolution_m=1e-9)
    assert scan.reversals == (Reversal(500, -1), Reversal(1000, 1), Reversal(1500, -1))
    assert scan.start_index == 0 and scan.first_direction == 1
    # the end of motion (r held at 0 after the last cycle) is no reversal
    held = np.concatenate([r, np.zeros(300)])
    assert find_reversals(held).reversals == scan.reversals


def test_rounded_dwelling_and_shifted_references():
    _, r = cosine()
    assert find_reversals(np.round(r / 1e-7) * 1e-7).reversals == find_reversals(r).reversals
    # a dwell of 30 samples at the top: tau = 0 at the last sample of the dwell
    dwell = np.concatenate([np.full(50, r[0]), r[:500], np.full(30, r[500]), r[500:]])
    scan = find_reversals(dwell)
    assert scan.start_index == 50
    assert [rev.index for rev in scan.reversals] == [580, 1080, 1580]
    # a recording that starts in the middle of the motion, with an offset and the other sign
    part = -(r[250:] + 0.1)
    scan = find_reversals(part)
    assert scan.start_index == 0 and scan.first_direction == -1
    assert scan.reversals == (Reversal(250, 1), Reversal(750, -1), Reversal(1250, 1))


def test_a_stop_and_a_restart_the_same_way_is_no_reversal():
    ramp = np.concatenate([np.linspace(0, 1e-3, 200), np.full(100, 1e-3), np.linspace(1e-3, 2e-3, 200)])
    assert find_reversals(ramp).reversals == ()


def test_dither_below_the_hysteresis_is_no_reversal():
    _, r = cosine()
    noisy = r + np.random.default_rng(0).normal(0.0, 0.5e-9, r.size)
    scan = find_reversals(noisy, hysteresis_m=20e-9)
    assert [rev.index for rev in scan.reversals] == [500, 1000, 1500]


def test_a_long_gap_splits_the_search():
    _, r = cosine()
    valid = np.ones(r.size, dtype=bool)
    valid[990:1010] = False
    scan = find_reversals(np.where(valid, r, np.nan), valid)
    assert [rev.index for rev in scan.reversals] == [500, 1500]
    assert scan.segments == ((0, 990), (1010, 2000))


def test_cross_check_with_the_bookkeeping():
    _, r = cosine()
    scan = find_reversals(r)
    tau = np.zeros(r.size)
    direction = np.zeros(r.size, dtype=np.int8)
    for start, end, d in ((0, 500, 1), (500, 1000, -1), (1000, 1500, 1), (1500, 2000, -1)):
        tau[start:end] = np.arange(end - start) * TS
        direction[start:end] = d
    assert cross_check(scan, tau, direction, TS, lambda k: f'{k}') == []
    late = tau.copy()
    late[1000:1003] = late[997:1000][-1] + np.arange(1, 4) * TS
    late[1003:1500] = np.arange(497) * TS
    warnings = cross_check(scan, late, direction, TS, lambda k: f'k={k}')
    assert len(warnings) == 1 and 'k=1000' in warnings[0] and 'k=1003' in warnings[0]


# -- the grid ---------------------------------------------------------------------------------

def trace(t, r=None, e=None):
    r = np.zeros(t.size) if r is None else r
    return AxisRecording(t_s=t, reference_m=r, error_m=np.zeros(t.size) if e is None else e,
                     source='test')


def test_period_from_stamps_with_an_offset_and_jitter():
    t = 1.7e9 + np.arange(3000) * 1e-3
    jitter = np.random.default_rng(1).normal(0.0, 20e-6, t.size)
    grid = on_grid(trace(t - t[0] + jitter), expected_period_s=1e-3)
    assert grid.sample_period_s == 1e-3 and len(grid) == 3000 and grid.valid.all()
    grid = on_grid(trace(np.arange(3000) * 0.5e-3), expected_period_s=1e-3)
    assert grid.sample_period_s == pytest.approx(0.5e-3, rel=1e-12)


def test_repeats_gaps_and_fills():
    t, r = cosine()
    keep = np.ones(t.size, dtype=bool)
    keep[[500, 1200, 1201]] = False
    keep[1600:1620] = False
    t2 = np.concatenate([t[keep], t[[10]]])           # one repeated sample
    r2 = np.concatenate([r[keep], r[[10]]])
    grid = on_grid(trace(t2, r2), expected_period_s=TS)
    assert grid.n_repeated == 1 and grid.n_filled == 3 and grid.n_long_gaps == 1
    assert grid.filled_at_s == pytest.approx((0.5, 1.2, 1.201))
    assert not grid.valid[1600:1620].any() and grid.valid[:1600].all()
    # the cubic fill puts the reversal sample back where it was
    assert grid.reference_m[500] == pytest.approx(r[500], abs=1e-11)
    assert find_reversals(grid.reference_m, grid.valid).reversals[0] == Reversal(500, -1)


def test_irregular_times_and_too_few_samples_are_errors():
    rng = np.random.default_rng(2)
    with pytest.raises(TraceError, match='not on a regular grid'):
        on_grid(trace(np.sort(rng.uniform(0.0, 1.0, 500))))
    with pytest.raises(TraceError, match='too few samples'):
        on_grid(trace(np.arange(5) * TS))
    with pytest.raises(TraceError, match='do not advance'):
        on_grid(trace(np.zeros(100)))
    bad = trace(np.arange(100) * TS, e=np.where(np.arange(100) == 7, np.nan, 0.0))
    with pytest.raises(TraceError, match='NaN'):
        on_grid(bad)


def test_receive_times_are_taken_as_consecutive():
    bursts = np.repeat(np.arange(100) * 10e-3, 10)        # 10 messages per 10 ms burst
    grid = on_grid(trace(bursts), consecutive=True)
    assert len(grid) == 1000 and grid.sample_period_s == pytest.approx(0.99 / 999)
    grid = on_grid(trace(bursts), sample_period_s=1e-3)
    assert grid.sample_period_s == 1e-3
