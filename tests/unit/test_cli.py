"""The tuner command in-process: every bad input is one line ``error: ...``, exit 2, no
traceback and nothing written; --dry-run writes only what is named; the outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from recordings import write_axis_bag, write_csv

from qg_recording.bag_types import ENCODER_SAMPLE_TYPE, qg_typestore
from qg_recording.bag_writing import write_messages as write_bag
from qg_stack.closed_loop import simulate
from qg_tuner import cli
from qg_tuner.parameter_file import read_parameter_file


@pytest.fixture(scope='module')
def conventional(scenario):
    return simulate(scenario, 'conventional')


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory, conventional):
    return write_axis_bag(tmp_path_factory.mktemp('bags') / 'conventional', conventional,
                          bookkeeping=False)


def run(args, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return info.value.code, out.out, out.err


def listing(folder: Path):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob('*'))


def test_dry_run_writes_nothing_unless_named(tmp_path, good_bag, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run([good_bag, '--dry-run'], capsys)
    assert code == 0, err
    assert listing(tmp_path) == []
    assert 'dry run: nothing published' in out and 'g_s' in out
    code, out, err = run([good_bag, '--dry-run', '--output', tmp_path / 'p.yaml', '--json',
                          tmp_path / 't.json', '--figure', tmp_path / 'f.png'], capsys)
    assert code == 0, err
    assert listing(tmp_path) == ['f.png', 'p.yaml', 't.json']
    rows = json.loads((tmp_path / 't.json').read_text())
    assert [row['direction'] for row in rows] == [1, -1]
    for key in ('tau_q_s', 'e_q_m', 'tau_i_s', 'tau_s', 'g_s_a', 'relaxed', 'relaxation', 'method',
                'predicted_error_min_m', 'predicted_error_max_m', 'n_reversals', 'e_p_min_m',
                'e_p_max_m', 'eq10', 'lobe_end_s', 'g_s_windows_a', 'g_s_as_recorded_a',
                'reversal_times_s', 'other_form', 'sample_period_s'):
        assert key in rows[0], key
    assert rows[0]['e_p_min_m'] < 0 and rows[0]['e_p_min_m'] == pytest.approx(-rows[0]['e_q_m'])
    assert rows[0]['reversal_times_s'] == pytest.approx([0.5, 1.0, 1.5])
    params = read_parameter_file(tmp_path / 'p.yaml')
    assert params.node == '/**' and params.mode == 'proposed'
    assert params.steps[-1] == (rows[1]['tau_s'], rows[1]['g_s_a'])
    assert list(yaml.safe_load((tmp_path / 'p.yaml').read_text())) == ['/**', 'controller']


def test_the_table_reads_in_the_papers_frame(good_bag, capsys, tmp_path):
    code, out, _ = run([good_bag, '--dry-run'], capsys)
    rows = [line for line in out.splitlines() if line.startswith(('- to + (x', '+ to - (x'))]
    assert len(rows) == 2
    for row in rows:
        e_p_min, e_p_max = (float(v) for v in row.split()[-3:-1])
        assert e_p_min < -0.7 and abs(e_p_max) < 0.01       # glitch negative, no inverse left


def test_both_forms_and_options(tmp_path, good_bag, capsys):
    code, out, err = run([good_bag, '--dry-run', '--eq10', 'window', '--json', tmp_path / 'w.json'],
                         capsys)
    assert code == 0, err
    rows = json.loads((tmp_path / 'w.json').read_text())
    assert rows[0]['eq10'] == 'window' and 'inverse lobe' in rows[0]['other_form']
    code, out, err = run([good_bag, '--dry-run', '--inertia', '0.02', '--bandwidth-hz', '30'],
                         capsys)
    assert code == 0, err
    closed_loop = next(line for line in out.splitlines() if line.startswith('closed loop:'))
    assert 'J_n = 0.02 kgm^2' in closed_loop and '-2 pi 30 Hz' in closed_loop
    assert 'inertia 0.02' in closed_loop and 'bandwidth 30' in closed_loop


def test_a_csv_trace(tmp_path, conventional, capsys):
    path = write_csv(tmp_path / 'x.csv', conventional)
    code, out, err = run([path, '--dry-run', '--json', tmp_path / 'c.json'], capsys)
    assert code == 0, err
    assert 'CSV columns: time = "Time [ms]", reference = "Position setpoint [mm]"' in out
    assert json.loads((tmp_path / 'c.json').read_text())[0]['g_s_a'] > 0.1


def bad_inputs(tmp_path: Path, good_bag: Path, conventional: dict) -> dict:
    cases = {}
    cases['missing path'] = [tmp_path / 'nope']
    mcap = next(good_bag.glob('*.mcap'))
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut.mcap').write_bytes(mcap.read_bytes()[:len(mcap.read_bytes()) // 2])
    cases['truncated'] = [cut / 'cut.mcap']
    lost = tmp_path / 'lost'
    lost.mkdir()
    (lost / 'metadata.yaml').write_text((good_bag / 'metadata.yaml').read_text())
    cases['listed file missing'] = [lost]
    (tmp_path / 'notes.txt').write_text('this is not a bag\n')
    cases['not a bag'] = [tmp_path / 'notes.txt']
    (tmp_path / 'junk.bin').write_bytes(np.random.default_rng(0).bytes(512))
    cases['junk'] = [tmp_path / 'junk.bin']
    ts = qg_typestore()
    encoder = ts.types[ENCODER_SAMPLE_TYPE](
        header=ts.types['std_msgs/msg/Header'](
            stamp=ts.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
        step=0, position_counts=0, position_m=0.0, resolution_m=1e-9)
    cases['no /tracking_error'] = [write_bag(tmp_path / 'other', [encoder], topic='/encoder',
                                             msgtype=ENCODER_SAMPLE_TYPE)]
    cases['wrong type'] = [tmp_path / 'other', '--topic', '/encoder']
    cases['wrong field'] = [good_bag, '--reference-field', 'nope', '--error-field', 'error_m']
    cut_run = conventional.select(slice(0, 10))
    cases['too few samples'] = [write_axis_bag(tmp_path / 'few', cut_run)]
    head = conventional.select(slice(0, 400))
    cases['no reversal'] = [write_axis_bag(tmp_path / 'head', head)]
    near = conventional.select(slice(0, 520))
    cases['reversal too close to the end'] = [write_axis_bag(tmp_path / 'near', near)]
    error_with_nan = conventional.error_m.copy()
    error_with_nan[700] = np.nan
    nan = replace(conventional, error_m=error_with_nan)
    cases['NaN'] = [write_axis_bag(tmp_path / 'nan', nan)]
    cases['proposed mode'] = [write_axis_bag(tmp_path / 'proposed', conventional, mode='proposed')]
    (tmp_path / 'bad.csv').write_text('time;ref\nx;y\n')
    cases['bad csv'] = [tmp_path / 'bad.csv']
    cases['bad option'] = [good_bag, '--inertia', '-1']
    cases['bad unit'] = [good_bag, '--length-scale', 'furlong']
    cases['bad choice'] = [good_bag, '--eq10', 'both']
    cases['other loop period'] = [good_bag, '--loop-period-s', '0.002']
    cases['output folder missing'] = [good_bag, '--output', tmp_path / 'no' / 'p.yaml']
    return cases


def test_bad_inputs_are_one_line_and_write_nothing(tmp_path, good_bag, conventional, capsys,
                                                   monkeypatch):
    inputs = tmp_path / 'inputs'
    inputs.mkdir()
    cases = bad_inputs(inputs, good_bag, conventional)
    work = tmp_path / 'work'
    work.mkdir()
    monkeypatch.chdir(work)
    said = []
    for name, args in cases.items():
        before = listing(inputs)
        code, out, err = run(list(args) + ['--json', work / 'o.json', '--figure', work / 'o.png']
                             if name != 'output folder missing' else args, capsys)
        lines = err.strip().splitlines()
        assert code == 2, (name, out, err)
        assert len(lines) == 1 and lines[0].startswith('error: '), (name, err)
        assert 'Traceback' not in out + err, name
        assert listing(work) == [], (name, listing(work))
        assert listing(inputs) == before, name
        said.append(f'{name}: {lines[0]}')
    with capsys.disabled():
        print('\n' + '\n'.join(said))


def test_unreadable_folder(tmp_path, good_bag, capsys, monkeypatch):
    import qg_recording.bag_open as bag_module
    real = os.access
    monkeypatch.setattr(bag_module.os, 'access',
                        lambda p, mode: False if Path(p) == good_bag else real(p, mode))
    code, _, err = run([good_bag, '--dry-run'], capsys)
    assert code == 2 and err.strip() == f'error: {good_bag}: cannot read it (permission denied)'


def test_a_bag_being_written(tmp_path, good_bag, capsys):
    folder = tmp_path / 'live'
    folder.mkdir()
    data = next(good_bag.glob('*.mcap')).read_bytes()
    (folder / 'live_0.mcap').write_bytes(data[:len(data) // 2])
    holder = subprocess.Popen([sys.executable, '-c', 'import sys, time\n'
                               'f = open(sys.argv[1], "ab"); print("open", flush=True); '
                               'time.sleep(60)', str(folder / 'live_0.mcap')],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'open'
        code, _, err = run([folder, '--dry-run'], capsys)
    finally:
        holder.kill()
        holder.wait()
    assert code == 2 and 'the bag is not closed' in err and 'stop the recorder first' in err
    assert len(err.strip().splitlines()) == 1
