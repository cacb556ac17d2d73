"""The tuner on any recording of an axis: reversals from the reference, any time offset, any
sample period, planted cases with literal eq. (10), rounding, pooling, bags without the
controller's bookkeeping, CSV traces."""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest
from planted import G_S0, K_S0
from recordings import RESOLUTION, planted_run, trace_of_run, write_axis_bag, write_csv

from qg_controller.step_injection import StepInjection, StepInjectionSet
from qg_recording.axis_recording import AxisRecording
from qg_recording.bag import TopicFields, read_axis_recording
from qg_recording.csv_reader import read_csv_trace
from qg_stack.closed_loop import simulate
from qg_tuner.step_response import unit_step_error
from qg_tuner.tune_recording import TuneOptions, loop_from_scenario, tune_recording
from qg_tuner.tuning import TuningError, tune_trace

TS = 1e-3


@pytest.fixture(scope='module')
def loop(scenario):
    return loop_from_scenario(scenario)


@pytest.fixture(scope='module')
def conventional(scenario):
    return simulate(scenario, 'conventional')


@pytest.fixture(scope='module')
def e_us(design, model):
    return unit_step_error(design, model, TS, 500, 'continuous')


def steps(report):
    return {d: (round(r.tau_s / report.sample_period_s), r.g_s_a) for d, r in report.results.items()}


def mirrored_features(e, start, direction, n):
    e_m = -direction * e[start:start + n]
    k_q = int(np.argmin(e_m))
    k_i = k_q + 1 + int(np.flatnonzero(e_m[k_q + 1:] >= 0.0)[0])
    return -float(e_m.min()), float(e_m[k_i:].max())


# -- the default run ---------------------------------------------------------------------------

def test_default_run_tunes_from_the_reference_alone(loop, conventional):
    report = tune_recording(trace_of_run(conventional), loop)
    assert [w.index for w in report.windows] == [500, 1000, 1500]
    assert [w.direction for w in report.windows] == [-1, 1, -1]
    assert report.sample_period_s == TS and report.quantized and report.rounding_m == 0.5e-9
    assert report.noise_floor_m == RESOLUTION
    assert report.pooled_directions                       # symmetric: agree within the noise
    assert steps(report)[-1] == steps(report)[1]
    r = report.results[-1]
    assert r.tau_q_s <= r.tau_s <= r.tau_i_s and not r.relaxed
    assert 0.13 < r.g_s_a < 0.16 and r.eq10 == 'lobe' and r.n_reversals == 3
    assert r.tau_i_s < r.lobe_end_s < 0.15
    # what averaging and rounding do is reported
    text = '\n'.join(report.lines)
    assert 'windows alone' in text and 'encoder rounding' in text and 'whole window' in text
    assert report.g_s_as_recorded_a[-1] > r.g_s_a


def test_without_bookkeeping_equals_with_it(loop, conventional):
    with_it = tune_recording(trace_of_run(conventional, bookkeeping=True), loop)
    without = tune_recording(trace_of_run(conventional), loop)
    assert steps(with_it) == steps(without)
    assert not with_it.warnings                           # the bookkeeping agrees


def test_bags_with_and_without_the_controllers_bookkeeping(tmp_path, loop, conventional):
    """qg's bag vs a foreign bag of TrackingError with only r, x and e filled in."""
    ours = read_axis_recording(write_axis_bag(tmp_path / 'ours', conventional))
    foreign = read_axis_recording(write_axis_bag(tmp_path / 'foreign', conventional, bookkeeping=False))
    assert ours.has_bookkeeping and ours.modes is not None
    assert not foreign.has_bookkeeping and foreign.modes is None and foreign.step is None
    assert steps(tune_recording(ours, loop)) == steps(tune_recording(foreign, loop))


def test_bookkeeping_mismatch_is_a_warning_and_the_reference_wins(loop, conventional):
    tau = conventional.time_since_reversal_s.copy()
    tau[1500:2000] = np.arange(500) * TS + 0.004   # the controller off by 4 samples at 1.5 s
    tau[1496:1500] = np.arange(4) * TS
    run = replace(conventional, time_since_reversal_s=tau)
    report = tune_recording(trace_of_run(run, bookkeeping=True), loop)
    assert len(report.warnings) == 1
    assert "bookkeeping disagrees" in report.warnings[0] and 't = 1.5 s' in report.warnings[0]
    assert steps(report) == steps(tune_recording(trace_of_run(conventional), loop))


