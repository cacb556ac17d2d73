"""What each option of the tuner command does (``python -m qg_tuner.cli``, in-process): the model
overrides move the tuned step as eq. (9)/(10) say, the tuning options change which e_c counts,
the reading options read the same numbers from other files. Each expectation is worked out
apart from the tuner: a scaling of P_n = R K_T / (J_n s^2 + D_n s), a rescaled time axis, a
cut window, the same trace written another way."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from foreign_recordings import renamed_topics, write_si_csv
from planted import K_Z
from recordings import planted_run, write_axis_bag, write_csv

from qg_stack.closed_loop import simulate
from qg_tuner import cli
from qg_tuner.step_response import unit_step_error


@pytest.fixture(scope='module')
def conventional(scenario):
    return simulate(scenario, 'conventional')


@pytest.fixture(scope='module')
def drive_csv(tmp_path_factory, conventional):
    """The run as a drive tool writes it: preamble, header with units, ';', decimal commas."""
    return write_csv(tmp_path_factory.mktemp('csv') / 'drive.csv', conventional)


@pytest.fixture(scope='module')
def si_csv(tmp_path_factory, conventional):
    """The same run plainly: ',' and '.', SI units, one header row."""
    return write_si_csv(tmp_path_factory.mktemp('csv') / 'si.csv', conventional)


def tune(recording, *options):
    """(exit code, {direction: JSON row}, the error lines) of the command on ``recording``."""
    errors = []
    code, rows = cli.run(cli.parse_args([str(recording), '--dry-run', *map(str, options)]),
                         say=lambda line: None, warn=errors.append)
    return code, {row['direction']: row for row in rows}, errors


def tuned(recording, *options):
    code, rows, errors = tune(recording, *options)
    assert code == 0, errors
    return rows


def step(rows, direction=-1):
    return rows[direction]['tau_s'], rows[direction]['g_s_a']


# -- the closed loop of eq. (9) ---------------------------------------------------------------

def scaled(model, factor):
    """Options that scale P_n = R K_T / (J s^2 + D s) by 1/factor: J and D together, or K_T,
    or R alone (the PID is designed on P_n, so e_us scales by 1/factor and g_s by factor)."""
    j, d = model.inertia_kgm2, model.viscosity_nms_per_rad
    return {'inertia and viscosity': ['--inertia', factor * j, '--viscosity', factor * d],
            'their long names': ['--inertia-kgm2', factor * j, '--viscosity-nms-per-rad',
                                 factor * d],
            'torque constant': ['--torque-constant', model.torque_constant_nm_per_a / factor],
            'its long name': ['--torque-constant-nm-per-a', model.torque_constant_nm_per_a / factor],
            'lead': ['--lead', model.lead_m_per_rad / factor],
            'its long name too': ['--lead-m-per-rad', model.lead_m_per_rad / factor]}


@pytest.mark.parametrize('which', ['inertia and viscosity', 'their long names', 'torque constant',
                                   'its long name', 'lead', 'its long name too'])
@pytest.mark.parametrize('factor', [2.0, 0.5])
def test_a_plant_gain_scales_g_s_and_keeps_tau_s(drive_csv, model, which, factor):
    base = step(tuned(drive_csv))
    tau_s, g_s = step(tuned(drive_csv, *scaled(model, factor)[which]))
    assert tau_s == base[0]
    assert g_s == pytest.approx(factor * base[1], rel=1e-9)


def test_the_viscosity_enters_the_loop(drive_csv, model):
    """J_n alone doubled is not a gain of P_n (D_n / J_n changes): g_s is not quite doubled,
    so the exact doubling above needs --viscosity to reach the loop."""
    base = step(tuned(drive_csv))[1]
    alone = step(tuned(drive_csv, '--inertia', 2 * model.inertia_kgm2))[1]
    assert abs(alone / base - 2.0) > 1e-3
    assert tuned(drive_csv, '--viscosity', 0)[-1]['g_s_a'] != base


@pytest.mark.parametrize('step_model', ['continuous', 'sampled'])
def test_twice_the_bandwidth_on_twice_as_fast_a_trace(drive_csv, step_model):
    """With D_n = 0 the loop of bandwidth 2F on a time axis halved is that of F scaled: e_us(t)
    = (R K_T / J) / w^2 h(w t) (and Tustin's discrete loop keeps w Ts), so g_s is 4 times and
    tau_s half. --time-scale: the file's 'ms' read as 0.5 ms."""
    slow = tuned(drive_csv, '--viscosity', 0, '--bandwidth-hz', 20, '--step-model', step_model)
    fast = tuned(drive_csv, '--viscosity', 0, '--bandwidth-hz', 40, '--step-model', step_model,
                 '--time-scale', 0.0005)
    assert fast[-1]['sample_period_s'] == pytest.approx(0.5e-3, rel=1e-12)
    assert fast[-1]['tau_s'] == pytest.approx(slow[-1]['tau_s'] / 2, rel=1e-9)
    assert fast[-1]['g_s_a'] == pytest.approx(4 * slow[-1]['g_s_a'], rel=1e-9)
    assert fast[-1]['step_model'] == step_model


def test_the_sampled_step_model_is_the_discrete_loop(scenario, design, model, drive_csv):
    """--step-model sampled: e_us of the sampled loop, whose first samples differ from the
    continuous model's (a zero-order hold delays the current): another g_s, within 15 %."""
    continuous = unit_step_error(design, model, 1e-3, 50, 'continuous')
    sampled = unit_step_error(design, model, 1e-3, 50, 'sampled')
    assert not np.allclose(continuous, sampled)
    a, b = tuned(drive_csv)[-1], tuned(drive_csv, '--step-model', 'sampled')[-1]
    assert b['step_model'] == 'sampled' and a['step_model'] == 'continuous'
    assert b['g_s_a'] != a['g_s_a'] and b['g_s_a'] == pytest.approx(a['g_s_a'], rel=0.15)


def test_the_encoder_resolution_sets_the_floor_and_the_rounding(drive_csv):
    """--resolution-m: the grid the positions are checked on, one count the noise floor, half a
    count the rounding interval; a grid the positions do not lie on is not taken as one."""
    rows = tuned(drive_csv, '--resolution-m', 1e-9)[-1]
    assert rows['quantized'] and rows['noise_floor_m'] == 1e-9 and rows['rounding_m'] == 0.5e-9
    coarse = tuned(drive_csv, '--resolution-m', 0.7e-9)[-1]
    assert not coarse['quantized'] and coarse['rounding_m'] == 0.0


# -- tuning ----------------------------------------------------------------------------------

def test_rounding_off_takes_the_samples_as_recorded(drive_csv):
    auto = tuned(drive_csv)[-1]
    off = tuned(drive_csv, '--rounding', 'off')[-1]
    assert off['rounding_m'] == 0.0 and auto['rounding_m'] == 0.5e-9
    assert off['g_s_a'] == pytest.approx(auto['g_s_as_recorded_a'], rel=1e-12)


def test_a_higher_noise_floor_ends_the_lobe_sooner(drive_csv):
    default = tuned(drive_csv)[-1]
    high = tuned(drive_csv, '--noise-floor-m', 20e-9)[-1]
    assert high['noise_floor_m'] == 20e-9 and default['noise_floor_m'] == 1e-9
    assert high['lobe_end_s'] < default['lobe_end_s']


@pytest.fixture(scope='module')
def planted_pair(tmp_path_factory, design, model):
    """A planted trace (planted.py) and one whose reversals to + have a 30 % larger lobe."""
    e_us = unit_step_error(design, model, 1e-3, 500, 'continuous')
    run = planted_run(e_us)
    e = run.error_m.copy()
    e[1000:1500] *= 1.3
    apart = replace(run, error_m=e, position_m=run.reference_m - e)
    folder = tmp_path_factory.mktemp('planted')
    return write_si_csv(folder / 'same.csv', run), write_si_csv(folder / 'apart.csv', apart)


def test_pooling(planted_pair):
    same, apart = planted_pair
    auto = tuned(apart, '--relaxation', 'none')
    assert not auto[1]['pooled_directions']
    assert auto[1]['g_s_a'] == pytest.approx(1.3 * auto[-1]['g_s_a'], rel=0.01)
    pooled = tuned(apart, '--relaxation', 'none', '--pool', 'all')
    assert pooled[1]['pooled_directions'] and pooled[1]['g_s_a'] == pooled[-1]['g_s_a']
    assert auto[1]['g_s_a'] > pooled[1]['g_s_a'] > auto[-1]['g_s_a']
    assert tuned(same)[1]['pooled_directions']
    assert not tuned(same, '--pool', 'per-direction')[1]['pooled_directions']


@pytest.fixture(scope='module')
def infeasible_csv(tmp_path_factory, design, model):
    """The planted trace plus a slow positive tail after each glitch's return (as
    test_tuning.infeasible_e_c): (10) over the window then asks a g_s that breaks (11)."""
    e_us = unit_step_error(design, model, 1e-3, 500, 'continuous')
    run = planted_run(e_us)
    k = np.arange(500, dtype=float)
    late = np.maximum(k - K_Z, 0.0)
    tail = np.where(k > K_Z, 50e-9 * (1.0 - np.exp(-late / 5.0)) * np.exp(-late / 60.0), 0.0)
    e = run.error_m.copy()
    for m in range(1, 4):
        d = -1 if m % 2 else 1
        e[m * 500:m * 500 + 500] += -d * tail[:min(500, e.size - m * 500)]
    tailed = replace(run, error_m=e, position_m=run.reference_m - e)
    return write_si_csv(tmp_path_factory.mktemp('infeasible') / 'tail.csv', tailed)


def test_each_relaxation(infeasible_csv):
    """none refuses; cutoff uses e_c only up to a cut (the same step as the window cut there
    with --window-s and no relaxation); inverse and glitch trade within their bounds."""
    code, _, errors = tune(infeasible_csv, '--eq10', 'window', '--relaxation', 'none')
    assert code == 2 and 'choose a relaxation' in errors[0] and len(errors) == 1
    cut = tuned(infeasible_csv, '--eq10', 'window')[-1]
    assert cut['relaxed'] and cut['relaxation'].startswith('cutoff ')
    cut_s = float(cut['relaxation'].split()[1])
    window = tuned(infeasible_csv, '--eq10', 'window', '--relaxation', 'none',
                   '--window-s', cut_s + 1e-3)[-1]
    assert not window['relaxed'] and step({-1: window}) == step({-1: cut})
    inverse = tuned(infeasible_csv, '--eq10', 'window', '--relaxation', 'inverse')[-1]
    assert inverse['relaxation'].startswith('inverse ')
    assert inverse['e_p_min_m'] >= -inverse['e_q_m'] * (1 + 1e-9)
    for tolerance in (0.1, 0.3):
        glitch = tuned(infeasible_csv, '--eq10', 'window', '--relaxation', 'glitch',
                       '--glitch-tolerance', tolerance)[-1]
        assert f'tolerance {tolerance * 100:.0f} %' in glitch['relaxation']
        assert glitch['e_p_min_m'] >= -(1 + tolerance) * glitch['e_q_m'] * (1 + 1e-9)
        assert glitch['e_p_max_m'] <= inverse['e_p_max_m'] + 1e-15


def test_a_hysteresis_larger_than_the_stroke_finds_no_reversal(drive_csv):
    code, _, errors = tune(drive_csv, '--hysteresis-m', 0.02)       # the stroke is 10 mm
    assert code == 2 and 'reversal' in errors[0]
    assert tuned(drive_csv, '--hysteresis-m', 1e-6)[-1]['n_reversals'] == 3


# -- reading ---------------------------------------------------------------------------------

def test_separators_and_decimal_commas_read_to_the_same_numbers(drive_csv, si_csv, tmp_path):
    """The drive tool's file (';', decimal commas, mm and ms in the header), read with its
    separator and decimal mark named, tunes as the plain SI file."""
    plain = tuned(si_csv)
    named = tuned(drive_csv, '--csv-delimiter', ';', '--csv-decimal', ',')
    assert step(named) == pytest.approx(step(plain), rel=1e-6)     # 12 decimals of a mm
    dotted = tmp_path / 'dots.csv'
    dotted.write_text(drive_csv.read_text().replace(',', '.').replace(';', '\t'))
    assert step(tuned(dotted, '--csv-delimiter', 'tab', '--csv-decimal', '.')) == \
        pytest.approx(step(plain), rel=1e-6)


def test_columns_by_index_skipped_rows_and_unit_scales(si_csv, tmp_path):
    """Columns swapped and unnamed, two junk lines on top, lengths in um and mm given by
    --reference-scale / --position-scale: the same step as the plain file."""
    plain = tuned(si_csv)
    t, r, x = np.loadtxt(si_csv, delimiter=',', skiprows=1).T
    path = tmp_path / 'odd.csv'
    rows = '\n'.join(f'{a:.17g},{b:.17g},{c:.17g}' for a, b, c in zip(x * 1e3, t, r * 1e6))
    path.write_text('exported by a scope\n#####\nc0,c1,c2\n' + rows + '\n')
    odd = tuned(path, '--csv-skip-rows', 2, '--csv-time-column', 1, '--csv-reference-column', 2,
                '--csv-position-column', 0, '--reference-scale', 'um', '--position-scale', 'mm')
    assert step(odd) == pytest.approx(step(plain), rel=1e-9)
    code, _, errors = tune(path, '--csv-time-column', 1, '--csv-reference-column', 2,
                           '--csv-position-column', 0)
    assert code == 2 and len(errors) == 1          # the junk lines are not skipped


def test_an_error_column_in_um(si_csv, tmp_path):
    plain = tuned(si_csv)
    t, r, x = np.loadtxt(si_csv, delimiter=',', skiprows=1).T
    path = tmp_path / 'error.csv'
    path.write_text('time,reference,error\n' + '\n'.join(
        f'{a:.17g},{b:.17g},{c:.17g}' for a, b, c in zip(t, r, (r - x) * 1e6)) + '\n')
    assert step(tuned(path, '--error-scale', 1e-6)) == pytest.approx(step(plain), rel=1e-6)
    assert step(tuned(path))[1] > 1e3 * step(plain)[1]     # read as metres: a million times


def test_a_sample_period_instead_of_a_time_column(si_csv, tmp_path):
    plain = tuned(si_csv)
    _, r, x = np.loadtxt(si_csv, delimiter=',', skiprows=1).T
    path = tmp_path / 'untimed.csv'
    path.write_text('reference,position\n' + '\n'.join(f'{a:.17g},{b:.17g}' for a, b in zip(r, x)) + '\n')
    untimed = tuned(path, '--csv-time-column', 'none', '--sample-period-s', 1e-3)
    assert step(untimed) == pytest.approx(step(plain), rel=1e-9)


def test_gaps_up_to_max_gap_samples_are_filled(tmp_path, conventional):
    keep = np.ones(conventional.t_s.size, dtype=bool)
    keep[505:510] = False                  # 5 samples lost in the first reversal's window
    bag = write_axis_bag(tmp_path / 'gappy', conventional, keep=keep)
    def reversals(rows):
        return [round(t, 6) for t in rows[-1]['reversal_times_s']]
    assert 0.5 not in reversals(tuned(bag))                # its window has a gap: left out
    assert 0.5 in reversals(tuned(bag, '--max-gap-samples', 5))


def test_any_mode_tunes_a_recording_in_another_mode(tmp_path, conventional):
    bag = write_axis_bag(tmp_path / 'proposed', conventional, mode='proposed')
    code, _, errors = tune(bag)
    assert code == 2 and 'conventional' in errors[0]
    assert step(tuned(bag, '--any-mode')) == step(tuned(write_axis_bag(tmp_path / 'conv',
                                                                       conventional)))


def test_the_time_field(tmp_path, conventional):
    """--time-field: the controller's step count (seconds per unit 1e-3 by --time-scale)
    instead of header.stamp, which this bag starts at 7 s."""
    bag = write_axis_bag(tmp_path / 'stamped', conventional, t0_ns=7_000_000_000)
    by_stamp = tuned(bag)[-1]
    by_step = tuned(bag, '--time-field', 'step', '--time-scale', 1e-3)[-1]
    assert by_stamp['time_origin_s'] == pytest.approx(7.0) and by_step['time_origin_s'] == 0.0
    assert step({-1: by_step}) == pytest.approx(step({-1: by_stamp}), rel=1e-9)


def test_the_namespace(tmp_path, conventional):
    """--namespace axis reads /axis/tracking_error (a graph started under a namespace)."""
    bag = write_axis_bag(tmp_path / 'plain', conventional)
    axis = renamed_topics(bag, tmp_path / 'axis', {'/tracking_error': '/axis/tracking_error'})
    code, _, errors = tune(axis)
    assert code == 2 and '/tracking_error' in errors[0]
    assert step(tuned(axis, '--namespace', 'axis')) == step(tuned(bag))


def test_csv_whatever_the_suffix(drive_csv, tmp_path):
    trace = tmp_path / 'trace.log'            # not .csv/.tsv/.txt/.dat: read as a bag
    trace.write_text(drive_csv.read_text())
    code, _, errors = tune(trace)
    assert code == 2 and len(errors) == 1
    assert step(tuned(trace, '--csv')) == step(tuned(drive_csv))
