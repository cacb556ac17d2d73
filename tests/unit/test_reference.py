"""The cosine reference of Fig. 6(a) and its reversals."""

import math

import pytest

from qg_common.scenario import load_scenario
from qg_controller.reference import CosineReference, ReferenceSpecError, Reversal, from_scenario


@pytest.fixture(scope='module')
def ref():
    return from_scenario(load_scenario())


def test_paper_reference(ref):
    assert ref.amplitude_m == 5e-3 and ref.frequency_hz == 1.0 and ref.cycles == 2
    assert ref.duration_s == 2.0
    for t in (0.1, 0.25, 0.5, 0.77, 1.3):
        assert ref.position_m(t) == pytest.approx(5e-3 * (1 - math.cos(2 * math.pi * t)), abs=1e-18)


def test_reversals_of_two_cycles(ref):
    revs = ref.reversals()
    assert [r.time_s for r in revs] == [0.5, 1.0, 1.5]
    assert [r.direction for r in revs] == [-1, +1, -1]
    assert [r.position_m for r in revs] == [10e-3, 0.0, 10e-3]
    assert not any(r.is_start for r in revs)


def test_direction_is_sign_of_velocity_after(ref):
    for rev in ref.reversals():
        assert ref.velocity_mps(rev.time_s) == pytest.approx(0.0, abs=1e-15)
        assert math.copysign(1, ref.velocity_mps(rev.time_s + 1e-3)) == rev.direction
        assert math.copysign(1, ref.velocity_mps(rev.time_s - 1e-3)) == -rev.direction


def test_last_reversal(ref):
    start = ref.last_reversal(0.0)
    assert start == Reversal(0.0, 0.0, +1, is_start=True)
    assert ref.last_reversal(0.499) is start
    Ts = 1e-3
    assert ref.last_reversal(500 * Ts).time_s == 0.5          # exactly on the sample grid
    assert ref.last_reversal(999 * Ts).time_s == 0.5
    assert ref.last_reversal(1000 * Ts).direction == +1
    assert ref.last_reversal(1500 * Ts).direction == -1
    assert ref.last_reversal(1.999).time_s == 1.5
    assert ref.last_reversal(5.0).time_s == 1.5               # held after the end
    assert ref.last_reversal(-1.0) is start
    # O(1) lookup agrees with a linear search on the whole grid.
    revs = ref.reversals()
    for k in range(0, 2500, 7):
        t = k * Ts
        expected = [r for r in revs if r.time_s <= t + 1e-9]
        assert ref.last_reversal(t) == (expected[-1] if expected else start)


def test_derivatives_and_hold_after_the_end(ref):
    h = 1e-6
    for t in (0.1, 0.49, 0.5, 1.23):
        v = (ref.position_m(t + h) - ref.position_m(t - h)) / (2 * h)
        a = (ref.velocity_mps(t + h) - ref.velocity_mps(t - h)) / (2 * h)
        assert ref.velocity_mps(t) == pytest.approx(v, rel=1e-6, abs=1e-12)
        assert ref.acceleration_mps2(t) == pytest.approx(a, rel=1e-6, abs=1e-9)
    for t in (2.0, 2.5, 10.0, -0.1):
        assert ref.position_m(t) == 0.0 and ref.velocity_mps(t) == 0.0
        assert ref.acceleration_mps2(t) == 0.0
    # position and velocity are continuous at the end
    assert ref.position_m(2.0 - 1e-9) == pytest.approx(0.0, abs=1e-18)
    assert abs(ref.velocity_mps(2.0 - 1e-9)) < 1e-9      # A w^2 * 1 ns


def test_one_cycle_and_bad_parameters():
    ref = CosineReference(1e-3, 2.0, 1)
    assert [(r.time_s, r.direction) for r in ref.reversals()] == [(0.25, -1)]
    assert ref.duration_s == 0.5
    for args in ((0.0, 1.0, 1), (1e-3, -1.0, 1), (1e-3, 1.0, 0), (1e-3, 1.0, 1.5),
                 (float('nan'), 1.0, 1)):
        with pytest.raises(ReferenceSpecError):
            CosineReference(*args)
