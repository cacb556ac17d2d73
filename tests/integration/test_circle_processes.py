"""``scripts/circle_test.py --graph --processes``: the study through the XY node graph with each
node its own process (the recorder and each axis' plant and controller: five, which serve
every run of the study as episodes), and the numbers of the study run in process, bit for bit.

The smallest study the command runs whole: one feed, counter-clockwise only (--quick), R = 8 mm
(the bench's quick circle; a smaller radius or one turn leaves no e_c or no inverse response to
tune from). The one-process graph (without --processes) gives the same numbers as these five
processes on the core level: tests/integration/test_xy_graph.py.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Dict, Optional

import pytest

from qg_stack.processes import ros_env

pytestmark = pytest.mark.integration       # starts node processes over DDS

REPO = Path(__file__).resolve().parents[2]
SMALL_STUDY = ['--quick', '--quiet', '--feeds', '3000', '--radius-mm', '8']
NODES = ['controller_x', 'controller_y', 'plant_x', 'plant_y', 'recorder']
# What differs between two runs of the same study: the wall time, the folder written to.
OF_THE_RUN = ('wall_time_s', 'table_files')


def circle_study(out: Path, *options: str, env: Optional[Dict[str, str]] = None) -> dict:
    done = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'circle_test.py'), *SMALL_STUDY, '--out',
         str(out), '--json', str(out / 'summary.json'), *options],
        capture_output=True, text=True, timeout=600, env=env or dict(os.environ))
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    return {key: value for key, value in summary.items() if key not in OF_THE_RUN}


def test_processes_runs_five_node_processes_with_the_numbers_of_the_study_in_process(
        ros_processes, tmp_path):
    alone = circle_study(tmp_path / 'alone')
    graph = circle_study(tmp_path / 'graph', '--graph', '--processes',
                         env=ros_env(ros_processes.domain_id))
    assert graph == alone
    assert alone['feeds'] and alone['time_offset_trials']        # a study, tuned
    folder = tmp_path / 'graph' / 'graph'
    assert sorted(p.stem for p in (folder / 'logs').glob('*.log')) == NODES
    runs = sorted(p.parent.name for p in folder.glob('*/bag'))
    assert len(runs) >= 6, runs                 # every case of the study, a bag each
    for plant in ('plant_x', 'plant_y'):        # one plant process served every run
        served = re.findall(r'episode \d+ \((\S+)\)', (folder / 'logs' / f'{plant}.log').read_text())
        assert served == runs, (plant, served)
