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
