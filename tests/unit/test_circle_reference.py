"""The circular reference (one axis of an ISO 230-4 circle), its scenario schema, and the default
cosine reference left bit for bit as it was."""

import copy
import hashlib
import math
import os

import numpy as np
import pytest
from circle_support import circle_mapping, frictionless_circle

from qg_common.errors import ScenarioError
from qg_common.scenario import (
    CircleReferenceParams,
    load_scenario,
    scenario_directory,
    scenario_from_mapping,
)
from qg_controller.feedforward import MultirateFeedforward
from qg_controller.reference import (
    CirclePath,
    CircleReference,
    CosineReference,
    ReferenceSpecError,
    from_scenario,
)
from qg_stack.circle import load_circle_scenarios, simulate_circle
from qg_stack.closed_loop import simulate

R, FEED = 25e-3, 3.0          # m, m/min: v = 50 mm/s, a = 0.1 m/s^2
TS = 1e-3


def paths():
    return [CirclePath(R, FEED, d, 2, 0.2, 0.15) for d in ('ccw', 'cw')]


@pytest.mark.parametrize('path', paths(), ids=['ccw', 'cw'])
def test_both_axes_lie_on_the_circle_at_every_sample(path):
    x, y = CircleReference(path, 'x'), CircleReference(path, 'y')
    cx, cy = path.centre_m
    t = np.arange(int(path.duration_s / TS) + 50) * TS
    radius = np.array([math.hypot(x.position_m(v) - cx, y.position_m(v) - cy) for v in t])
    assert np.max(np.abs(radius - R)) < 1e-15
    # from rest at the start point, back at rest there at the end
    for ref in (x, y):
        assert ref.position_m(0.0) == 0.0 and ref.velocity_mps(0.0) == 0.0
        assert ref.acceleration_mps2(0.0) == 0.0
        assert abs(ref.position_m(path.duration_s - 1e-9)) < 1e-15
        assert ref.position_m(path.duration_s + 1.0) == 0.0 and ref.velocity_mps(1e3) == 0.0
        assert ref.velocity_mps(1e-4) > 0.0          # both axes leave in + from rest
    # at constant feed the path speed is F / 60
    for v in np.linspace(path.constant_feed_start_s, path.constant_feed_end_s, 17):
        assert math.hypot(x.velocity_mps(v), y.velocity_mps(v)) == pytest.approx(FEED / 60, rel=1e-12)


@pytest.mark.parametrize('path', paths(), ids=['ccw', 'cw'])
def test_reversals_at_the_quadrant_points_exact(path):
    quadrant = {'x': (0.0, 180.0), 'y': (90.0, 270.0)}
    a = (FEED / 60) ** 2 / R
    for axis in ('x', 'y'):
        ref = CircleReference(path, axis)
        revs = ref.reversals()
        assert len(revs) == 2 * path.turns
        assert [r.direction for r in revs] == [-1, +1] * path.turns
        for rev in revs:
            angle = math.degrees(path.theta(rev.time_s)) % 360.0
            expected = quadrant[axis][0] if rev.direction < 0 else quadrant[axis][1]
            assert min(abs(angle - expected), 360 - abs(angle - expected)) < 1e-9
            assert path.constant_feed_start_s < rev.time_s < path.constant_feed_end_s
            assert abs(ref.velocity_mps(rev.time_s)) < 1e-15
            assert math.copysign(1, ref.velocity_mps(rev.time_s + 1e-4)) == rev.direction
            assert math.copysign(1, ref.velocity_mps(rev.time_s - 1e-4)) == -rev.direction
            assert rev.position_m == pytest.approx(ref.position_m(rev.time_s), abs=1e-17)
            assert abs(ref.acceleration_mps2(rev.time_s)) == pytest.approx(a, rel=1e-12)
            assert ref.reversal_acceleration_mps2(rev) == pytest.approx(a, rel=1e-15)
        assert ref.reversal_acceleration_mps2(ref.start) == ref.reversal_acceleration_mps2(revs[0])
        # the quadrant times from the closed form: a quarter turn apart between the axes
        assert revs[1].time_s - revs[0].time_s == pytest.approx(math.pi / path.angular_speed_rad_s)


