"""The sweep on a Dask cluster: the rows of a LocalCluster of 2 workers, and of a
running scheduler given by its address, are those of the serial run, in the same order."""

from __future__ import annotations

import json

import pytest
import yaml

pytest.importorskip('distributed')

from qg_common.scenario import default_scenario_path  # noqa: E402
from qg_stack.sweep import mismatches, run_sweep  # noqa: E402
from qg_stack.sweep_report import summary  # noqa: E402

# Short cases of different kinds: the nominal plant, a mismatch, the two-inertia stage, and
# the encoder noise (its seed makes it the same in any process).
PICKED = (('nominal', 'P_n'), ('J/J_n', '1.2'), ('f_ar [Hz]', '300'), ('noise [nm]', '3'))


@pytest.fixture(scope='module')
def base():
    return yaml.safe_load(default_scenario_path().read_text())


@pytest.fixture(scope='module')
def selected(base):
    by_name = {(c.parameter, c.label): c for c in mismatches(base, quick=False)}
    return [by_name[name] for name in PICKED]


@pytest.fixture(scope='module')
def serial(base, selected):
    return json.dumps(summary(run_sweep(base, selected=selected, time_offset=False)))


def test_local_cluster_of_two_workers_gives_the_serial_rows(base, selected, serial):
    done = []
    rows = run_sweep(base, selected=selected, time_offset=False, parallel=True, workers=2,
                     progress=lambda case, row: done.append(case.parameter))
    assert [r.mismatch.parameter for r in rows] == [p for p, _ in PICKED]
    assert sorted(done) == sorted(p for p, _ in PICKED)
    assert json.dumps(summary(rows)) == serial


def test_a_running_scheduler_by_its_address_gives_the_serial_rows(base, selected, serial):
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        rows = run_sweep(base, selected=selected, time_offset=False,
                         scheduler=cluster.scheduler_address)
    assert json.dumps(summary(rows)) == serial
