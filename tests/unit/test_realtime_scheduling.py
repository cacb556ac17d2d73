"""qg_common.realtime: SCHED_FIFO and a CPU for every thread where permitted; never raises."""

import os
import threading

import pytest

from qg_common.realtime import use_realtime_scheduling


def test_priority_zero_changes_nothing():
    before = os.sched_getscheduler(0)
    assert use_realtime_scheduling(0, cpu=0) == []
    assert os.sched_getscheduler(0) == before


def test_a_refusal_is_reported_not_raised(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    monkeypatch.setattr(os, 'sched_setaffinity', refuse)
    refused = use_realtime_scheduling(80, cpu=0)
    assert len(refused) == 2 and 'SCHED_FIFO 80' in refused[0] and 'CPU 0' in refused[1]


def test_every_thread_of_a_child_process_where_permitted():
    """In a child (the test process keeps its policy): every thread, the running ones too."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:      # the child: a second thread, then the call, then what each thread has
        os.close(read)
        started = threading.Event()
        threading.Thread(target=lambda: (started.set(), threading.Event().wait(5)),
                         daemon=True).start()
        started.wait()
        refused = use_realtime_scheduling(10, cpu=0)
        tids = [int(t) for t in os.listdir('/proc/self/task')]
        ok = all(os.sched_getscheduler(t) == os.SCHED_FIFO and os.sched_getaffinity(t) == {0}
                 for t in tids)
        os.write(write, b'refused' if refused else (b'ok' if ok and len(tids) >= 2 else b'no'))
        os._exit(0)
    os.close(write)
    answer = os.read(read, 16)
    os.waitpid(pid, 0)
    if answer == b'refused':
        pytest.skip('SCHED_FIFO not permitted here')
    assert answer == b'ok'
