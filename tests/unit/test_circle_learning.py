"""The circle's learned correction over the reversal acceleration (qg_stack.circle_learning)."""

from __future__ import annotations

import numpy as np

from qg_controller.learned_correction import LearnedCorrection
from qg_stack.circle_learning import interpolated, mirrored_where_missing

TS = 1e-3


def test_the_correction_is_linear_in_the_acceleration_between_points_and_held_beyond():
    low = LearnedCorrection.from_arrays(TS, {1: np.array([1.0, 2.0, 3.0]), -1: np.array([4.0])})
    high = LearnedCorrection.from_arrays(TS, {1: np.array([3.0, 6.0]), -1: np.array([8.0])})
    points = {0.1: low, 0.3: high}
    middle = interpolated(points, 0.15)              # a quarter of the way from 0.1 to 0.3
    assert np.allclose(middle.waveform(1), [1.5, 3.0, 2.25])  # the shorter one is 0 after its end
    assert np.allclose(middle.waveform(-1), [5.0])
    assert np.allclose(interpolated(points, 0.05).waveform(1), low.waveform(1))
    assert np.allclose(interpolated(points, 1.0).waveform(1), [3.0, 6.0, 0.0])
    assert np.allclose(interpolated(points, 0.3).waveform(-1), [8.0])
    assert interpolated(points, 0.2).sample_period_s == TS


def test_a_direction_never_seen_takes_the_other_ones_waveform():
    one = LearnedCorrection.from_arrays(TS, {1: np.array([0.1, 0.2])})
    both = mirrored_where_missing(one)
    assert np.array_equal(both.waveform(-1), [0.1, 0.2])
    assert np.array_equal(both.waveform(1), [0.1, 0.2])
    assert mirrored_where_missing(LearnedCorrection.from_arrays(TS, {})).peak_a() == 0.0
