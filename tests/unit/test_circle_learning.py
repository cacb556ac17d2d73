"""The circle's learned correction over the reversal acceleration (qg_stack.circle_learning)."""

from __future__ import annotations

import numpy as np

from qg_controller.learned_correction import LearnedCorrection
from qg_stack.circle_learning import interpolated, mirrored_where_missing

TS = 1e-3


def test_the_correction_is_weighed_linearly_in_the_acceleration_in_the_pre_rollings_time():
    """Each of the two nearest learned waveforms read at tau sqrt(a_i / a) (the same
    displacement a tau^2 / 2 after the reversal), weighed linearly in a; the nearest alone
    beyond the ends; a waveform is 0 after its end."""
    low = LearnedCorrection.from_arrays(TS, {1: np.array([1.0, 2.0, 3.0]), -1: np.array([4.0])})
    high = LearnedCorrection.from_arrays(TS, {1: np.array([3.0, 6.0]), -1: np.array([8.0])})
    points = {0.1: low, 0.4: high}
    same = interpolated(points, 0.4)
    assert np.allclose(same.waveform(1), [3.0, 6.0]) and np.allclose(same.waveform(-1), [8.0])
    # At a = 0.1 the other one's is read at tau * 2 (= sqrt(0.4 / 0.1)): as learned.
    assert np.allclose(interpolated(points, 0.1).waveform(1), [1.0, 2.0, 3.0])
    # At a = 0.2, a third of the way: low read at tau sqrt(2), high at tau sqrt(1/2).
    middle = interpolated(points, 0.2).waveform(1)
    tau = np.arange(middle.size)
    low_read = np.where(tau * np.sqrt(2) <= 2, np.interp(tau * np.sqrt(2), [0, 1, 2], [1, 2, 3]), 0)
    high_read = np.where(tau * np.sqrt(0.5) <= 1, np.interp(tau * np.sqrt(0.5), [0, 1], [3, 6]), 0)
    assert middle.size == 2             # low's last sample read at tau = 2 / sqrt(2): 2 samples
    assert np.allclose(middle, 2 / 3 * low_read + 1 / 3 * high_read)
    # Beyond the ends, the nearest one alone, read in its own pre-rolling time.
    slow = interpolated(points, 0.025).waveform(1)          # tau * sqrt(0.025 / 0.1) = tau / 2
    assert np.allclose(slow, np.interp(np.arange(slow.size) / 2, [0, 1, 2], [1, 2, 3]))
    assert slow.size == 5                                   # its last sample at tau = 4
    assert interpolated(points, 0.2).sample_period_s == TS


def test_a_lobe_keeps_its_shape_where_the_acceleration_moves_it():
    """A lobe at the time where the displacement is d at a_1, and at a_2: the interpolated
    one peaks where that displacement is at a, one peak (not two half ones)."""
    def lobe(a, n=400):
        tau = np.arange(n) * TS
        return np.exp(-0.5 * ((0.5 * a * tau ** 2 - 20e-6) / 8e-6) ** 2)
    points = {0.05: LearnedCorrection.from_arrays(TS, {1: lobe(0.05)}),
              0.2: LearnedCorrection.from_arrays(TS, {1: lobe(0.2)})}
    at = interpolated(points, 0.1).waveform(1)
    expected = lobe(0.1, at.size)
    assert int(np.argmax(at)) == int(np.argmax(expected))
    assert np.max(np.abs(at - expected)) < 0.02


def test_a_direction_never_seen_takes_the_other_ones_waveform():
    one = LearnedCorrection.from_arrays(TS, {1: np.array([0.1, 0.2])})
    both = mirrored_where_missing(one)
    assert np.array_equal(both.waveform(-1), [0.1, 0.2])
    assert np.array_equal(both.waveform(1), [0.1, 0.2])
    assert mirrored_where_missing(LearnedCorrection.from_arrays(TS, {})).peak_a() == 0.0
