"""Make the packages importable from the source tree (no colcon build needed for unit tests)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
_SRC = Path(__file__).resolve().parent.parent / 'src'
for _package in ('qg_plant_sim', 'qg_controller', 'qg_tuner'):
    _path = str(_SRC / _package)
    if _path not in sys.path:
        sys.path.insert(0, _path)


import pytest  # noqa: E402


@pytest.fixture
def ros_processes(tmp_path):
    """A group of node processes on a domain of their own, all ended after the test."""
    from qg_processes import ProcessGroup
    group = ProcessGroup(tmp_path)
    try:
        yield group
    finally:
        group.stop_all()
