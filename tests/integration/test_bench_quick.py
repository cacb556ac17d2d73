"""The bench as a user runs it: ``scripts/bench.py --quick --json`` completes, every section.

``--quick`` runs every section of the full bench at a small size (qg_bench.sizes.QUICK); the
JSON must hold every key a full run writes (bench_keys.json: the key paths of a complete
``scripts/bench.py --json`` run, numbers of bags and workers written <n>) and every headline
figure as a finite number. This run is what exercises the modules of qg_bench no unit test
imports (domains, graph_metrics, graph_sections, inprocess, logs, pingpong, probe, report_*,
stats, sweep_section, text, tuner_section, watcher, whatif through the real-time tricks);
plant_cost, a command of its own, is run here too.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Iterator, Set

import pytest

from qg_bench.graph_sections import RT_TRICKS, WHATIF_RUNS
from qg_bench.headline import TARGETS
from qg_bench.sizes import QUICK
from qg_common.scenario import load_scenario
from qg_stack.processes import ros_env

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
FULL_RUN_KEYS = Path(__file__).with_name('bench_keys.json')
KEY_DEPTH = 3


def key_paths(value: object, prefix: str = '', depth: int = KEY_DEPTH) -> Iterator[str]:
    """'a/b/c' for every key of nested dicts down to ``depth``; a number as key is '<n>'."""
    if depth == 0 or not isinstance(value, dict):
        return
    for key, inner in value.items():
        name = f'{prefix}{"<n>" if str(key).isdigit() else key}'
        yield name
        yield from key_paths(inner, name + '/', depth - 1)


def test_key_paths_name_every_level_and_number_keys_alike():
    got: Set[str] = set(key_paths({'a': {'1': {'x': 0}, '60': {'x': 1}}, 'b': 2}))
    assert got == {'a', 'a/<n>', 'a/<n>/x', 'b'}


# The durations asked, each other than --quick's own (qg_bench.sizes.QUICK), so that each
# section's steps show which one it ran: lockstep and core, real time, each trick, recorder [s].
ASKED = {'seconds': 0.5, 'rt_seconds': 1.5, 'rt_tricks_seconds': 0.3, 'recorder_seconds': 0.8}
SECONDS, RT_SECONDS, RT_TRICKS_SECONDS, RECORDER_SECONDS = ASKED.values()


@pytest.fixture(scope='module')
def quick_run(tmp_path_factory):
    """The quick bench with the durations above, its bags kept, the what-if runs and a run
    under py-spy (a shorter lockstep pays for these)."""
    tmp = tmp_path_factory.mktemp('bench_quick')
    result = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'bench.py'), '--quick', '--json',
         str(tmp / 'B.json'), '--out', str(tmp / 'out'), '--seconds', str(SECONDS),
         '--rt-seconds', str(RT_SECONDS), '--rt-tricks-seconds', str(RT_TRICKS_SECONDS),
         '--recorder-seconds', str(RECORDER_SECONDS), '--keep-bags', '--what-if', '--profile'],
        env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        universal_newlines=True, timeout=900)
    return result, tmp / 'B.json'


def figures_of(quick_run) -> dict:
    result, json_path = quick_run
    assert result.returncode == 0, result.stdout[-4000:]
    return json.loads(json_path.read_text())


def test_the_quick_bench_completes_with_every_headline_figure_finite(quick_run):
    result, json_path = quick_run
    assert result.returncode == 0, result.stdout[-4000:]
    figures = json.loads(json_path.read_text())
    for key, _target, _what in TARGETS:
        value = figures.get(key)
        assert isinstance(value, (int, float)) and math.isfinite(value), (key, value)
    assert 'Traceback' not in result.stdout


def test_the_quick_bench_writes_every_key_of_a_full_run(quick_run):
    result, json_path = quick_run
    assert result.returncode == 0, result.stdout[-4000:]
    got = set(key_paths(json.loads(json_path.read_text())))
    missing = sorted(set(json.loads(FULL_RUN_KEYS.read_text())) - got)
    assert not missing, missing


def test_plant_cost_runs_and_prints_its_figures():
    result = subprocess.run(
        [sys.executable, '-m', 'qg_bench.plant_cost', '--seconds', '0.2', '--repeat', '1'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True, timeout=300)
    assert result.returncode == 0, result.stdout[-4000:]
    assert 'Traceback' not in result.stdout and result.stdout.strip()


def steps_of(seconds: float) -> int:
    return int(round(seconds / load_scenario().sample_period_s))


def test_each_section_runs_the_seconds_asked(quick_run):
    assert all(QUICK.durations[name] != seconds for name, seconds in ASKED.items())
    figures = figures_of(quick_run)
    lockstep = figures['lockstep']
    assert lockstep['steps'] == steps_of(SECONDS) == figures['core']['steps']
    assert {run['plant_steps'] for run in lockstep['runs'].values()} == {steps_of(SECONDS)}
    assert figures['realtime']['mode'] == 'realtime'
    assert figures['realtime']['plant_steps'] == steps_of(RT_SECONDS)
    assert figures['recorder']['plant_steps'] == steps_of(RECORDER_SECONDS)
    # Its graph runs in real time: a sample the controller answered too late for its deadline
    # may be left unanswered (seen: 798 of 800 under the suite's load, 52 missed deadlines).
    recorder = figures['recorder']
    unanswered = steps_of(RECORDER_SECONDS) - recorder['published']['/tracking_error']
    assert 0 <= unanswered <= recorder['missed_deadlines_log'], recorder['published']
    # each trick's plant says what it ran in its log (the JSON keeps its periods only)
    out = quick_run[1].parent / 'out'
    ran = [re.findall(r'real time: (\d+) steps', (out / 'logs' / run / 'plant.log').read_text())
           for run in sorted(p.name for p in (out / 'logs').glob('rt_*'))]
    assert ran == [[str(steps_of(RT_TRICKS_SECONDS))]] * len(RT_TRICKS), ran


def test_keep_bags_keeps_every_recorded_run_s_bag_in_out(quick_run):
    figures = figures_of(quick_run)
    recorded = [run for run in figures['lockstep']['runs'].values() if run['recorder']]
    recorded.append(figures['recorder'])
    assert len(recorded) >= 5
    bags = {Path(run['bag']) for run in recorded}
    out = quick_run[1].parent / 'out'
    assert {bag.parent for bag in bags} == {out / 'bags'}
    assert all(bag.is_dir() and any(bag.iterdir()) for bag in bags), sorted(bags)


def test_what_if_adds_its_runs_and_round_trips_that_a_full_run_has_not(quick_run):
    figures = figures_of(quick_run)
    runs, ceiling = figures['lockstep']['runs'], figures['lockstep']['ceiling']
    full_run = set(json.loads(FULL_RUN_KEYS.read_text()))       # without --what-if
    for name, *_ in WHATIF_RUNS:
        assert runs[name]['plant_steps'] == steps_of(SECONDS), name
        assert runs[name]['probe_sim_per_wall'] > 0, name
        assert f'lockstep/runs/{name}' not in full_run
    for name in ('future', 'once_depth1'):
        assert ceiling[name]['steps_per_s'] > 0 and f'lockstep/ceiling/{name}' not in full_run


def test_profile_adds_a_run_with_a_py_spy_profile_of_each_node_in_out(quick_run):
    figures = figures_of(quick_run)
    profiled = figures['lockstep']['runs']['lockstep_recorder_profiled']
    assert 'lockstep/runs/lockstep_recorder_profiled' not in json.loads(FULL_RUN_KEYS.read_text())
    assert set(profiled['profiles']) == {'plant', 'controller', 'recorder'}
    out = quick_run[1].parent / 'out'
    for name, profile in profiled['profiles'].items():
        assert profile and profile['samples'] > 0, (name, profile)
        assert Path(profile['path']).parent == out / 'profiles' and Path(profile['path']).is_file()
        assert sum(profile['categories'].values()) == pytest.approx(1.0)
