"""Section 7 of the bench: the sweep's cases serially, and on a LocalCluster of 1 and 2 workers.

The quick sweep (``qg_stack.sweep``, every other value, time-offset cases included) run three
ways: one after the other in this process, and through ``qg_stack.cluster`` on a LocalCluster
of 1 and of 2 worker processes (the cluster's start and end included: what ``scripts/sweep.py``
costs). Speed-up = serial wall / cluster wall; the rows of every run are compared with the
serial ones (they must be the same); the per-case cost is the serial run's mean.
"""

from __future__ import annotations

import json
import time
from typing import Dict, Optional

from .text import progress

__all__ = ['sweep', 'SWEEP_WORKERS']

SWEEP_WORKERS = (1, 2)


def sweep(quick: bool = True, cases: Optional[int] = None) -> Dict[str, object]:
    """The quick sweep (``quick``; its first ``cases`` only, when given) three ways."""
    import yaml

    from qg_common.scenario import default_scenario_path
    from qg_stack.sweep import mismatches, run_sweep
    from qg_stack.sweep_report import summary
    base = yaml.safe_load(default_scenario_path().read_text())
    selected = mismatches(base, quick)[:cases]
    progress(f'sweep: {len(selected)} cases serially')
    t0 = time.perf_counter()
    rows = run_sweep(base, selected=selected)
    serial_s = time.perf_counter() - t0
    reference = json.dumps(summary(rows))
    out: Dict[str, object] = {'cases': len(selected), 'serial_s': serial_s,
                              'per_case_s': sum(r.seconds for r in rows) / len(rows),
                              'workers': {}}
    for workers in SWEEP_WORKERS:
        progress(f'sweep: {len(selected)} cases on a LocalCluster of {workers} worker(s)')
        t0 = time.perf_counter()
        parallel = run_sweep(base, selected=selected, parallel=True, workers=workers)
        wall = time.perf_counter() - t0
        out['workers'][workers] = {'wall_s': wall, 'speedup': serial_s / wall,
                                   'rows_identical': json.dumps(summary(parallel)) == reference}
    return out
