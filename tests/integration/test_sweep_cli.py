"""What the options of ``scripts/sweep.py`` do: three quick sweeps as a user runs them (no ROS
nodes; serially, on a running Dask scheduler, on a local cluster of 2 workers; the last two
without the learned case), their JSON compared."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip('distributed', reason='the sweep on a cluster needs dask.distributed')

from qg_common.scenario import default_scenario_path  # noqa: E402
from qg_stack.sweep import mismatches  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def sweep(folder: Path, *options: str):
    """(stdout, the rows of sweep.json) of ``scripts/sweep.py --quick --out folder options``."""
    done = subprocess.run([sys.executable, str(REPO / 'scripts' / 'sweep.py'), '--quick',
                           '--out', str(folder), *options],
                          capture_output=True, text=True, timeout=900, cwd=folder.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (folder / 'sweep.png').stat().st_size > 0
    return done.stdout, json.loads((folder / 'sweep.json').read_text())


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Re-tune where the step leaves more than 50 %, rounds relaxed by cutoff, serially; more
    than 20 %, rounds relaxed by inverse (the default), on a running scheduler of 2 workers;
    nowhere (1000 %), on 2 local workers of its own. The last two with --no-learning (the
    learning's rounds are most of a sweep's time; test_sweep_cluster compares learned rows)."""
    from dask.distributed import LocalCluster
    root = tmp_path_factory.mktemp('sweeps')
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        scheduler = sweep(root / 'scheduler', '--scheduler', address, '--retune-above', '20',
                          '--no-learning')
    return {'serial': sweep(root / 'serial', '--serial', '--retune-above', '50',
                            '--retune-relaxation', 'cutoff'),
            'scheduler': scheduler + (address,),
            'workers': sweep(root / 'workers', '--workers', '2', '--retune-above', '1000',
                             '--no-learning')}


def test_quick_is_the_quick_cases_in_order(runs):
    base = yaml.safe_load(default_scenario_path().read_text())
    quick = [(m.parameter, m.value) for m in mismatches(base, quick=True)]
    assert len(quick) < len(mismatches(base, quick=False))
    for _, rows, *_ in runs.values():
        assert [(r['parameter'], r['value']) for r in rows] == quick


def test_serial_a_scheduler_and_workers_give_the_same_rows(runs):
    assert 'cases serially in' in runs['serial'][0]
    assert f'cases on {runs["scheduler"][2]} in' in runs['scheduler'][0]
    assert 'cases on 2 local workers in' in runs['workers'][0]
    for run in ('scheduler', 'workers'):
        for a, b in zip(runs['serial'][1], runs[run][1]):
            for key in ('conventional', 'tuned', 'proposed', 'time_offset'):
                assert json.dumps(a[key]) == json.dumps(b[key]), (run, a['parameter'], key)


@pytest.mark.parametrize('run, above', [('serial', 50.0), ('scheduler', 20.0),
                                        ('workers', 1000.0)])
def test_a_row_is_re_tuned_where_the_step_leaves_more_than_retune_above(runs, run, above):
    """--retune-above PCT: re-tuned exactly where the one-shot step leaves more than PCT % of
    the conventional inverse response (and there is one above the noise to re-tune)."""
    rows = [r for r in runs[run][1] if math.isfinite(r['tuned']['g_s_a'])
            and r['conventional']['inverse_um'] > 0.01]
    assert rows
    for r in rows:
        left = r['proposed']['inverse_um'] > above / 100.0 * r['conventional']['inverse_um']
        assert (r['retuned'] is not None) == left, (r['parameter'], r['value'])
    count = {name: sum(r['retuned'] is not None for r in runs[name][1]) for name in runs}
    assert count['scheduler'] > count['serial'] > count['workers'] == 0


def test_the_rounds_relaxation(runs):
    """Rows re-tuned in both runs: cutoff and inverse rounds end on other steps somewhere."""
    both = [(a['retuned'], b['retuned']) for a, b in zip(runs['serial'][1], runs['scheduler'][1])
            if a['retuned'] is not None and b['retuned'] is not None]
    assert both
    assert any((a['tau_s'], a['g_s_a']) != (b['tau_s'], b['g_s_a']) for a, b in both)


def test_no_learning_leaves_out_the_learned_case_and_nothing_else(runs):
    """--no-learning: no row has a learned correction, where the serial sweep (learning) has
    some; every other case is the same (test_serial_a_scheduler_and_workers_give_the_same_rows)."""
    assert any(r['proposed_learned']['runs'] is not None for r in runs['serial'][1])
    for run in ('scheduler', 'workers'):
        assert all(r['proposed_learned']['runs'] is None and not r['proposed_learned']['learning']
                   for r in runs[run][1]), run
