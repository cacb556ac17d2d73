"""What the options of the short scripts do, in-process: scripts/calibrate_friction.py's grid,
scripts/learning_study.py's figure and numbers."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from recordings import write_csv

from qg_stack.closed_loop import simulate
from qg_tuner import cli

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'scripts'))

import calibrate_friction  # noqa: E402


def test_the_calibration_grid_is_the_one_asked_and_its_curve_tunes_as_the_tuner(
        tmp_path, scenario, capsys):
    """--d-pr-um and --n: one row per pair, in order; the row of the default scenario's own
    curve gives the step the tuner command finds on that scenario's one-cycle run."""
    f = scenario.friction_model
    d_um, n = f.pre_rolling_displacement_m * 1e6, f.shape_exponent
    assert calibrate_friction.main(['--d-pr-um', f'{0.8 * d_um:g},{d_um:g}', '--n', f'{n:g}']) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert [(float(r[0]), float(r[1])) for r in rows] == [(pytest.approx(0.8 * d_um), n),
                                                          (pytest.approx(d_um), n)]
    one_cycle = simulate(scenario.with_reference(cycles=1), 'conventional')
    code, tuned = cli.run(cli.parse_args([str(write_csv(tmp_path / 'one.csv', one_cycle)),
                                          '--dry-run']), say=lambda line: None)
    assert code == 0
    step = next(row for row in tuned if row['direction'] == -1)
    assert float(rows[1][2]) == pytest.approx(step['tau_s'] * 1e3, abs=0.05)
    assert float(rows[1][3]) == pytest.approx(step['g_s_a'], abs=5e-5)
    assert float(rows[0][3]) != float(rows[1][3])


def test_the_learning_study_draws_its_figure_and_writes_its_numbers(tmp_path, capsys):
    """scripts/learning_study.py --figure PNG --json PATH: the three panels (a PNG as tall as
    its 9 x 11 in figure), and the numbers it printed."""
    from matplotlib.image import imread

    from qg_stack.learning_study import main
    png, numbers = tmp_path / 'study.png', tmp_path / 'study.json'
    assert main(['--figure', str(png), '--json', str(numbers)]) == 0
    printed = capsys.readouterr().out
    assert f'figure: {png}' in printed and f'numbers: {numbers}' in printed
    height, width = imread(png).shape[:2]
    assert height / width == pytest.approx(11 / 9, rel=0.1)
    data = json.loads(numbers.read_text())
    for step in data['single_steps']:
        assert f'{step["name"]:<16}{step["tau_ms"]:>7.0f}{step["g_s_a"]:>8.4f}' in printed