def test_a_time_offset_changes_nothing(tmp_path, loop, conventional):
    plain = steps(tune_recording(trace_of_run(conventional), loop))
    assert steps(tune_recording(trace_of_run(conventional, t_offset_s=1.7e9), loop)) == plain
    bag = write_axis_bag(tmp_path / 'wall', conventional, t0_ns=1_700_000_000_123_000_000)
    trace = read_axis_recording(bag)
    assert trace.time_origin_s == pytest.approx(1.700000000123e9)
    report = tune_recording(trace, loop)
    assert steps(report) == plain and [w.index for w in report.windows] == [500, 1000, 1500]


def test_a_missing_sample_at_the_reversal_keeps_the_window(loop, conventional):
    report = tune_recording(trace_of_run(conventional, drop=np.array([1000, 1500, 1501])), loop)
    assert [w.index for w in report.windows] == [500, 1000, 1500]
    assert all(w.used for w in report.windows)
    assert any('3 missing sample(s) filled' in line for line in report.lines)
    plain = tune_recording(trace_of_run(conventional), loop)
    assert report.results[-1].tau_s == plain.results[-1].tau_s
    assert report.results[-1].g_s_a == pytest.approx(plain.results[-1].g_s_a, rel=0.02)


def test_a_long_gap_leaves_that_window_out(loop, conventional):
    report = tune_recording(trace_of_run(conventional, drop=np.arange(1020, 1040)), loop)
    used = [w.index for w in report.windows if w.used]
    assert used == [500, 1500]
    assert any('gap' in line for line in report.warnings)


def test_the_tuned_step_suppresses_the_inverse_response(scenario, loop, conventional):
    report = tune_recording(trace_of_run(conventional), loop)
    injection = report.results[-1].step_injection()
    proposed = simulate(scenario, 'proposed',
                        step_injections=StepInjectionSet(report.results[1].step_injection(),
                                                         injection))
    for start, d in ((1000, 1), (1500, -1)):
        glitch_c, inverse_c = mirrored_features(conventional.error_m, start, d, 500)
        glitch_p, inverse_p = mirrored_features(proposed.error_m, start, d, 500)
        assert glitch_p <= 1.01 * glitch_c and inverse_p <= 0.01 * inverse_c


# -- planted cases -----------------------------------------------------------------------------

def test_planted_step_with_literal_eq10_on_noiseless_data(loop, e_us):
    """Eq. (10) as the paper writes it (every tau >= tau_i, no floor, no rounding interval)."""
    trace = trace_of_run(planted_run(e_us))
    report = tune_recording(trace, loop, TuneOptions(eq10='window', noise_floor_m=0.0,
                                                     rounding='off', relaxation='none'))
    assert not report.quantized
    for d in (-1, 1):
        k_s, g_s = steps(report)[d]
        assert k_s == K_S0 and g_s == pytest.approx(G_S0, rel=1e-9)
    # the default (lobe) form gives the same on noiseless data
    default = tune_recording(trace, loop, TuneOptions(relaxation='none'))
    assert default.noise_floor_m < 1e-12
    assert steps(default)[-1][0] == K_S0 and steps(default)[-1][1] == pytest.approx(G_S0, rel=1e-9)


@pytest.mark.parametrize('offset_nm', [0.0, 0.25, 0.5, 0.75])
def test_planted_step_within_2_percent_with_1_nm_rounding(loop, e_us, offset_nm):
    """The same with the encoder's 1 nm rounding (of x = r - e; the grid shifted by a fraction
    of a count between cases): the default tuning lands within 2 % of the planted g_s."""
    planted = planted_run(e_us)
    r = planted.reference_m + offset_nm * 1e-9
    x = np.round((r - planted.error_m) / RESOLUTION) * RESOLUTION
    run = replace(planted, reference_m=r, position_m=x, error_m=r - x)
    report = tune_recording(trace_of_run(run), loop, TuneOptions(relaxation='none'))
    assert report.quantized and report.rounding_m == 0.5e-9
    for d in (-1, 1):
        k_s, g_s = steps(report)[d]
        assert k_s == K_S0 and g_s == pytest.approx(G_S0, rel=0.02)
    # without the rounding interval the max of (10) picks the rounding of the tail
    as_recorded = report.g_s_as_recorded_a[-1]
    assert as_recorded > 1.05 * G_S0


