"""Independent cases on a Dask cluster: a LocalCluster over this machine's cores, or a running one.

One code path for both: ``dask.distributed.Client`` of the scheduler at ``scheduler`` (e.g.
``tcp://10.0.0.5:8786``, started with ``dask scheduler`` and ``dask worker ADDRESS`` on each
machine, in the qg environment: the workers import the case's function by its module), or of a
``LocalCluster`` of ``workers`` processes with one thread each (the cases are pure Python and
NumPy: threads would share one interpreter lock). The results come back in the order of the
cases, whatever the order in which they finish, so a run gives the table of the serial run.
"""

from __future__ import annotations

import logging
import os
from typing import Callable, List, Optional, Sequence, TypeVar

__all__ = ['default_workers', 'map_on_cluster']

Item = TypeVar('Item')
Result = TypeVar('Result')


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:          # not Linux
        return max(1, os.cpu_count() or 1)


def map_on_cluster(function: Callable[[Item], Result], items: Sequence[Item], *,
                   workers: Optional[int] = None, scheduler: Optional[str] = None,
                   done: Callable[[Item, Result], object] = lambda item, result: None
                   ) -> List[Result]:
    """``[function(item) for item in items]`` on the cluster; ``done(item, result)`` as each
    one finishes (in the order they finish). An exception of a case is raised here."""
    from dask.distributed import Client, LocalCluster, as_completed
    cluster = None
    if scheduler is None:
        # host: the scheduler and its workers on loopback only (never another address).
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                               processes=True, host='127.0.0.1', dashboard_address=None,
                               silence_logs=logging.WARNING)
    client = Client(scheduler if scheduler is not None else cluster)
    try:
        # pure=False: every item is run, none taken from another's result by its key.
        futures = client.map(function, list(items), pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        for future in as_completed(futures):
            done(items[index[future.key]], future.result())
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