def test_last_reversal_agrees_with_a_linear_search():
    path = paths()[0]
    for axis in ('x', 'y'):
        ref = CircleReference(path, axis)
        revs = ref.reversals()
        assert ref.last_reversal(-1.0) is ref.start and ref.last_reversal(0.0).is_start
        for k in range(0, int(path.duration_s / TS) + 500, 3):
            t = k * TS
            expected = [r for r in revs if r.time_s <= t + 1e-9]
            assert ref.last_reversal(t) == (expected[-1] if expected else ref.start)
        assert ref.last_reversal(revs[2].time_s) == revs[2]        # at the exact time


def test_derivatives_and_a_smooth_lead_in():
    path = CirclePath(R, FEED, 'ccw', 1, 0.2, 0.2)
    h = 1e-6
    for axis in ('x', 'y'):
        ref = CircleReference(path, axis)
        for t in (1e-3, 0.1, 0.1999, 0.2001, 0.9, path.duration_s - 0.1, path.duration_s - 1e-3):
            v = (ref.position_m(t + h) - ref.position_m(t - h)) / (2 * h)
            acc = (ref.velocity_mps(t + h) - ref.velocity_mps(t - h)) / (2 * h)
            assert ref.velocity_mps(t) == pytest.approx(v, rel=1e-6, abs=1e-12)
            assert ref.acceleration_mps2(t) == pytest.approx(acc, rel=1e-5, abs=1e-9)
        # the tangential acceleration is continuous at the ends of the ramps (raised cosine)
        for t in (path.lead_in_s, path.constant_feed_end_s):
            assert ref.acceleration_mps2(t - 1e-9) == pytest.approx(ref.acceleration_mps2(t + 1e-9),
                                                                   abs=1e-6)


def test_bad_circles_are_refused():
    for args in ((0.0, 3.0, 'ccw', 1, 0.2, 0.2), (R, -1.0, 'ccw', 1, 0.2, 0.2),
                 (R, 3.0, 'up', 1, 0.2, 0.2), (R, 3.0, 'ccw', 0, 0.2, 0.2),
                 (R, 3.0, 'ccw', 1, 0.0, 0.2), (R, 3.0, 'ccw', 1, 0.2, float('nan')),
                 (R, 3.0, 'ccw', 1, 1.0, 0.2)):           # a 57 deg lead-in arc
        with pytest.raises(ReferenceSpecError):
            CirclePath(*args)
    with pytest.raises(ReferenceSpecError):
        CircleReference(paths()[0], 'z')


def test_the_feedforward_tracks_the_circle_without_friction():
    """Radius error of the closed loop below 1 nm at every sample (1 nm encoder), and at the
    picometre level without quantization: the multirate feedforward works for the circle."""
    for direction in ('ccw', 'cw'):
        run = simulate_circle(frictionless_circle(direction=direction, feed_m_per_min=4.0), 'none')
        assert np.max(np.abs(run.radial_deviation_m)) < 1e-9
    run = simulate_circle(frictionless_circle(encoder_resolution_m=1e-15), 'none')
    assert np.max(np.abs(run.radial_deviation_m)) < 1e-11
    # the feedforward reaches the reference state at every frame boundary
    scenario = frictionless_circle().x
    ff = MultirateFeedforward(scenario.nominal_model, TS, from_scenario(scenario))
    ref = ff.reference
    for frame in (0, 50, 333, 1200):
        x = np.array([ref.position_m(2 * frame * TS), ref.velocity_mps(2 * frame * TS)])
        u0, u1 = ff.frame_currents_a(frame)
        x = ff.A_d @ (ff.A_d @ x + ff.B_d[:, 0] * u0) + ff.B_d[:, 0] * u1
        t1 = 2 * (frame + 1) * TS
        assert x[0] == pytest.approx(ref.position_m(t1), abs=1e-15)
        assert x[1] == pytest.approx(ref.velocity_mps(t1), abs=1e-12)


