"""The scenario file of one run, written beside its results for every node to read.

run_stack keeps the scenario of a run (with ``--cycles``) in its output folder, the bench
writes one with enough cycles for each run length, the tests one with a changed section:
a copy of the source file with those changes, its friction table as an absolute path (so the
copy reads the same table wherever it is written), checked by ``load_scenario``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Optional, Union

import yaml

from qg_common.scenario import Scenario, default_scenario_path, load_scenario

__all__ = ['write_run_scenario', 'cycles_for_seconds']


def cycles_for_seconds(scenario: Scenario, seconds: float) -> int:
    """Whole cycles of the reference that cover ``seconds`` [s] (at least one)."""
    return max(1, int(math.ceil(seconds * scenario.reference.frequency_hz - 1e-9)))


def write_run_scenario(path: Path, source: Union[str, Path, None] = None, *,
                       cycles: Optional[int] = None,
                       sections: Optional[Mapping[str, Mapping[str, object]]] = None,
                       name: Optional[str] = None, comment: str = 'run scenario') -> Path:
    """Write to ``path`` the scenario ``source`` (default: the default scenario) with
    ``cycles`` of the reference, each of ``sections`` merged into its section, and ``name``.

    The source is checked first (ScenarioError, one line, before anything is written), and
    so is the copy. Returns ``path``.
    """
    source = Path(source) if source is not None else default_scenario_path()
    table = load_scenario(source).controller.friction_table_file    # as the source resolves it
    data = yaml.safe_load(source.read_text())
    if table:
        data['controller']['friction_table_file'] = table
    for section, values in (sections or {}).items():
        data[section] = {**(data.get(section) or {}), **values}
    if cycles is not None:
        data.setdefault('reference', {})['cycles'] = int(cycles)
    if name is not None:
        data['name'] = name
    path = Path(path)
    path.write_text(f'# {comment}, from {source}\n' + yaml.safe_dump(data, sort_keys=False))
    load_scenario(path)
    return path
