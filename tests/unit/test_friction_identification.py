"""Friction identification from a recording (qg_tuner.friction_identification, and the readers
of an identification run in qg_recording): planted curves recovered, both directions, with
encoder noise, from a bag and from a CSV trace; bad recordings refused with one line; the
identified table against the model table in the conventional compensation; the motion and why.

The data are in-process runs (qg_stack.closed_loop.simulate) of the identification motion in
mode none; the identification sees only the commanded current and the encoder, the plant's
branch (qg_plant_sim.friction) is the truth it is compared with.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from identification_data import (
    identification_run,
    scenario_with,
    write_identification_bag,
    write_identification_csv,
)

from qg_common.scenario import load_scenario, scenario_directory
from qg_controller.friction_table import FrictionTable, load_table
from qg_plant_sim.friction import directional_branch_torque_nm, reversal_branch_torque_nm
from qg_recording.axis_recording import join_by_step
from qg_recording.bag import BagError, read_motion_recording
from qg_recording.csv_reader import CsvColumns, read_csv_motion
from qg_recording.errors import TraceError
from qg_stack.closed_loop import scenario_friction_table, simulate
from qg_tuner.evaluation import reversal_metrics
from qg_tuner.friction_identification import (
    IdentificationError,
    IdentificationModel,
    IdentificationOptions,
    identification_motion,
    identify_friction,
    motion_figures,
    recording_from_samples,
)

# Over 0 .. 10 um, the pre-rolling region of the paper (Fig. 3(c)).
D_CHECK = np.arange(0.0, 10e-6 + 1e-12, 1e-8)


def recording_of(run, scenario, first=0, last=None, position=None):
    last = run.t_s.size if last is None else last
    k = np.arange(first, last)
    x = run.position_m if position is None else position
    return recording_from_samples(k, x[first:last], k, run.current_total_a[first:last],
                                  scenario.sample_period_s, source='run')


def identify(run, scenario, **kwargs):
    options = IdentificationOptions(**kwargs)
    return identify_friction(recording_of(run, scenario),
                             IdentificationModel.from_scenario(scenario), options)


def true_branch(scenario, direction, d=D_CHECK):
    """The plant's branch after a reversal of ``direction``, mirrored to a reversal to +x."""
    f = scenario.plant.friction
    return direction * directional_branch_torque_nm(d, direction, f.tc_positive_nm,
                                                    f.tc_negative_nm, f.pre_rolling_displacement_m,
                                                    f.shape_exponent)


def errors_of_tc(result, scenario):
    """max |identified - plant| / Tc over 0..10 um: per direction, and the table."""
    tc = scenario.plant.friction.coulomb_torque_nm
    per_direction = {s: float(np.max(np.abs(np.interp(D_CHECK, result.grid_m, result.curves_nm[s])
                                            - true_branch(scenario, s)))) / tc for s in (1, -1)}
    f = scenario.plant.friction
    symmetric = reversal_branch_torque_nm(D_CHECK, tc, f.pre_rolling_displacement_m,
                                          f.shape_exponent)
    table = float(np.max(np.abs(result.table_at(D_CHECK) - symmetric))) / tc
    return per_direction, table


# -- the motion ------------------------------------------------------------------------------
def test_the_motion_keeps_inertia_and_viscosity_small_and_reverses_both_ways():
    scenario = load_scenario()
    motion = identification_motion(scenario)
    assert (motion.amplitude_m, motion.frequency_hz, motion.cycles) == (50e-6, 0.5, 4)
    tc = scenario.friction_model.coulomb_torque_nm
    assert motion.inertia_torque_nm < 0.002 * tc          # J_n a / R at the reversal
    assert motion.viscous_torque_peak_nm < 0.003 * tc      # D_n v / R at peak speed
    assert motion.samples_over_pre_rolling >= 150
    assert motion.reversals_per_direction == {1: 3, -1: 4}
    assert motion.duration_s == 8.0
    applied = motion.apply(scenario)
    assert applied.reference.amplitude_m == 50e-6 and applied.plant == scenario.plant
    # The paper's tracking motion, for comparison: a large part of Tc is inertia.
    paper = motion_figures(scenario, 5e-3, 1.0, 2)
    assert paper.inertia_torque_nm > 0.4 * tc and paper.samples_over_pre_rolling < 15