def test_directions_that_differ_are_tuned_apart(loop, e_us):
    planted = planted_run(e_us)
    # the reversals to + get a 30 % larger lobe: not the same within the noise
    e = planted.error_m.copy()
    e[1000:1500] *= 1.3
    run = replace(planted, error_m=e, position_m=planted.reference_m - e)
    report = tune_recording(trace_of_run(run), loop, TuneOptions(relaxation='none'))
    assert not report.pooled_directions
    assert report.results[1].g_s_a == pytest.approx(1.3 * G_S0, rel=1e-6)
    assert report.results[-1].g_s_a == pytest.approx(G_S0, rel=1e-6)
    assert any('tuned per direction' in line for line in report.lines)
    forced = tune_recording(trace_of_run(run), loop, TuneOptions(relaxation='none', pooling='all'))
    assert forced.pooled_directions and forced.results[1].g_s_a == forced.results[-1].g_s_a


# -- other sample periods ----------------------------------------------------------------------

@pytest.fixture(scope='module')
def run_2khz(scenario):
    fast = dataclasses.replace(scenario, sample_period_s=0.5e-3)
    return fast, simulate(fast, 'conventional')


def test_a_2_khz_recording(loop, run_2khz):
    """Tuned with the scenario of 1 ms: the PID and e_us at the data's 0.5 ms (said in a line),
    tau_s on the 0.5 ms grid; the step suppresses the inverse response in the 2 kHz loop."""
    fast, run = run_2khz
    report = tune_recording(trace_of_run(run), loop)
    assert report.sample_period_s == pytest.approx(0.5e-3, rel=1e-12)
    assert any('0.5 ms (2 kHz) apart' in line and '1 ms' in line for line in report.lines)
    assert [w.index for w in report.windows] == [1000, 2000, 3000]
    result = report.results[-1]
    assert abs(result.tau_s / 0.5e-3 - round(result.tau_s / 0.5e-3)) < 1e-9
    proposed = simulate(fast, 'proposed', step_injections=StepInjectionSet(
        report.results[1].step_injection(), result.step_injection()))
    glitch_c, inverse_c = mirrored_features(run.error_m, 3000, -1, 1000)
    glitch_p, inverse_p = mirrored_features(proposed.error_m, 3000, -1, 1000)
    assert glitch_p <= 1.01 * glitch_c and inverse_p <= 0.01 * inverse_c
    # the sampled loop model at 0.5 ms works as well
    sampled = tune_recording(trace_of_run(run), loop, TuneOptions(step_model='sampled'))
    assert sampled.results[-1].g_s_a > 0.0


def test_a_loop_period_that_differs_from_the_data_is_refused(loop, run_2khz):
    _, run = run_2khz
    with pytest.raises(TuningError) as info:
        tune_recording(trace_of_run(run), loop, TuneOptions(loop_period_s=1e-3))
    text = str(info.value)
    assert '0.5 ms' in text and '1 ms' in text and '\n' not in text


# -- CSV ---------------------------------------------------------------------------------------

def test_a_csv_trace_as_a_drive_tool_exports_it(tmp_path, loop, conventional):
    path = write_csv(tmp_path / 'trace.csv', conventional, t0_s=12.5)
    trace = read_csv_trace(path)
    assert trace.time_source == 'csv column "Time [ms]"' and trace.time_origin_s == pytest.approx(12.5)
    np.testing.assert_allclose(trace.reference_m, conventional.reference_m, rtol=0, atol=1e-15)
    report = tune_recording(trace, loop)
    plain = tune_recording(trace_of_run(conventional), loop)
    assert report.quantized
    assert steps(report)[-1][0] == steps(plain)[-1][0]
    assert steps(report)[-1][1] == pytest.approx(steps(plain)[-1][1], rel=1e-6)


def test_csv_with_an_error_column_and_a_dot_decimal(tmp_path, loop, conventional):
    lines = ['t,r,e'] + [f'{t:.4f},{float(r)!r},{float(e)!r}' for t, r, e in
                         zip(conventional.t_s, conventional.reference_m, conventional.error_m)]
    (tmp_path / 'plain.csv').write_text('\n'.join(lines) + '\n')
    report = tune_recording(read_csv_trace(tmp_path / 'plain.csv'), loop)
    assert steps(report) == steps(tune_recording(trace_of_run(conventional), loop))


# -- bad recordings ---------------------------------------------------------------------------

