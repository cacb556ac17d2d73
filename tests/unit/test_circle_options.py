"""What the options of ``scripts/circle_test.py`` do (one short run with them all, in process
of the study, no node graph): each shows in the summary it writes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from qg_common.scenario import scenario_directory

REPO = Path(__file__).resolve().parents[2]
FEEDS, CHECK, TUNING = (2000.0, 4000.0), 3000.0, 4000.0      # mm/min
RADIUS_MM, TURNS, LEAD_ARC_DEG = 20.0, 1, 30.0


@pytest.fixture(scope='module')
def summary(tmp_path_factory):
    """Two tuned feeds and one checked, clockwise, R 20 mm, one turn, 30 degree ramps, the
    step of the faster feed, no figures, and the X axis' scenario for Y too."""
    out = tmp_path_factory.mktemp('circle')
    x_as_y = out / 'x_as_y.yaml'                 # the X axis' plant, on the Y axis
    x_as_y.write_text((scenario_directory() / 'circle_x.yaml').read_text()
                      .replace('\n  axis: x ', '\n  axis: y ', 1)
                      .replace('friction_tables/', f'{scenario_directory()}/friction_tables/'))
    done = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'circle_test.py'), '--quiet', '--out', str(out),
         '--json', str(out / 's.json'), '--feeds', *map(str, FEEDS), '--check-feeds', str(CHECK),
         '--directions', 'cw', '--radius-mm', str(RADIUS_MM), '--turns', str(TURNS),
         '--lead-arc-deg', str(LEAD_ARC_DEG), '--tuning-feed', str(TUNING), '--no-figures',
         '--y-scenario', str(x_as_y)],
        capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads((out / 's.json').read_text()), out


def test_the_feeds_radius_and_direction(summary):
    data, _ = summary
    assert data['radius_mm'] == RADIUS_MM
    assert [f['feed_mm_min'] for f in data['feeds']] == sorted([*FEEDS, CHECK])
    for feed in data['feeds']:
        assert feed['direction'] == 'cw'
        # a = v^2 / R on the circle of the radius asked
        assert feed['acceleration_m_s2'] == pytest.approx((feed['feed_mm_min'] / 6e4) ** 2
                                                          / (RADIUS_MM * 1e-3), rel=1e-12)


def test_a_check_feed_is_run_but_not_tuned(summary):
    data, _ = summary
    tuned = {f['feed_mm_min']: f['tuned'] for f in data['feeds']}
    assert tuned == {FEEDS[0]: True, FEEDS[1]: True, CHECK: False}
    checked = next(f['acceleration_m_s2'] for f in data['feeds'] if f['feed_mm_min'] == CHECK)
    table = {row['acceleration_m_s2'] for row in data['tuning_table']}
    assert len(table) == len(FEEDS) and checked not in table
    assert set(next(f for f in data['feeds'] if not f['tuned'])['cases']) >= {'proposed_table'}


def test_one_turn_reverses_each_axis_once_each_way(summary):
    """One turn after the lead-in: each axis reverses twice (once each way), one of them
    inside the evaluated turn."""
    data, _ = summary
    assert data['turns'] == TURNS and data['lead_arc_deg'] == LEAD_ARC_DEG
    rows = [r for r in data['tuning_table'] if r['acceleration_m_s2'] == max(
        row['acceleration_m_s2'] for row in data['tuning_table'])]
    assert {(r['axis'], r['direction']) for r in rows} == {(a, d) for a in 'xy' for d in (-1, 1)}
    for feed in data['feeds']:
        for axis in ('x', 'y'):
            assert 1 <= len(feed['cases']['conventional']['axes'][axis]['reversals']) <= 2 * TURNS


def test_the_tuning_feed_s_step_is_the_fixed_one(summary):
    """proposed runs the step tuned at --tuning-feed at every feed; the table gives each feed
    its own: at the tuning feed the two are one run, at the other tuned feed they differ."""
    data, _ = summary
    assert data['tuning_feed_mm_min'] == TUNING
    cases = {f['feed_mm_min']: f['cases'] for f in data['feeds']}
    assert cases[TUNING]['proposed'] == cases[TUNING]['proposed_table']
    other = FEEDS[0]
    assert cases[other]['proposed'] != cases[other]['proposed_table']


def test_no_figures(summary):
    data, out = summary
    assert data['figures'] == [] and not list(out.rglob('*.png'))


def test_the_y_scenario_is_the_y_axis_plant(summary):
    """With the X axis' scenario for Y both axes are one plant: the time-offset trials (the
    same offsets tried on each) give the same glitch on both (the bundled circle_y's differs)."""
    data, _ = summary
    x, y = data['time_offset_trials']['x'], data['time_offset_trials']['y']
    assert x[0]['offset_s'] == y[0]['offset_s'] == 0.0
    assert x[0]['glitch_um'] == pytest.approx(y[0]['glitch_um'], rel=1e-3)


def test_without_quick_the_learned_case_runs_at_every_feed_check_feed_included(summary):
    """The learned correction, learned at the tuned feeds and interpolated at the check feed,
    is a case of every feed (--quick leaves it out: test_circle_study); on this short one-turn
    circle it never makes the glitch or the inverse response worse than the conventional
    compensation (+1 nm). What it removes at the default feeds: docs/guides/circle.md."""
    data, _ = summary
    for feed in data['feeds']:
        learned, conventional = feed['cases']['learned_correction'], feed['cases']['conventional']
        assert learned['max_inverse_um'] <= conventional['max_inverse_um'] + 1e-3, feed
        assert learned['max_glitch_um'] <= conventional['max_glitch_um'] + 1e-3, feed
    assert set(data['learning']) == {f'{f:.0f}' for f in FEEDS}       # learned where tuned
