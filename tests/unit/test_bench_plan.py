"""What the bench's options run, without running it: the sections each switch leaves
(``qg_bench.cli.plan``, which ``run_sections`` runs exactly, its JSON keys those sections'
only), the durations they set over --quick's, and the lockstep, real-time and recorder runs
they ask of the runner (a fake that records each call). The real sections run in
tests/integration/test_bench_quick.py."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import List

import pytest

from qg_bench import cli, graph_sections
from qg_bench.sizes import FULL, QUICK

WHOLE = ['core', 'lockstep', 'realtime', 'tuner', 'recorder', 'main_job', 'circle_graph',
         'sweep']


@pytest.mark.parametrize('options, left', [
    ([], WHOLE),
    (['--skip-realtime'], [s for s in WHOLE if s != 'realtime']),
    (['--skip-main-job'], [s for s in WHOLE if s != 'main_job']),
    (['--skip-circle'], [s for s in WHOLE if s != 'circle_graph']),
    (['--skip-sweep'], [s for s in WHOLE if s != 'sweep']),
    (['--skip-realtime', '--skip-main-job', '--skip-circle', '--skip-sweep'],
     ['core', 'lockstep', 'tuner', 'recorder']),
    (['--only-main-job'], ['main_job']),
    (['--only-circle'], ['circle_graph']),
    (['--only-circle', '--skip-circle'], ['circle_graph']),       # only wins over skip
], ids=lambda v: ' '.join(v) if isinstance(v, list) and v and v[0].startswith('--') else None)
def test_each_switch_runs_its_sections_and_the_json_holds_theirs_only(monkeypatch, options, left):
    ran: List[str] = []

    def fake(section):
        def run(runner, args, results):
            ran.append(section)
            results[section] = {'wall_s': 1.0, 'simulated_s': 2.0}
            return [f'{section} verdict']
        return run
    monkeypatch.setattr(cli, 'SECTION_RUNS', {s: fake(s) for s in WHOLE})
    args = cli.parse_args(['--quick', *options])
    results = {'load_start': {'load_1min': 0.0, 'cores': 2}}
    verdicts = cli.run_sections(FakeRunner(), args, results)
    assert ran == left
    assert [s for s in WHOLE if s in results] == left
    assert [v for v in verdicts if v.endswith(' verdict')] == [f'{s} verdict' for s in left]
    # the headline is always written: a figure of a section not run is None ("not run")
    for figure, section in (('main_job_wall_s', 'main_job'), ('circle_graph_wall_s', 'circle_graph')):
        assert results[figure] == (1.0 if section in left else None)


def test_the_real_sections_are_the_plan_s():
    assert list(cli.SECTION_RUNS) == WHOLE == list(cli.SECTIONS)


def test_the_durations_given_win_over_quick_s_and_the_rest_are_quick_s_or_the_full_run_s():
    asked = cli.parse_args(['--quick', '--seconds', '0.7', '--rt-tricks-seconds', '0.2'])
    assert (asked.seconds, asked.rt_tricks_seconds) == (0.7, 0.2)
    assert (asked.rt_seconds, asked.recorder_seconds) == (QUICK.durations['rt_seconds'],
                                                          QUICK.durations['recorder_seconds'])
    full = cli.parse_args(['--rt-seconds', '5', '--recorder-seconds', '3'])
    assert (full.rt_seconds, full.recorder_seconds) == (5.0, 3.0)
    assert (full.seconds, full.rt_tricks_seconds) == (FULL.durations['seconds'],
                                                      FULL.durations['rt_tricks_seconds'])
    assert QUICK.durations['seconds'] < FULL.durations['seconds']     # --quick does shorten


@pytest.mark.parametrize('option', ['--seconds', '--rt-seconds', '--rt-tricks-seconds',
                                    '--recorder-seconds'])
def test_a_duration_not_above_zero_is_one_error_line(capsys, option):
    with pytest.raises(SystemExit) as stop:
        cli.parse_args(['--quick', option, '0'])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith('must be > 0')


class FakeRunner:
    """What the sections ask of a BenchRunner: each graph run and round trip, recorded."""

    ts = 1e-3

    def __init__(self) -> None:
        self.runs: List[dict] = []
        self.pingpongs: List[tuple] = []
        self.out_dir = Path('/nonexistent')

    def scenario(self, seconds: float) -> Path:
        return Path(f'scenario_{seconds:g}s.yaml')

    def run_graph(self, run, scenario_path, steps, **options) -> dict:
        self.runs.append({'run': run, 'scenario': scenario_path, 'steps': steps, **options})
        return {'plant_steps': steps, 'missed_deadlines_log': 0}

    def pingpong(self, spin='once', depth=None, count=None, composed=False) -> dict:
        self.pingpongs.append((spin, depth, composed))
        return {'steps_per_s': 1.0}


def lockstep_of(options: List[str]) -> tuple:
    runner = FakeRunner()
    result = graph_sections.lockstep(runner, cli.parse_args(['--quick', *options]))
    return runner, result


def test_seconds_is_every_lockstep_run_s_simulated_time():
    runner, result = lockstep_of(['--seconds', '0.25'])
    assert result['seconds'] == 0.25 and result['steps'] == 250
    assert {(r['steps'], r['scenario'].name) for r in runner.runs} == {(250, 'scenario_0.25s.yaml')}


def test_what_if_adds_the_changed_runs_and_round_trips_and_profile_one_run_under_py_spy():
    plain, plain_result = lockstep_of([])
    assert not any(r.get('whatif') or r.get('profile') for r in plain.runs)
    runner, result = lockstep_of(['--what-if', '--profile'])
    added = {r['run'] for r in runner.runs} - {r['run'] for r in plain.runs}
    assert added == {name for name, *_ in graph_sections.WHATIF_RUNS} | \
        {'lockstep_recorder_profiled'}
    assert set(result['runs']) - set(plain_result['runs']) == added
    by_name = {r['run']: r for r in runner.runs}
    assert by_name['whatif_future']['whatif'] == ('--loop', 'future')
    assert by_name['whatif_nodiag']['plant_params'] == {'publish_diagnostics': False}
    assert by_name['whatif_nice_recorder']['recorder_whatif'][-2:] == ('--nice', '19')
    profiled = [r['run'] for r in runner.runs if r.get('profile')]
    assert profiled == ['lockstep_recorder_profiled'] and by_name[profiled[0]]['recorder']
    assert set(result['ceiling']) - set(plain_result['ceiling']) == {'future', 'once_depth1'}
    assert set(runner.pingpongs) - set(plain.pingpongs) == {('future', None, False),
                                                           ('once', 1, False)}


def recorder_mode(options: List[str]) -> str:
    runner = FakeRunner()
    args = cli.parse_args(['--quick', '--recorder-seconds', '0.3', *options])
    graph_sections.recorder(runner, args)
    [run] = runner.runs
    assert run['steps'] == 300 and run['recorder']
    return run['mode']


def test_skip_realtime_runs_the_recorder_in_lockstep():
    assert recorder_mode([]) == 'realtime'
    assert recorder_mode(['--skip-realtime']) == 'lockstep'


def test_the_real_time_runs_last_what_is_asked():
    runner = FakeRunner()
    args = cli.parse_args(['--quick', '--rt-seconds', '0.4', '--rt-tricks-seconds', '0.15'])
    graph_sections.realtime(runner, args)
    graph_sections.realtime_tricks(runner, args)
    assert {r['mode'] for r in runner.runs} == {'realtime'}
    assert runner.runs[0]['steps'] == 400
    assert [r['steps'] for r in runner.runs[1:]] == [150] * len(graph_sections.RT_TRICKS)


@pytest.mark.parametrize('options, kept', [([], False), (['--keep-bags'], True)],
                         ids=['removed', 'keep-bags'])
def test_the_bags_are_removed_at_the_end_unless_kept(tmp_path, options, kept):
    bag = tmp_path / 'bags' / 'lockstep_recorder'
    bag.mkdir(parents=True)
    (bag / 'lockstep_recorder_0.mcap').write_bytes(b'\0')
    args = cli.parse_args(['--quick', '--json', str(tmp_path / 'B.json'), *options])
    cli.finish({}, [], time.monotonic(), tmp_path, args)
    assert bag.exists() == kept
    assert json.loads((tmp_path / 'B.json').read_text())['wall_time_s'] >= 0
