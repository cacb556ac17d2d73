"""Real-time scheduling of a node's process: SCHED_FIFO and a CPU of its own, where permitted.

Measured (``scripts/bench.py`` section 3b, this 2-core machine shared with other work, 20 s at
1 kHz each): the deadline-paced plant and its controller missed 18-24 % of their deadlines as
they were, 2.3 % under SCHED_FIFO 80 (set before the imports), 1.6 % with the plant on CPU 0 and
the controller on CPU 1 as well, 2.2 % as the nodes do it (``realtime_priority`` 80); on top
of that, freezing and disabling the garbage collector or mlockall changed it by less than the
run-to-run spread. But it is not the default: with a recorder in the graph (not real-time) and
the machine loaded, a plant so scheduled stalled for good after 39 s (its DDS threads, FIFO at
the same priority on the same CPU, never yield to one another) and the recorder lost 11,000
samples. So a node asks for it only when told (``realtime_priority`` > 0): every thread of the
process (the DDS library's deliver the messages) and a CPU each. Where the system refuses (no
CAP_SYS_NICE, a single CPU) the node runs without it and says so once.
"""

from __future__ import annotations

import os
from typing import List, Optional

__all__ = ['MAX_PRIORITY', 'REALTIME_PRIORITY', 'PLANT_CPU', 'CONTROLLER_CPU',
           'use_realtime_scheduling']

MAX_PRIORITY = 99            # SCHED_FIFO priorities are 1..99 on Linux
REALTIME_PRIORITY = 80       # a real-time graph's plant and controller (below the kernel's 99)
PLANT_CPU, CONTROLLER_CPU = 0, 1


def _threads() -> List[int]:
    try:
        return [int(tid) for tid in os.listdir('/proc/self/task')]
    except OSError:
        return [0]           # not Linux: the calling thread


def use_realtime_scheduling(priority: int, cpu: Optional[int] = None) -> List[str]:
    """Every thread of this process under SCHED_FIFO ``priority`` (1..99; 0: nothing) and on
    ``cpu`` (None: any; a CPU this machine lacks: any). Returns what was refused, one text each
    (empty: everything applied); never raises."""
    refused: List[str] = []
    if priority <= 0:
        return refused
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(min(priority, MAX_PRIORITY)))
        except (OSError, AttributeError) as exc:
            refused.append(f'SCHED_FIFO {priority}: {exc}')
            break
    if cpu is not None and cpu < (os.cpu_count() or 1):
        for tid in _threads():
            try:
                os.sched_setaffinity(tid, {cpu})
            except (OSError, AttributeError) as exc:
                refused.append(f'CPU {cpu}: {exc}')
                break
    return refused