def test_no_reversal_and_too_close_to_the_end(loop, conventional):
    head = conventional.select(slice(0, 450))
    with pytest.raises(TuningError, match='no reversal: the reference moves one way only'):
        tune_recording(trace_of_run(head), loop)
    short = conventional.select(slice(0, 530))
    with pytest.raises(TuningError, match='too close to the end') as info:
        tune_recording(trace_of_run(short), loop)
    assert 't = 0.5 s' in str(info.value) and '30 ms of data' in str(info.value)
    still = AxisRecording(t_s=np.arange(100) * TS, reference_m=np.zeros(100), error_m=np.zeros(100))
    with pytest.raises(TuningError, match='does not move'):
        tune_recording(still, loop)


def test_the_mode_field_is_checked_when_filled_in(tmp_path, loop, conventional):
    trace = read_axis_recording(write_axis_bag(tmp_path / 'proposed', conventional, mode='proposed'))
    with pytest.raises(TuningError, match='conventional compensation'):
        tune_recording(trace, loop)
    report = tune_recording(trace, loop, TuneOptions(require_conventional=False))
    assert any('tuned anyway' in line for line in report.warnings)


def test_a_generic_topic_with_named_fields(tmp_path, loop, conventional):
    """Any type: a custom message with a header, the setpoint in mm and the measured position."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('std_msgs/Header header\nfloat64 setpoint_mm\n'
                                      'float64[] joints\n', 'drive_msgs/msg/AxisState'))
    AxisState = store.types['drive_msgs/msg/AxisState']
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    with Writer(tmp_path / 'drive', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/axis/state', 'drive_msgs/msg/AxisState', typestore=store)
        for k in range(conventional.t_s.size):
            ns = 5_000_000_000 + k * 1_000_000
            msg = AxisState(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                          frame_id=''),
                            setpoint_mm=conventional.reference_m[k] * 1e3,
                            joints=np.array([0.0, conventional.position_m[k]]))
            writer.write(conn, ns, store.serialize_cdr(msg, 'drive_msgs/msg/AxisState'))
    fields = TopicFields(topic='/axis/state', reference='setpoint_mm', position='joints[1]',
                         reference_scale=1e-3)
    trace = read_axis_recording(tmp_path / 'drive', fields)
    report = tune_recording(trace, loop)
    plain = tune_recording(trace_of_run(conventional), loop)
    assert steps(report)[-1][0] == steps(plain)[-1][0]
    assert steps(report)[-1][1] == pytest.approx(steps(plain)[-1][1], rel=1e-6)


def test_the_bookkeeping_entry_point_agrees(design, model, loop, conventional):
    """tuning.tune_trace (the controller's tau and direction) and the recording's tuner agree
    when given the same floor and rounding."""
    report = tune_recording(trace_of_run(conventional), loop)
    legacy = tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                        conventional.reversal_direction, design,
                        model, TS, t=conventional.t_s, noise_floor_m=RESOLUTION,
                        rounding_m=0.5e-9)
    for d in (-1, 1):
        assert legacy[d].tau_s == pytest.approx(report.results[d].tau_s)
    # pooled vs per direction: close
    assert legacy[-1].g_s_a == pytest.approx(report.results[-1].g_s_a, rel=0.05)


def test_a_60_s_trace_pools_all_windows(scenario, loop):
    long_run = simulate(scenario.with_reference(cycles=60), 'conventional')
    report = tune_recording(trace_of_run(long_run), loop)
    assert sum(w.used for w in report.windows) == 119
    assert report.pooled_directions and report.results[-1].n_reversals == 119
    assert not report.results[-1].relaxed


def test_injection_sign_convention(loop, conventional):
    report = tune_recording(trace_of_run(conventional), loop)
    for d, r in report.results.items():
        assert r.direction == d and r.g_s_a > 0
        # the paper's frame: glitch negative at both reversals
        assert r.e_c_mirrored_m.min() == pytest.approx(-r.e_q_m)
        assert r.e_p_min_m < 0 < r.e_q_m
    assert isinstance(report.results[1].step_injection(), StepInjection)


def test_metrics_from_the_reference_equal_those_from_the_bookkeeping(conventional):
    from qg_tuner.evaluation import reversal_metrics, reversal_metrics_from_reference
    booked = reversal_metrics(conventional, TS)
    found = reversal_metrics_from_reference(conventional.t_s, conventional.reference_m,
                                            conventional.error_m, TS)
    assert booked == found and len(found) == 3