@pytest.fixture(scope='module')
def default_scenario():
    return load_scenario()


@pytest.fixture(scope='module')
def default_run(default_scenario):
    return identification_run(default_scenario)


@pytest.fixture(scope='module')
def default_result(default_run, default_scenario):
    return identify(default_run, default_scenario)


def test_why_slow_a_wrong_nominal_model_costs_little_on_the_motion_and_much_on_the_paper_s():
    """The motion was chosen by this measurement: with J_n 20 % and D_n 50 % off, the slow
    motion's table stays within 1 % of Tc; the paper's 5 mm / 1 Hz reversal (10 samples over
    pre-rolling, inertia 46 % of Tc) is off by several percent even with the exact model."""
    scenario = load_scenario()
    wrong = dataclasses.replace(IdentificationModel.from_scenario(scenario),
                                inertia_kgm2=1.2 * scenario.nominal_model.inertia_kgm2,
                                viscosity_nms_per_rad=1.5 * scenario.nominal_model.viscosity_nms_per_rad)
    tc = scenario.plant.friction.coulomb_torque_nm
    fast = scenario.with_reference(amplitude_m=5e-3, frequency_hz=1.0, cycles=4)
    slow = identification_motion(scenario).apply(scenario)
    errors = {}
    for name, run_scenario in (('slow', slow), ('fast', fast)):
        run = simulate(run_scenario, 'none')
        for model_name, model in (('exact', IdentificationModel.from_scenario(scenario)),
                                  ('wrong', wrong)):
            result = identify_friction(recording_of(run, run_scenario), model)
            errors[name, model_name] = max(
                float(np.max(np.abs(np.interp(D_CHECK, result.grid_m, result.curves_nm[s])
                                    - true_branch(scenario, s)))) for s in (1, -1)) / tc
    assert errors['slow', 'exact'] < 0.005
    assert errors['slow', 'wrong'] < 0.01
    assert errors['fast', 'exact'] > 0.03
    assert errors['fast', 'wrong'] > 3 * errors['slow', 'wrong']


# -- accuracy on the default scenario ---------------------------------------------------------
def test_default_scenario_within_2_percent_of_tc_both_directions(default_result, default_scenario):
    per_direction, table = errors_of_tc(default_result, default_scenario)
    assert per_direction[1] < 0.02 and per_direction[-1] < 0.02, per_direction
    assert table < 0.02
    assert default_result.coulomb_torque_nm == pytest.approx(3.4, rel=0.005)
    # The width found is where the branch is within plateau_tolerance x Tc of its plateau:
    # 2 Tc (1 - d/d_pr)^n = tol Tc, d = d_pr (1 - (tol/2)^(1/n)): 5.9 um for the calibrated
    # n = 7.5 (9.65 um for n = 2), on the table's 0.1 um grid.
    f = default_scenario.plant.friction
    tol = IdentificationOptions().plateau_tolerance
    width = f.pre_rolling_displacement_m * (1.0 - (tol / 2.0) ** (1.0 / f.shape_exponent))
    assert default_result.pre_rolling_width_m == pytest.approx(width, abs=0.3e-6)
    assert default_result.repeats() == {1: 3, -1: 4}
    assert default_result.residual_fraction < 0.01
    assert abs(default_result.direction_offset_nm) < 0.005
    # The table's grid: the controller's resolution from 0, the plateau at the end.
    d = default_result.displacement_m
    assert d[0] == 0.0 and np.allclose(np.diff(d), 1e-7)
    assert default_result.torque_nm[-1] == default_result.coulomb_torque_nm


