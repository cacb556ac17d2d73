"""The step table over acceleration through the one tuner, and where the tuner starts its
windows on a circle, whose reversals fall between samples: at the controller's first sample of
each reversal, so that the tuned tau_s switches the step where the tuner predicted it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from qg_controller.design import design_from_scenario
from qg_controller.step_injection import StepInjectionSet
from qg_stack.circle import load_circle_scenarios, simulate_circle
from qg_stack.circle_study import TUNING_WINDOW_S, circle_at
from qg_tuner.acceleration_table import (
    RecordingAtAcceleration,
    samples_since_reversal,
    tune_acceleration_table,
)
from qg_tuner.errors import TuningError
from qg_tuner.tune_recording import TuneOptions, loop_from_scenario, tune_recording
from qg_tuner.tuning import tune_trace

FEED_M_PER_MIN = 3.0        # the study's tuning feed: a = 0.1 m/s^2 at R = 25 mm


@pytest.fixture(scope='module')
def circle():
    return circle_at(load_circle_scenarios(), 25e-3, FEED_M_PER_MIN, 'ccw', 2, 22.5)


@pytest.fixture(scope='module')
def conventional(circle):
    return simulate_circle(circle, 'conventional', settle_s=TUNING_WINDOW_S)


@pytest.fixture(scope='module')
def loop(circle):
    return loop_from_scenario(circle.x)


def controller_first_samples(recording):
    """Where the controller's tau falls back: its first sample after each reversal."""
    return (np.flatnonzero(np.diff(recording.time_since_reversal_s) < 0.0) + 1).tolist()


def switch_samples(current_a, starts):
    """The first sample of each window at which the injected current changes: where the square
    wave switches to this reversal's level."""
    return [s + int(np.flatnonzero(current_a[s:] != current_a[s])[0]) for s in starts]


def test_windows_start_at_the_controllers_first_sample(conventional, loop):
    x = conventional.axes['x']
    report = tune_recording(x, loop, TuneOptions(window_s=TUNING_WINDOW_S))
    assert [w.index for w in report.windows] == controller_first_samples(x)
    # between samples, the reference's extreme is the sample before in about half the reversals
    assert sorted({w.shift_samples for w in report.windows}) == [0, 1]
    moved = sum(w.shift_samples for w in report.windows)
    assert any("controller's first sample of each reversal" in line
               and f'{moved} of {len(report.windows)} one sample off' in line
               for line in report.lines)
    assert not any('bookkeeping' in line for line in report.warnings)
    extreme = tune_recording(x, loop, TuneOptions(window_s=TUNING_WINDOW_S,
                                                  window_start='reference'))
    assert [w.index for w in extreme.windows] == [w.index - w.shift_samples
                                                  for w in report.windows]
    assert all(w.shift_samples == 0 for w in extreme.windows)


def test_the_controller_switches_the_step_where_the_tuner_put_it(circle, conventional, loop):
    """tau_s = k_s Ts from the window's first sample: the controller's step comes on k_s samples
    after its first sample of each reversal. Counted from the reference's extreme instead, it
    comes one sample late at the reversals whose extreme is the sample before."""
    x = conventional.axes['x']
    late = {}
    for window_start in ('auto', 'reference'):
        report = tune_recording(x, loop, TuneOptions(window_s=TUNING_WINDOW_S,
                                                     window_start=window_start))
        steps = StepInjectionSet(report.results[1].step_injection(),
                                 report.results[-1].step_injection())
        proposed = simulate_circle(circle, 'proposed', settle_s=TUNING_WINDOW_S,
                                   step_injections={'x': steps})
        windows = [w for w in report.windows if w.used]
        switched = switch_samples(proposed.axes['x'].current_step_injection_a,
                                  [w.index for w in windows])
        predicted = [w.index + round(report.results[w.direction].tau_s / report.sample_period_s)
                     for w in windows]
        late[window_start] = [s - p for s, p in zip(switched, predicted)]
        if window_start == 'auto':
            shifts = [w.shift_samples for w in windows]
    assert late['auto'] == [0] * len(shifts)
    assert late['reference'] == shifts and any(shifts)


def test_the_table_counts_as_the_bookkeeping_engine_with_its_floor(circle, conventional, loop):
    """With the old call's floor (one count) and neither the rounding interval nor pooling, the
    one tuner gives the bookkeeping engine's steps on the samples since each reversal, bit for
    bit: the two count the windows the same way."""
    x = conventional.axes['x']
    a = circle.circle.reversal_acceleration_m_s2
    options = TuneOptions(window_s=TUNING_WINDOW_S, rounding='off', pooling='per-direction')
    _, points = tune_acceleration_table([RecordingAtAcceleration(a, x)], loop, options)
    ts = circle.x.sample_period_s
    grid = samples_since_reversal(x.time_since_reversal_s, x.reversal_direction, ts)
    start_of_motion = np.arange(grid.size) <= np.flatnonzero(np.diff(grid) < 0)[0]
    engine = tune_trace(grid, x.error_m, x.reversal_direction, design_from_scenario(circle.x),
                        circle.x.nominal_model, ts, is_start=start_of_motion,
                        window_s=TUNING_WINDOW_S,
                        noise_floor_m=circle.x.plant.encoder_resolution_m)
    assert set(points[0].results) == set(engine) == {1, -1}
    for d, result in points[0].results.items():
        assert (result.tau_s, result.g_s_a) == (engine[d].tau_s, engine[d].g_s_a)


def test_recordings_of_one_acceleration_are_tuned_together(circle, conventional, loop):
    x = conventional.axes['x']
    a = circle.circle.reversal_acceleration_m_s2
    ccw = RecordingAtAcceleration(a, replace(x, source='x ccw'))
    again = RecordingAtAcceleration(a * (1 + 1e-14), replace(x, source='x again'))
    faster = RecordingAtAcceleration(2 * a, replace(x, source='x faster'))
    table, points = tune_acceleration_table([faster, ccw, again], loop,
                                            TuneOptions(window_s=TUNING_WINDOW_S),
                                            current_limit_a=circle.x.controller.current_limit_a)
    assert [p.acceleration_m_s2 for p in points] == [a, 2 * a]
    assert points[0].labels == ('x ccw', 'x again') and points[1].labels == ('x faster',)
    alone = tune_recording(x, loop, TuneOptions(window_s=TUNING_WINDOW_S))
    for d in (1, -1):
        pooled = points[0].results[d]
        assert pooled.n_reversals == 2 * alone.results[d].n_reversals
        assert (pooled.tau_s, pooled.g_s_a) == (alone.results[d].tau_s, alone.results[d].g_s_a)
        assert table.injection(d, a).g_s_a == pooled.g_s_a
    # the options are the tuner's, and its report says how it cut the windows
    assert any('window_s 300 ms' in line for line in points[0].report.lines)
    with pytest.raises(TuningError, match='x zero: acceleration must be finite and > 0'):
        tune_acceleration_table([RecordingAtAcceleration(0.0, replace(x, source='x zero'))],
                                loop)
    with pytest.raises(TuningError, match='window_start must be one of auto, reference'):
        tune_acceleration_table([ccw], loop, TuneOptions(window_start='controller'))
