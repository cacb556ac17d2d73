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
import subprocess
import sys
from pathlib import Path
from typing import Iterator, Set

import pytest

from qg_bench.headline import TARGETS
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


@pytest.fixture(scope='module')
def quick_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('bench_quick')
    result = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'bench.py'), '--quick', '--json',
         str(tmp / 'B.json'), '--out', str(tmp / 'out')],
        env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        universal_newlines=True, timeout=900)
    return result, tmp / 'B.json'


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
