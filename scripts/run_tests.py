#!/usr/bin/env python3
"""Run the linter and the whole test suite: sets up the environment by itself first (venv,
wheels, colcon build).

Usage: python scripts/run_tests.py [pytest arguments]

The suite runs on one pytest-xdist worker per core (at most ``MAX_WORKERS``), each test file
on one worker (``--dist loadfile``: a module's fixtures, e.g. the two-host namespaces, are set
up once), the integration files first. Most integration tests wait on the wall clock (DDS
discovery, a guide's streaming line for its seconds, a paced graph), so a second worker fills
that time; every test that starts nodes claims a ROS domain of its own machine-wide
(``qg_stack.processes.fresh_domain_id``), so workers never share one. ``-n 0`` runs it in one
process, as pytest alone does.
"""
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

MAX_WORKERS = 2


def _workers() -> int:
    """One worker per core this process may use, at most MAX_WORKERS."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return max(1, min(MAX_WORKERS, cores))

if __name__ == '__main__':     # not when a worker process (a Dask LocalCluster's) imports it
    qg_env.ensure()

    import pytest  # only inside the environment

    # ruff.toml at the top of the repository: the whole tree, before any test.
    lint = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--quiet', qg_env.REPO])
    if lint.returncode != 0:
        sys.stderr.write('ruff check found the problems above; fix them first (ruff check --fix)\n')
        sys.exit(lint.returncode)

    args = sys.argv[1:] or [os.path.join(qg_env.REPO, 'tests')]
    if not any(a == '-n' or a.startswith(('-n', '--numprocesses')) for a in args):
        args = ['-n', str(_workers()), '--dist', 'loadfile'] + args
    sys.exit(pytest.main(['-p', 'no:cacheprovider', '-ra', '--durations=40'] + args))