# -- the scenario schema -------------------------------------------------------------------

def with_reference(**changes):
    """circle_x.yaml with reference keys changed (None: removed)."""
    data = copy.deepcopy(circle_mapping('x'))
    for key, value in changes.items():
        if value is None:
            data['reference'].pop(key, None)
        else:
            data['reference'][key] = value
    return data


def test_bundled_circle_scenarios():
    pair = load_circle_scenarios()
    for axis in ('x', 'y'):
        ref = pair.axis(axis).reference
        assert isinstance(ref, CircleReferenceParams) and ref.shape == 'circle'
        assert ref.axis == axis and ref.direction == 'ccw' and ref.turns == 2
        built = from_scenario(pair.axis(axis))
        assert isinstance(built, CircleReference) and built.duration_s == ref.duration_s
    assert pair.y.nominal_model.inertia_kgm2 > pair.x.nominal_model.inertia_kgm2
    assert load_scenario().reference.shape == 'cosine'
    cw = pair.with_circle(direction='cw', feed_m_per_min=2.0)
    assert cw.x.reference.direction == cw.y.reference.direction == 'cw'


@pytest.mark.parametrize('changes,words', [
    (dict(shape='square'), '"shape" must be one of cosine, circle'),
    (dict(radius_mm=25.0), 'unknown key "radius_mm" (did you mean "radius_m"?'),
    (dict(amplitude_m=5e-3), 'unknown key "amplitude_m"'),
    (dict(direction='clockwise'), '"direction" must be one of ccw, cw'),
    (dict(axis='z'), '"axis" must be one of x, y'),
    (dict(axis=None), 'missing "axis"'),
    (dict(feed_m_per_min=3000.0), 'the feed is in m/min'),
    (dict(radius_m=-1.0), '"radius_m" must be > 0'),
    (dict(radius_m=50.0), '"radius_m" must be within'),
    (dict(turns=0), '"turns" must be an integer >= 1'),
    (dict(turns=1.5), '"turns" must be an integer'),
    (dict(lead_in_s=1.0), 'below 45 deg'),
    (dict(lead_out_s='fast'), '"lead_out_s" must be a number'),
])
def test_circle_keys_are_checked_with_one_line(changes, words):
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(with_reference(**changes))
    assert words in str(info.value) and '\n' not in str(info.value)


def test_a_cosine_refuses_circle_keys_and_a_changed_feed_is_checked():
    data = copy.deepcopy(circle_mapping('x'))
    data['reference'] = {'amplitude_m': 5e-3, 'frequency_hz': 1.0, 'radius_m': R}
    with pytest.raises(ScenarioError, match='unknown key "radius_m"'):
        scenario_from_mapping(data)
    data['reference'] = {'shape': 'cosine', 'amplitude_m': 5e-3, 'frequency_hz': 1.0}
    assert scenario_from_mapping(data).reference.cycles == 2
    x = load_circle_scenarios().x
    with pytest.raises(ScenarioError, match='below 45 deg'):
        x.with_reference(feed_m_per_min=20.0)                   # 0.2 s lead-in: a 76 deg arc
    pair = load_circle_scenarios()
    with pytest.raises(ScenarioError, match='different circles'):
        type(pair)(pair.x, pair.y.with_reference(radius_m=0.05))
    with pytest.raises(ScenarioError, match='axis'):
        type(pair)(pair.x, pair.x)


# -- the cosine, bit for bit -------------------------------------------------------------------

# sha256 of the conventional run of paper_n2.yaml (the default scenario until its pre-rolling
# curve was calibrated; a fixed scenario, so that only the code can move the digest), taken before
# the reference was generalized (commit cab8da7) and re-taken once when the PID moved from the
# DF-II-T filter to the parallel form with conditional integration (branch 'live': the currents
# moved by ~1e-11 relative, test_law), and once for OpenBLAS's Haswell kernel, which
# scripts/qg_env.py pins so that every x86_64 machine gives these bits; they must not move otherwise.
DEFAULT_CONVENTIONAL_SHA256 = 'be5850046abb2257525601317f58b09a83b7f27e03c9288d5f118097dc79888c'
DIGEST_KEYS = ('reference_m', 'position_true_m', 'position_m', 'error_m', 'current_feedforward_a',
               'current_feedback_a', 'current_friction_compensation_a', 'current_total_a',
               'time_since_reversal_s', 'reversal_direction', 'friction_nm')