def test_estimate_is_the_period_mean_of_the_plant_s_friction(default_result, default_run):
    """Per sample, K_T i - J_n theta'' - D_n theta' at mid-period is the plant's friction
    averaged over the period (what the ZOH current balances)."""
    samples = default_result.samples
    truth = samples.direction * default_run.friction_nm[samples.period]
    error = samples.torque_nm - truth
    assert np.sqrt(np.mean(error ** 2)) < 0.001 * 3.4
    assert np.max(np.abs(error)) < 0.01 * 3.4


def test_start_of_motion_is_not_a_reversal(default_result):
    first = default_result.reversals[0]
    used = [r for r in default_result.reversals if r.used]
    assert all(r.time_s > 0.9 for r in used)   # the first reversal of the motion is at 1 s
    assert not first.used or first.time_s > 0.9


def test_conventional_with_identified_table_as_with_the_model_table(default_result,
                                                                    default_scenario):
    table = FrictionTable(default_result.displacement_m, default_result.torque_nm)

    def metrics(friction_table):
        run = simulate(default_scenario, 'conventional', friction_table=friction_table)
        return reversal_metrics(run, default_scenario.sample_period_s)

    identified, model = metrics(table), metrics(scenario_friction_table(default_scenario))
    assert len(identified) == len(model) == 3
    for a, b in zip(identified, model):
        assert a.glitch_m == pytest.approx(b.glitch_m, rel=0.05)
        assert a.inverse_peak_m == pytest.approx(b.inverse_peak_m, rel=0.05)


# -- planted curves ---------------------------------------------------------------------------
PLANTED = {'coulomb_torque_nm': 2.5, 'pre_rolling_displacement_m': 7e-6, 'shape_exponent': 3.0}


@pytest.fixture(scope='module')
def planted_scenario():
    return scenario_with(friction=PLANTED)


@pytest.fixture(scope='module')
def planted_run(planted_scenario):
    return identification_run(planted_scenario)


def test_recovers_a_planted_curve_within_2_percent(planted_run, planted_scenario):
    result = identify(planted_run, planted_scenario)
    per_direction, table = errors_of_tc(result, planted_scenario)
    assert max(per_direction.values()) < 0.02 and table < 0.02, (per_direction, table)
    assert result.coulomb_torque_nm == pytest.approx(2.5, rel=0.005)
    # n = 3 flattens early: the plateau (within 0.25 % of Tc) is reached from about 6.3 um.
    assert 5.5e-6 <= result.pre_rolling_width_m <= 7.2e-6


def test_recovers_a_planted_curve_with_encoder_noise_within_4_percent():
    scenario = scenario_with(plant={'encoder_noise_std_m': 1.5e-9, 'encoder_noise_seed': 11},
                             friction=PLANTED)
    run = identification_run(scenario)
    result = identify(run, scenario)
    per_direction, table = errors_of_tc(result, scenario)
    assert max(per_direction.values()) < 0.04 and table < 0.04, (per_direction, table)
    assert result.coulomb_torque_nm == pytest.approx(2.5, rel=0.01)


def test_direction_dependent_tc_shows_as_an_offset():
    scenario = scenario_with(friction={'coulomb_torque_positive_nm': 3.0,
                                       'coulomb_torque_negative_nm': 2.6})
    # (plant: friction keeps coulomb_torque_nm of friction_model otherwise: drop it)
    run = identification_run(scenario)
    result = identify(run, scenario)
    tc = scenario.plant.friction.coulomb_torque_nm       # the mean, 2.8
    for direction in (1, -1):
        error = np.interp(D_CHECK, result.grid_m, result.curves_nm[direction]) - true_branch(
            scenario, direction)
        assert np.max(np.abs(error)) < 0.02 * tc
    assert result.direction_offset_nm == pytest.approx(0.4, abs=0.02)
    assert result.coulomb_torque_nm == pytest.approx(2.8, rel=0.005)


