"""ISO 230-4 metrics, the tuner over acceleration, and scripts/circle_test.py end to end (short
run): the table removes the inverse response at every feed without a larger glitch."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qg_controller.step_injection import load_step_injection_table
from qg_tuner.acceleration_table import samples_since_reversal
from qg_tuner.circular_test import circular_deviation, least_squares_circle, polar_figure
from qg_tuner.errors import TuningError

REPO = Path(__file__).resolve().parents[2]
ENCODER_M = 1e-9            # one count: differences below it are not measurable


def test_least_squares_circle_recovers_centre_and_radius():
    rng = np.random.default_rng(3)
    theta = np.linspace(0.0, 2 * math.pi, 2000, endpoint=False)
    centre, radius = (-17.677e-3, 17.677e-3), 25e-3
    noise = 50e-9 * rng.standard_normal(theta.size)
    x = centre[0] + (radius + noise) * np.cos(theta)
    y = centre[1] + (radius + noise) * np.sin(theta)
    fit = least_squares_circle(x, y)
    assert fit.centre_x_m == pytest.approx(centre[0], abs=5e-9)
    assert fit.centre_y_m == pytest.approx(centre[1], abs=5e-9)
    assert fit.radius_m == pytest.approx(radius, abs=5e-9)
    # G about the least-squares centre ignores a centre offset; the nominal range does not
    dev = circular_deviation(x + 2e-6, y, radius, centre)
    assert dev.circular_deviation_m == pytest.approx(np.ptp(noise), rel=1e-2)
    assert dev.nominal_range_m > 3.9e-6
    # an out-of-roundness of +-1 um at 2 per turn: G = 2 um about any centre
    wobble = radius + 1e-6 * np.cos(2 * theta)
    dev = circular_deviation(wobble * np.cos(theta), wobble * np.sin(theta), radius)
    assert dev.circular_deviation_m == pytest.approx(2e-6, rel=1e-6)
    with pytest.raises(TuningError):
        least_squares_circle([0.0, 1.0], [0.0, 1.0])


def test_samples_since_reversal_rebases_tau_on_the_grid():
    ts = 1e-3
    tau = np.array([0.0, 1, 2, 3, 0.7, 1.7, 2.7, 0.2, 1.2]) * ts
    direction = np.array([1, 1, 1, 1, -1, -1, -1, 1, 1])
    grid = samples_since_reversal(tau, direction, ts)
    assert np.allclose(grid / ts, [0, 1, 2, 3, 0, 1, 2, 0, 1])


def test_polar_figure_renders(tmp_path):
    theta = np.linspace(0, 2 * math.pi, 400)
    dev = 0.3e-6 * np.exp(-((theta - 0.05) / 0.02) ** 2)
    path = polar_figure([('test', 'ccw', {'conventional': (theta, dev)})], tmp_path / 'p.png')
    assert path.stat().st_size > 10000


@pytest.fixture(scope='module')
def summary(tmp_path_factory):
    """scripts/circle_test.py --quick: three feeds (a over a factor of 4), one turn, ccw."""
    out = tmp_path_factory.mktemp('circle')
    json_path = out / 'summary.json'
    done = subprocess.run([sys.executable, str(REPO / 'scripts' / 'circle_test.py'), '--quick',
                           '--quiet', '--out', str(out), '--json', str(json_path)],
                          capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert done.returncode == 0, done.stderr[-2000:]
    data = json.loads(json_path.read_text())
    data['_stdout'] = done.stdout
    return data


def test_the_summary_has_the_documented_shape(summary):
    assert summary['radius_mm'] == 25.0
    accelerations = sorted({f['acceleration_m_s2'] for f in summary['feeds']})
    assert accelerations[-1] / accelerations[0] == pytest.approx(4.0)
    for feed in summary['feeds']:
        assert feed['direction'] in ('ccw', 'cw')
        assert feed['acceleration_m_s2'] == pytest.approx((feed['feed_mm_min'] / 6e4) ** 2 / 0.025)
        # --quick leaves the learned case out (test_circle_options' run has it)
        assert set(feed['cases']) == {'none', 'conventional', 'proposed', 'proposed_table',
                                      'time_offset', 'time_offset_and_step'}
        for case in feed['cases'].values():
            assert {'circular_deviation_um', 'max_glitch_um', 'max_inverse_um'} <= set(case)
            for axis in ('x', 'y'):
                assert case['axes'][axis]['limited_samples'] == 0
                assert len(case['axes'][axis]['reversals']) >= 2          # both directions
    rows = summary['tuning_table']
    assert {(r['axis'], r['direction']) for r in rows} == {(a, d) for a in 'xy' for d in (-1, 1)}
    assert len(rows) == 2 * 2 * len(accelerations)
    for r in rows:
        assert set(r) >= {'axis', 'direction', 'acceleration_m_s2', 'tau_s', 'g_s_a'}
        assert r['g_s_a'] > 0.0 and r['tau_s'] > 0.0
    for path in summary['table_files'].values():
        table = load_step_injection_table(path)
        assert len(table.rows()) == 2 * len(accelerations)
    assert 'circular deviation' in summary['_stdout']


def axis_values(summary, case, key):
    """{(feed, direction, axis): value} of one case."""
    return {(f['feed_mm_min'], f['direction'], a): f['cases'][case]['axes'][a][key]
            for f in summary['feeds'] for a in ('x', 'y')}


def test_the_table_removes_the_inverse_response_at_every_feed(summary):
    """>= 80 % of the conventional inverse response of each axis removed, glitch <= +5 %."""
    conv_inv = axis_values(summary, 'conventional', 'max_inverse_um')
    conv_glitch = axis_values(summary, 'conventional', 'max_glitch_um')
    table_inv = axis_values(summary, 'proposed_table', 'max_inverse_um')
    table_glitch = axis_values(summary, 'proposed_table', 'max_glitch_um')
    for key in conv_inv:
        assert conv_inv[key] > 0.1, key                    # there is an inverse response
        assert table_inv[key] <= 0.2 * conv_inv[key], key
        assert table_glitch[key] <= 1.05 * conv_glitch[key], key


def test_away_from_the_tuning_feed_the_table_beats_the_fixed_step(summary):
    """No more inverse response than the fixed step (within one encoder count); below the tuning
    feed a smaller circular deviation (the fixed step arrives before the slower glitch's peak and
    deepens it), above it the same within the radius' resolution."""
    tuning = summary['tuning_feed_mm_min']
    fixed = axis_values(summary, 'proposed', 'max_inverse_um')
    table = axis_values(summary, 'proposed_table', 'max_inverse_um')
    others = [k for k in table if k[0] != tuning]
    assert others
    for key in others:
        assert table[key] <= fixed[key] + ENCODER_M * 1e6, key
    for feed in summary['feeds']:
        cases = feed['cases']
        table_g = cases['proposed_table']['circular_deviation_um']
        fixed_g = cases['proposed']['circular_deviation_um']
        if feed['feed_mm_min'] == tuning:
            assert cases['proposed_table'] == cases['proposed']     # the same step
        elif feed['feed_mm_min'] < tuning:
            assert table_g < fixed_g      # the early fixed step deepened the glitch there
        else:
            # Both leave the inverse response at the encoder's count and G is the glitch: equal
            # within the radius' resolution (two 1 nm-quantized axes).
            assert table_g <= fixed_g + 2 * ENCODER_M * 1e6