# The bits hold with that kernel only; the samples below (taken with it) hold on any BLAS, to
# 0.1 nm (a tenth of the encoder's 1 nm) and 1 nA: another kernel rounds the ZOH matrices'
# products otherwise, by ~1e-16 relative.
HASWELL = os.environ.get('OPENBLAS_CORETYPE') == 'Haswell'
SAMPLE_STEPS = (1, 99, 499, 500, 501, 777, 1000, 1499, 1999)
SAMPLES = {
    'position_true_m': ('0x1.a1f264d91666ep-24', '0x1.eb02ebefaf3d8p-11', '0x1.47ad40267b2e4p-7',
                        '0x1.47ae14218b03ep-7', '0x1.47ad43346ba46p-7', '0x1.105b4e1c32c83p-8',
                        '0x1.811b28a91c800p-33', '0x1.47ad404299341p-7', '0x1.a8dfa0d3c8141p-24'),
    'position_m': ('0x1.a09ca0bdadd3ap-24', '0x1.eb02edc616a54p-11', '0x1.47ad3fe10deedp-7',
                   '0x1.47ae147ae147bp-7', '0x1.47ad442c90e8ep-7', '0x1.105b4ed298603p-8',
                   '0x0.0p+0', '0x1.47ad3fe10deedp-7', '0x1.a933a6b1c13eep-24'),
    'current_total_a': ('-0x1.2fe621b3be220p+1', '0x1.f71302ecf7062p+2', '0x1.4bd019d63630dp+1',
                        '0x1.4a83b8cf08007p+1', '0x1.2fe331f56710fp+1', '-0x1.a95d1dafe2133p+2',
                        '-0x1.4a840a31a5217p+1', '0x1.4bd0b4c3d4863p+1', '-0x1.4bd019dec32d6p+1'),
}
SAMPLE_TOLERANCE = {'position_true_m': 1e-10, 'position_m': 1e-10, 'current_total_a': 1e-9}


@pytest.fixture(scope='module')
def paper_n2_conventional():
    return simulate(load_scenario(scenario_directory() / 'paper_n2.yaml'), 'conventional')


def test_the_cosine_run_holds_its_numbers_on_any_blas(paper_n2_conventional):
    for key, samples in SAMPLES.items():
        got = np.asarray(getattr(paper_n2_conventional, key))[list(SAMPLE_STEPS)]
        np.testing.assert_allclose(got, [float.fromhex(s) for s in samples], rtol=0.0,
                                   atol=SAMPLE_TOLERANCE[key], err_msg=key)


@pytest.mark.skipif(not HASWELL, reason="the bits are those of OpenBLAS's Haswell kernel "
                    '(scripts/qg_env.py sets it on x86_64 with AVX2); the samples hold on any')
def test_the_cosine_run_is_bit_identical(paper_n2_conventional):
    result = paper_n2_conventional
    digest = hashlib.sha256()
    for key in DIGEST_KEYS:
        digest.update(np.ascontiguousarray(getattr(result, key)).tobytes())
    assert digest.hexdigest() == DEFAULT_CONVENTIONAL_SHA256


def test_the_cosine_reference_is_its_closed_form():
    ref = from_scenario(load_scenario())
    assert isinstance(ref, CosineReference)
    w = 2.0 * math.pi * 1.0
    for k in range(0, 2100, 7):
        t = k * TS
        if t < 2.0:
            assert ref.position_m(t) == 5e-3 * (1.0 - math.cos(w * t))
            assert ref.velocity_mps(t) == 5e-3 * w * math.sin(w * t)
    assert ref.reversal_acceleration_mps2(ref.start) == pytest.approx(5e-3 * w * w, rel=1e-15)
