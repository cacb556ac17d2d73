"""``tune --report`` and ``identify --report``: one self-contained HTML file (figures embedded,
nothing outside it); the tuner without rclpy writes its parameter file and says it did not
publish; the scenarios and friction tables are package data."""

from __future__ import annotations

import html
import re
import sys
from importlib import resources
from pathlib import Path

import pytest
from foreign_recordings import write_si_csv
from identification_data import identification_run, write_identification_csv

from qg_common.scenario import load_scenario, scenario_directory
from qg_stack.closed_loop import simulate
from qg_tuner import cli, identify_cli


@pytest.fixture(scope='module')
def trace(tmp_path_factory, scenario):
    return write_si_csv(tmp_path_factory.mktemp('trace') / 'trace.csv',
                        simulate(scenario, 'conventional'))


def tune(args):
    out, err = [], []
    code, rows = cli.run(cli.parse_args([str(a) for a in args]), say=out.append, warn=err.append,
                         publish=lambda rows, source: 0)
    return code, rows, out, err


def assert_self_contained(page: str, figures: int) -> None:
    assert page.startswith('<!DOCTYPE html>') and page.rstrip().endswith('</html>')
    assert page.count('src="data:image/png;base64,') == figures
    assert not re.search(r'(src|href)="(?!data:)', page)
    assert '<script' not in page and '<link' not in page and 'url(' not in page


def preformatted(page: str):
    return [html.unescape(block) for block in re.findall(r'<pre>(.*?)</pre>', page, re.S)]


def test_the_tuning_report(tmp_path, trace):
    code, rows, out, err = tune([trace, '--output', tmp_path / 'p.yaml', '--report',
                                 tmp_path / 'r.html'])
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['p.yaml', 'r.html']
    page = (tmp_path / 'r.html').read_text()
    assert_self_contained(page, figures=2)
    for heading in ('What was read', 'The reversals found on the trace', 'Fig. 7 / Fig. 9(c)',
                    'The tuned step per direction', 'averaging, encoder rounding and the other '
                    'form of eq. (10)', 'The parameter file', 'The time-offset alternative'):
        assert heading in html.unescape(page), heading
    assert f'g_s = {rows[0]["g_s_a"]:.5f} A' in page
    blocks = preformatted(page)
    assert (tmp_path / 'p.yaml').read_text().rstrip('\n') in blocks      # the file's text
    assert any('averaging moves g_s' in block for block in blocks)       # the tuner's lines
    assert 'friction_table_time_offset_s = 0.0005 s' in page             # Ts / 2: the next trial
    assert f'report: {tmp_path / "r.html"}' in out


def test_no_report_on_error(tmp_path):
    bad = tmp_path / 'bad.csv'
    bad.write_text('time,reference,position\n0,0,0\n')
    code, _, _, err = tune([bad, '--dry-run', '--report', tmp_path / 'r.html'])
    assert code == 2 and len(err) == 1 and err[0].startswith('error: ')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bad.csv']


def test_without_rclpy_the_file_is_written_and_nothing_published(tmp_path, trace, monkeypatch,
                                                                   capsys):
    monkeypatch.setitem(sys.modules, 'rclpy', None)      # import rclpy: ImportError
    assert cli.ros_missing() == 'ROS 2 (rclpy) is not installed here'
    with pytest.raises(SystemExit) as done:
        cli.main([str(trace), '--output', str(tmp_path / 'p.yaml')])
    captured = capsys.readouterr()
    assert done.value.code == 0, captured.err
    assert (tmp_path / 'p.yaml').is_file()
    assert captured.out.splitlines()[-1] == ('the step was not published: ROS 2 (rclpy) is not '
                                             'installed here')
    assert captured.err == ''


def test_the_identification_report(tmp_path, scenario):
    motion = write_identification_csv(tmp_path / 'motion.csv', identification_run(scenario))
    out, err = [], []
    args = identify_cli.parse_args([str(motion), '--csv', '--out', str(tmp_path / 'table.csv'),
                                    '--report', str(tmp_path / 'id.html')])
    assert identify_cli.run(args, say=out.append, warn=err.append) == 0, err
    page = (tmp_path / 'id.html').read_text()
    assert_self_contained(page, figures=1)
    assert (tmp_path / 'table.csv').read_text().rstrip('\n') in preformatted(page)
    assert 'The reversals of the motion' in page and 'plateau Tc' in page


def test_scenarios_and_tables_are_package_data():
    bundled = resources.files('qg_common') / 'scenarios'
    assert (bundled / 'default.yaml').is_file()
    assert scenario_directory() == Path(str(bundled))
    for path in Path(str(bundled)).glob('*.yaml'):
        table = load_scenario(path).controller.friction_table_file
        assert not table or Path(table).parent == Path(str(bundled / 'friction_tables')), path
