"""The bench's count of the processes a run starts, from outside (as ps sees them)."""

from __future__ import annotations

import subprocess
import sys

from qg_bench.main_job import ProcessCounter, descendant_processes, phases


def test_the_processes_a_process_starts_are_counted_by_command_in_their_own_sessions_too():
    script = 'import subprocess, sys; [p.wait() for p in [subprocess.Popen(["sleep", "0.6"], ' \
             'start_new_session=True) for _ in range(2)] + [subprocess.Popen([sys.executable, ' \
             '"-m", "this"], stdout=subprocess.DEVNULL)]]'
    proc = subprocess.Popen([sys.executable, '-c', script])
    counter = ProcessCounter(proc.pid)
    proc.wait(timeout=30)
    started = counter.stop()
    # python -m this may end before a look: the two sleeps are there for 0.6 s each.
    assert started.get('sleep') == 2, started
    assert set(started) <= {'sleep', 'this', 'python3', 'python'}, started   # a zombie's name
    assert descendant_processes(proc.pid) == {}          # all ended


def test_phases_split_the_wall_time_at_the_lines_that_announce_them():
    lines = [(1.0, 'qg: scenario "x"'), (2.0, '(a) none: ...'), (5.0, 'Per reversal (...)'),
             (6.0, 'wall time 6.0 s')]
    assert phases(lines, 7.0) == [('set-up and preflight (before the first line)', 1.0),
                                  ('start: monitor node, first line', 1.0), ('(a) none', 3.0),
                                  ('report: table, figures, tuned step', 1.0),
                                  ('exit: every node ended, the monitor shut down', 1.0)]


def test_a_whole_process_is_run_with_its_lines_stamped_and_a_failure_is_one_error(tmp_path):
    import pytest

    from qg_bench.headline import headline
    from qg_bench.main_job import run_stamped
    from qg_bench.runner import BenchError
    script = 'import time; print("one", flush=True); time.sleep(0.3); print("two")'
    lines, wall, _ = run_stamped('job', [sys.executable, '-c', script], {}, tmp_path / 'job.log')
    assert [text for _, text in lines] == ['one', 'two']
    assert 0.3 <= lines[1][0] - lines[0][0] <= wall
    assert (tmp_path / 'job.log').read_text().split()[1::2] == ['one', 'two']
    with pytest.raises(BenchError, match='exited with code 3'):
        run_stamped('bad', [sys.executable, '-c', 'raise SystemExit(3)'], {}, tmp_path / 'b.log')
    # The circular test's wall times are headline keys.
    figures = headline({'circle_graph': {'wall_s': 51.0}}, 1e-3)
    assert figures['circle_graph_wall_s'] == 51.0 and figures['circle_graph_processes_wall_s'] is None