# -- readers: a bag of /encoder + /current_command, a CSV trace -------------------------------
def test_bag_gives_the_same_table_as_the_arrays(tmp_path, default_run, default_scenario,
                                                default_result):
    bag = write_identification_bag(tmp_path / 'ident', default_run,
                                   default_scenario.sample_period_s)
    recording = read_motion_recording(bag)
    assert recording.missing_steps == 0
    np.testing.assert_array_equal(recording.step, np.arange(default_run.t_s.size))
    np.testing.assert_array_equal(recording.position_m, default_run.position_m)
    np.testing.assert_array_equal(recording.current_total_a, default_run.current_total_a)
    result = identify_friction(recording, IdentificationModel.from_scenario(default_scenario))
    assert result.missing_samples == 0
    np.testing.assert_array_equal(result.torque_nm, default_result.torque_nm)


def test_csv_trace_with_header_names_and_with_columns_given(tmp_path, default_run,
                                                            default_scenario, default_result):
    ts = default_scenario.sample_period_s
    named = write_identification_csv(tmp_path / 'named.csv', default_run,
                                     header='position,time,current',
                                     order=('position_m', 't_s', 'current_total_a'))
    assert ts == default_scenario.sample_period_s
    result = identify_friction(read_csv_motion(named),
                               IdentificationModel.from_scenario(default_scenario))
    np.testing.assert_allclose(result.torque_nm, default_result.torque_nm, rtol=0, atol=1e-9)
    bare = write_identification_csv(tmp_path / 'bare.csv', default_run, header='',
                                    order=('current_total_a', 'position_m', 't_s'))
    recording = read_csv_motion(bare, CsvColumns(time='2', current='0', position='1'))
    np.testing.assert_array_equal(recording.position_m, default_run.position_m)
    with pytest.raises(TraceError, match='no time column'):
        read_csv_motion(write_identification_csv(tmp_path / 'odd.csv', default_run,
                                                 header='a,b,c'))


def test_a_drive_s_trace_with_preamble_units_and_decimal_commas(tmp_path, default_run,
                                                                default_scenario, default_result):
    """A scope export: preamble, ';' and decimal commas, time in ms, position in um, the
    current in mA under a drive's name for it."""
    rows = [f'{t * 1e3:.3f};{float(x) * 1e6!r};{float(i) * 1e3!r}'.replace('.', ',') for t, x, i in
            zip(default_run.t_s, default_run.position_m, default_run.current_total_a)]
    path = tmp_path / 'scope.csv'
    path.write_text('Drive scope export\nAxis: X\n\nTime [ms];Position actual [um];'
                    'Torque current [mA]\n' + '\n'.join(rows) + '\n')
    recording = read_csv_motion(path)
    assert recording.step is None and recording.time_source == 'csv column "Time [ms]"'
    np.testing.assert_allclose(recording.position_m, default_run.position_m, rtol=1e-15, atol=0)
    np.testing.assert_allclose(recording.current_total_a, default_run.current_total_a,
                               rtol=1e-15, atol=0)
    result = identify_friction(recording, IdentificationModel.from_scenario(default_scenario))
    np.testing.assert_allclose(result.torque_nm, default_result.torque_nm, rtol=0, atol=1e-9)
    with pytest.raises(TraceError, match='"Time \\[A\\]" for the time has the unit "A"'):
        path.write_text('Time [A];x;i\n0;0;0\n')
        read_csv_motion(path)


def test_join_by_step_keeps_the_last_of_a_repeated_step_and_leaves_gaps_nan():
    steps, (position, current) = join_by_step(([3, 1, 2, 2], [30.0, 10.0, 20.0, 21.0]),
                                              ([1, 2, 4], [-1.0, -2.0, -4.0]))
    np.testing.assert_array_equal(steps, [1, 2, 3, 4])
    np.testing.assert_array_equal(position, [10.0, 21.0, 30.0, np.nan])
    np.testing.assert_array_equal(current, [-1.0, -2.0, np.nan, -4.0])


