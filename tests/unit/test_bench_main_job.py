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
