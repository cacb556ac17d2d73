"""Issue 13 / 17 pieces of run_stack: the table's deviation, the node's time-offset parameter,
panel (c), the sweep's offset cases."""


import pytest

from qg_common.scenario import load_scenario


def test_the_models_own_table_deviates_from_the_plant_by_its_interpolation_only():
    from qg_stack.friction_fidelity import table_error_fraction_of_tc
    scenario = load_scenario()
    err = table_error_fraction_of_tc(scenario, scenario.controller.friction_table_file)
    # 0.1 um linear interpolation of the branch: |T''| h^2 / 8 at most, |T''| largest at the
    # reversal, 2 Tc n (n - 1) / d_pr^2
    n = scenario.friction_model.shape_exponent
    h_over_d_pr = (scenario.controller.friction_table_resolution_m
                   / scenario.friction_model.pre_rolling_displacement_m)
    assert 0.0 <= err < 2.0 * n * (n - 1) * h_over_d_pr ** 2 / 8 + 1e-9


def test_a_wrong_table_is_measured_as_such(tmp_path):
    from qg_common.friction_table_file import write_table_csv
    from qg_stack.friction_fidelity import table_error_fraction_of_tc
    scenario = load_scenario()
    path = tmp_path / 'flat.csv'
    write_table_csv(path, [0.0, 10e-6], [-3.4, 3.4])      # a straight line from -Tc to +Tc
    err = table_error_fraction_of_tc(scenario, path)
    # the branch lies above the chord by 2 Tc ((1 - (1 - u)^n) - u), u = d / d_pr, largest
    # where n (1 - u)^(n - 1) = 1: 2 Tc n^(-1/(n-1)) (1 - 1/n) (Tc/2 for n = 2)
    n = scenario.friction_model.shape_exponent
    assert err == pytest.approx(2.0 * n ** (-1.0 / (n - 1.0)) * (1.0 - 1.0 / n), rel=1e-3)


def test_the_controller_declares_the_time_offset_settable_live_within_0_to_10_ms():
    pytest.importorskip('rclpy')
    from qg_controller.node import PARAMETERS
    spec = next(s for s in PARAMETERS if s.name == 'friction_table_time_offset_s')
    assert spec.default == 0.0 and not spec.read_only
    assert spec.float_range == (0.0, 0.01)


def test_compensation_figure_is_drawn(tmp_path):
    import numpy as np

    from qg_recording.axis_recording import AxisRecording
    from qg_tuner.figures import compensation_figure
    t = np.arange(1000) * 1e-3
    case = AxisRecording(t_s=t, reference_m=0 * t, error_m=0 * t,
                     current_friction_compensation_a=np.sign(t - 0.5),
                     current_step_injection_a=0.1 * (t > 0.509))
    path = compensation_figure({'conventional': case, 'time_offset_and_step': case}, 0.5,
                               tmp_path / 'c.png')
    assert path.stat().st_size > 1000


def test_sweep_time_offset_cases_on_the_default_scenario_reduce_the_inverse_response():
    """Measured in process (the nominal case of the sweep): the offset and the offset + step
    both leave less inverse response than the conventional compensation, glitch not larger."""
    import yaml

    from qg_common.scenario import default_scenario_path
    from qg_stack.sweep import Mismatch, run_case
    scenario = load_scenario()
    row = run_case(yaml.safe_load(default_scenario_path().read_text()),
                   Mismatch('nominal', '', 1.0, {}), retune_above=1e9, retune_relaxation='inverse')
    assert 0.0 < row.offset_s <= scenario.sample_period_s
    assert row.offset_inverse < 0.2 * row.conv_inverse
    assert row.offset_glitch <= row.conv_glitch * (1 + 1e-9)
    assert row.offset_step_inverse <= row.offset_inverse + 1e-9
    assert row.offset_step_glitch <= row.conv_glitch * 1.05
    from qg_stack.sweep_report import offset_table, summary
    assert 'nominal' in offset_table([row]).splitlines()[1]
    assert summary([row])[0]['time_offset']['offset_s'] == row.offset_s


def test_sweep_leaves_the_time_offset_out_where_there_is_no_inverse_response():
    """D = 1.25 D_n on the default: the conventional run has no inverse lobe, so there is no
    offset to tune (the sweep's row says '-', the sweep goes on)."""
    import yaml

    from qg_common.scenario import default_scenario_path
    from qg_stack.closed_loop import simulate
    from qg_stack.sweep import InProcessCases, Mismatch, scenario_for
    from qg_tuner.tuning import TuningError
    mismatch = Mismatch('D/D_n', '1.25', 1.25, {'viscosity_nms_per_rad': 0.125})
    scenario = scenario_for(yaml.safe_load(default_scenario_path().read_text()), mismatch)
    with pytest.raises(TuningError):
        InProcessCases(scenario).tune_time_offset(simulate(scenario, 'conventional'))


def test_default_run_reproduces_the_papers_tuned_step():
    """Section V-A: 0.1379 A at 0.509 s (9 ms after the 0.5 s reversal). The tuner's defaults
    (eq. (10) over the inverse lobe) on the in-process conventional run of the default scenario
    (2 cycles, its three reversals pooled; Tc 3.4 N m, the paper's 10 um pre-rolling region, the
    calibrated n = 7.5). Measured: 9 ms, 0.1366 A (-0.9 %); the 0.5 s reversal alone 0.1367 A."""
    from recordings import trace_of_run

    from qg_stack.closed_loop import simulate
    from qg_tuner.tune_recording import loop_from_scenario, tune_recording
    scenario = load_scenario()
    assert scenario.friction_model.coulomb_torque_nm == 3.4
    assert scenario.friction_model.pre_rolling_displacement_m == 10e-6
    report = tune_recording(trace_of_run(simulate(scenario, 'conventional')),
                            loop_from_scenario(scenario))
    assert report.reversal_times_s(-1) == pytest.approx([0.5, 1.5])
    for result in report.results.values():
        assert abs(result.tau_s - 0.009) <= 0.001 + 1e-9
        assert result.g_s_a == pytest.approx(0.1379, rel=0.03)
        assert not result.relaxed


def test_run_stack_friction_table_option(tmp_path):
    pytest.importorskip('rclpy')
    from qg_stack.run_stack import parse_args
    assert parse_args([]).friction_table == 'identified'
    assert parse_args(['--friction-table', 'model']).friction_table == 'model'
    table = tmp_path / 't.csv'
    table.write_text('x')
    assert parse_args(['--friction-table', str(table)]).friction_table == str(table)
    with pytest.raises(SystemExit):
        parse_args(['--friction-table', str(tmp_path / 'missing.csv')])