def test_a_bag_with_lost_encoder_messages(tmp_path, default_run, default_scenario):
    lost = [1500, 3333, 3334, 6001]
    bag = write_identification_bag(tmp_path / 'lossy', default_run,
                                   default_scenario.sample_period_s, lost_encoder_steps=lost)
    recording = read_motion_recording(bag)
    np.testing.assert_array_equal(recording.step, np.arange(default_run.t_s.size))
    np.testing.assert_array_equal(np.flatnonzero(np.isnan(recording.position_m)), lost)
    assert not np.isnan(recording.current_total_a).any()
    assert '4 step(s) with no encoder sample (/encoder)' in recording.notes
    model = IdentificationModel.from_scenario(default_scenario)
    result = identify_friction(recording, model)
    assert result.missing_samples == 4
    per_direction, _ = errors_of_tc(result, default_scenario)
    assert max(per_direction.values()) < 0.02
    # Placed on the grid by the times alone (no steps), the same samples give the same table.
    by_time = dataclasses.replace(recording, step=None).select(~np.isnan(recording.position_m))
    np.testing.assert_array_equal(identify_friction(by_time, model).torque_nm, result.torque_nm)


def test_a_recording_without_the_current_is_refused(default_run, default_scenario):
    recording = dataclasses.replace(recording_of(default_run, default_scenario),
                                    current_total_a=None)
    with pytest.raises(IdentificationError, match='no current_total_a') as exc:
        identify_friction(recording, IdentificationModel.from_scenario(default_scenario))
    _message(exc)


def test_missing_samples_are_left_out_not_invented(default_run, default_scenario):
    n = default_run.t_s.size
    keep = np.ones(n, dtype=bool)
    keep[[1500, 3333, 3334, 6001]] = False
    k = np.arange(n)
    recording = recording_from_samples(k[keep], default_run.position_m[keep], k,
                                       default_run.current_total_a,
                                       default_scenario.sample_period_s)
    np.testing.assert_array_equal(np.flatnonzero(np.isnan(recording.position_m)),
                                  [1500, 3333, 3334, 6001])
    result = identify_friction(recording, IdentificationModel.from_scenario(default_scenario))
    assert result.missing_samples == 4
    per_direction, _ = errors_of_tc(result, default_scenario)
    assert max(per_direction.values()) < 0.02
    assert any('missing' in note for note in result.notes)


# -- bad recordings: one line ----------------------------------------------------------------
def _message(exc_info) -> str:
    text = str(exc_info.value)
    assert '\n' not in text
    return text


def test_too_short(default_run, default_scenario):
    with pytest.raises(IdentificationError, match='too short') as exc:
        identify_friction(recording_of(default_run, default_scenario, 0, 40),
                          IdentificationModel.from_scenario(default_scenario))
    _message(exc)


def test_no_reversal(default_run, default_scenario):
    # 0.05 .. 0.95 s: one move in +x, no reversal of the motion.
    with pytest.raises(IdentificationError, match='no (usable )?velocity reversal') as exc:
        identify_friction(recording_of(default_run, default_scenario, 50, 950),
                          IdentificationModel.from_scenario(default_scenario))
    _message(exc)


def test_too_few_repeats(default_run, default_scenario):
    # Up to 2.5 s: reversals at 1 s (to -x) and 2 s (to +x), one each.
    with pytest.raises(IdentificationError, match='too few repeats') as exc:
        identify_friction(recording_of(default_run, default_scenario, 0, 2500),
                          IdentificationModel.from_scenario(default_scenario))
    _message(exc)


