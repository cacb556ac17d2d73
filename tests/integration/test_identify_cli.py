"""The identify command as a user runs it: a bag of /encoder + /current_command (written by
rosbags' Writer, not by qg's recorder) or a CSV trace in, the controller's table file out;
bad input one ``error:`` line, exit 2, nothing written. No ROS nodes, no DDS."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from identification_data import identification_run, write_identification_bag, write_identification_csv

from qg_common.scenario import load_scenario
from qg_controller.friction_table import load_table
from qg_plant_sim.friction import reversal_branch_torque_nm


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


@pytest.fixture(scope='module')
def run(scenario):
    return identification_run(scenario)


@pytest.fixture(scope='module')
def bag(tmp_path_factory, run, scenario):
    return write_identification_bag(tmp_path_factory.mktemp('bags') / 'identification', run,
                                    scenario.sample_period_s)


def identify(args, cwd):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([sys.executable, '-m', 'qg_tuner.identify_cli', *map(str, args)],
                          env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          universal_newlines=True, timeout=180)


def test_identifies_a_table_the_controller_reads(tmp_path, bag, scenario):
    out, figure, report = tmp_path / 'table.csv', tmp_path / 'fit.png', tmp_path / 'fit.json'
    result = identify([bag, '--out', out, '--figure', figure, '--json', report], tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ''
    assert 'residual RMS' in result.stdout and 'direction difference' in result.stdout
    table = load_table(out)
    f = scenario.plant.friction
    d = np.arange(0.0, 10e-6 + 1e-12, 1e-8)
    truth = reversal_branch_torque_nm(d, f.coulomb_torque_nm, f.pre_rolling_displacement_m,
                                      f.shape_exponent)
    identified = np.array([table.branch_nm(v) for v in d])
    assert np.max(np.abs(identified - truth)) < 0.02 * f.coulomb_torque_nm
    assert np.allclose(np.diff(table.displacement_m), 1e-7)
    header = [line for line in out.read_text().splitlines() if line.startswith('#')]
    text = '\n'.join(header)
    assert f'identified from {bag}' in text                  # the bag
    assert 'motion recorded: measured stroke 100 um' in text   # the motion
    assert 'residual RMS' in text and 'of Tc' in text          # the residual
    assert re.search(r'by qg_tuner.identify_cli, \d{4}-\d\d-\d\dT\d\d:\d\d', text)  # the date
    assert figure.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = json.loads(report.read_text())
    assert summary['reversals_used'] == {'to_positive': 3, 'to_negative': 4}
    assert summary['coulomb_torque_nm'] == pytest.approx(3.4, rel=0.005)
    assert summary['table']['torque_nm'] == table.values_nm
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fit.json', 'fit.png', 'table.csv']


def test_csv_trace(tmp_path, run, bag):
    trace = write_identification_csv(tmp_path / 'drive trace.csv', run,
                                     header='t,x,i', order=('t_s', 'position_m', 'current_total_a'))
    out = tmp_path / 'from_csv.csv'
    result = identify([trace, '--csv', '--csv-columns', 't,i,x', '--out', out], tmp_path)
    assert result.returncode == 0, result.stderr
    from_bag = tmp_path / 'from_bag.csv'
    assert identify([bag, '--out', from_bag], tmp_path).returncode == 0
    np.testing.assert_allclose(load_table(out).values_nm, load_table(from_bag).values_nm,
                               rtol=0, atol=1e-9)


def test_print_motion(tmp_path):
    result = identify(['--print-motion'], tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'amplitude_m: 5e-05' in result.stdout and 'frequency_hz: 0.5' in result.stdout
    assert 'cycles: 4' in result.stdout


def _short_bag(path, run, scenario, **kwargs):
    return write_identification_bag(path, run, scenario.sample_period_s, **kwargs)


@pytest.mark.parametrize('case', ['missing bag', 'missing topic', 'too short', 'no reversal',
                                  'too few repeats', 'nan', 'not a bag', 'bad csv'])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, case, run, scenario):
    data = tmp_path / 'data'
    data.mkdir()
    if case == 'missing bag':
        source, expected = data / 'nowhere', 'no such bag'
    elif case == 'missing topic':
        source = _short_bag(data / 'b', run, scenario, last=3000, topics=('/encoder',))
        expected = 'no topic /current_command'
    elif case == 'too short':
        source, expected = _short_bag(data / 'b', run, scenario, last=30), 'too short'
    elif case == 'no reversal':
        source = _short_bag(data / 'b', run, scenario, first=50, last=950)
        expected = 'velocity reversal'
    elif case == 'too few repeats':
        source, expected = _short_bag(data / 'b', run, scenario, last=2500), 'too few repeats'
    elif case == 'nan':
        position = run.position_m.copy()
        position[2000] = np.nan
        source = _short_bag(data / 'b', run, scenario, position_override=position)
        expected = 'NaN'
    elif case == 'not a bag':
        source = data / 'empty_folder'
        source.mkdir()
        expected = 'not a rosbag2 bag'
    else:
        source = data / 'trace.csv'
        source.write_text('time,current,position\n0.0,1.0,abc\n')
        expected = 'not a number'
    out = tmp_path / 'out' / 'table.csv'
    out.parent.mkdir()
    result = identify([source, '--out', out, '--figure', tmp_path / 'out' / 'fig.png',
                       '--json', tmp_path / 'out' / 'r.json'], tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), result.stderr
    assert expected in lines[0]
    assert result.stdout == ''
    assert list(out.parent.iterdir()) == []
