#!/usr/bin/env python3
"""Run the linter and the whole test suite: sets up the environment by itself first (venv,
wheels, colcon build).

Usage: python scripts/run_tests.py [pytest arguments]
"""
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':     # not when a worker process (a Dask LocalCluster's) imports it
    qg_env.ensure()

    import pytest  # only inside the environment

    # ruff.toml at the top of the repository: the whole tree, before any test.
    lint = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--quiet', qg_env.REPO])
    if lint.returncode != 0:
        sys.stderr.write('ruff check found the problems above; fix them first (ruff check --fix)\n')
        sys.exit(lint.returncode)

    args = sys.argv[1:] or [os.path.join(qg_env.REPO, 'tests')]
    sys.exit(pytest.main(['-p', 'no:cacheprovider', '-ra', '--durations=40'] + args))