def test_nan_in_the_recording(default_run, default_scenario):
    position = default_run.position_m.copy()
    position[1234] = np.nan
    with pytest.raises(IdentificationError, match='NaN') as exc:
        recording_of(default_run, default_scenario, position=position)
    _message(exc)


def test_bag_without_the_current_topic(tmp_path, default_run, default_scenario):
    bag = write_identification_bag(tmp_path / 'encoder_only', default_run,
                                   default_scenario.sample_period_s, last=500,
                                   topics=('/encoder',))
    with pytest.raises(BagError, match='no topic /current_command') as exc:
        read_motion_recording(bag)
    _message(exc)


def test_sample_period_must_be_the_scenario_s(tmp_path, default_run, default_scenario):
    bag = write_identification_bag(tmp_path / 'ident', default_run,
                                   default_scenario.sample_period_s, last=500)
    other_rate = dataclasses.replace(IdentificationModel.from_scenario(default_scenario),
                                     sample_period_s=0.5e-3)
    with pytest.raises(IdentificationError, match='sample period') as exc:
        identify_friction(read_motion_recording(bag), other_rate)
    _message(exc)
    # A trace placed by its times: rows 2 ms apart are not every other sample of a 1 ms grid.
    slow_rows = dataclasses.replace(default_run, t_s=2.0 * default_run.t_s)
    trace = write_identification_csv(tmp_path / 'at_2_ms.csv', slow_rows)
    with pytest.raises(IdentificationError, match='0.002 s apart.*sample period is 0.001 s') as exc:
        identify_friction(read_csv_motion(trace), IdentificationModel.from_scenario(default_scenario))
    _message(exc)


def test_model_table_file_is_what_the_tool_writes(tmp_path, default_result):
    from qg_common.friction_table_file import write_table_csv
    path = tmp_path / 'table.csv'
    write_table_csv(path, default_result.displacement_m, default_result.torque_nm,
                    default_result.provenance(motion='test', date='2026-01-01'))
    table = load_table(path)
    assert table.values_nm == default_result.torque_nm.tolist()
    text = path.read_text()
    assert '# source: identified from run' in text and '2026-01-01' in text
    assert 'residual RMS' in text and '# motion: test' in text
    # The bundled scenarios are untouched by all this.
    assert (scenario_directory() / 'friction_tables' / 'paper_simulation.csv').is_file()


# -- the experiment scenario: measured, no threshold of the brief -----------------------------
@pytest.fixture(scope='module')
def experiment():
    scenario = load_scenario(scenario_directory() / 'experiment.yaml')
    run = identification_run(scenario)
    return scenario, run, identify(run, scenario)


def test_experiment_identification_follows_the_stage_s_friction(experiment):
    """The two-inertia stage's friction (30 % on the motor side, seeing the screw's wind-up)
    is not the formula's branch of the table displacement; the identification recovers what
    the stage really has, the period mean of its friction, and the direction offset."""
    scenario, run, result = experiment
    tc = scenario.plant.friction.coulomb_torque_nm
    samples = result.samples
    truth = samples.direction * run.friction_nm[samples.period]
    assert np.sqrt(np.mean((samples.torque_nm - truth) ** 2)) < 0.005 * tc
    assert result.coulomb_torque_nm == pytest.approx(tc, rel=0.01)
    assert result.direction_offset_nm == pytest.approx(
        scenario.plant.friction.tc_positive_nm - scenario.plant.friction.tc_negative_nm, abs=0.02)


def test_experiment_identified_table_cuts_the_inverse_response(experiment):
    scenario, _, result = experiment
    table = FrictionTable(result.displacement_m, result.torque_nm)

    def inverse(friction_table):
        run = simulate(scenario, 'conventional', friction_table=friction_table)
        return max(m.inverse_peak_m for m in reversal_metrics(run, scenario.sample_period_s))

    assert inverse(table) < 0.5 * inverse(scenario_friction_table(scenario))
