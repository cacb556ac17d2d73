"""Shared fixtures. The packages are imported from the colcon workspace that
``scripts/run_tests.py`` builds and sources (one import mechanism for tests and nodes)."""

import pytest


@pytest.fixture
def ros_processes(tmp_path):
    """A group of node processes on a domain of their own, all ended after the test."""
    from qg_stack.processes import ProcessGroup
    group = ProcessGroup(tmp_path)
    try:
        yield group
    finally:
        group.stop_all()


# The files that take longest (a minute or more of wall time each, measured with the suite's
# --durations): collected first, so that the workers of scripts/run_tests.py (-n, one file per
# worker at a time) start them at once instead of one of them running alone at the end.
SLOW_FILES_FIRST = ('test_readme_watching.py', 'test_bench_quick.py', 'test_live.py',
                    'test_two_hosts.py', 'test_careless_user.py', 'test_build_docs.py',
                    'test_episodes.py', 'test_faults.py', 'test_who_moves_the_axis.py',
                    'test_pip_install.py')


def pytest_collection_modifyitems(session, config, items):
    """The slow files first, in SLOW_FILES_FIRST's order; the rest as collected."""
    rank = {name: i for i, name in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