def test_the_time_offset_cases_on_the_circle(summary):
    """Measured (docs/guides/circle.md): the tuned offset (0.5 ms on both axes, the ZOH's half period) leaves
    under a tenth of the conventional inverse response and glitch on every axis and feed; a step
    table tuned on top of its error leaves no more inverse response than the offset alone."""
    assert set(summary['time_offset_s']) == {'x', 'y'}
    for axis, offset in summary['time_offset_s'].items():
        assert 0.0 < offset <= 1e-3, (axis, offset)
        trials = summary['time_offset_trials'][axis]
        assert trials[0]['offset_s'] == 0.0 and len(trials) >= 2
    conv_inv = axis_values(summary, 'conventional', 'max_inverse_um')
    conv_glitch = axis_values(summary, 'conventional', 'max_glitch_um')
    offset_inv = axis_values(summary, 'time_offset', 'max_inverse_um')
    offset_glitch = axis_values(summary, 'time_offset', 'max_glitch_um')
    both_inv = axis_values(summary, 'time_offset_and_step', 'max_inverse_um')
    for key in conv_inv:
        assert offset_inv[key] < 0.1 * conv_inv[key], key
        assert offset_glitch[key] < 0.1 * conv_glitch[key], key
        assert both_inv[key] <= offset_inv[key] + ENCODER_M * 1e6, key


def test_both_axes_search_their_offsets_in_shared_runs_as_each_would_alone():
    """The circle's time-offset trials: one run holds both axes' next trial (an axis' error
    depends on its own offset only), so the search takes half the runs and finds, trial for
    trial, what each axis' search alone finds; the run at offset 0 is the conventional case's."""
    from qg_stack.circle import load_circle_scenarios, simulate_circle
    from qg_stack.circle_study import TUNING_WINDOW_S, _tune_offsets, circle_at
    from qg_tuner.time_offset import tune_time_offset
    circle = circle_at(load_circle_scenarios(), 25e-3, 3.0, 'ccw', 2, 22.5)
    ts = circle.x.sample_period_s
    conventional = simulate_circle(circle, 'conventional', settle_s=TUNING_WINDOW_S)
    runs = []

    def runner(*args, **kwargs):
        runs.append(dict(kwargs['friction_table_time_offsets_s']))
        return simulate_circle(*args, **kwargs)

    shared = _tune_offsets(circle, TUNING_WINDOW_S, runner, conventional.axes, lambda _: None)
    for axis in ('x', 'y'):
        alone = tune_time_offset(
            lambda offset_s, axis=axis: simulate_circle(
                circle, 'conventional', settle_s=TUNING_WINDOW_S,
                friction_table_time_offsets_s={axis: offset_s}).axes[axis], ts)
        assert shared[axis].offset_s == alone.offset_s
        assert [(t.offset_s, t.measure_m, t.glitch_m, t.inverse_m) for t in shared[axis].trials] \
            == [(t.offset_s, t.measure_m, t.glitch_m, t.inverse_m) for t in alone.trials]
    assert len(runs) == max(len(t.trials) for t in shared.values()) - 1 >= 2
    assert set(runs[0]) == {'x', 'y'}


@pytest.mark.parametrize('bad', [['--feeds', '-5'], ['--x-scenario', '/no/such/circle_x.yaml']],
                         ids=['feed', 'scenario'])
def test_a_mistake_with_graph_is_one_line_before_any_node_starts(tmp_path, bad):
    done = subprocess.run([sys.executable, str(REPO / 'scripts' / 'circle_test.py'), '--graph',
                           '--quick', '--out', str(tmp_path), *bad],
                          capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), done.stderr
    assert 'node graph' not in done.stdout and not (tmp_path / 'graph').exists()
