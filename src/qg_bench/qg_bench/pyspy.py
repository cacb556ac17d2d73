"""py-spy profiles of the plant, the controller and the recorder: where a lockstep step's time goes."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Optional

from .text import progress

__all__ = ['PROFILE_CATEGORIES', 'PROFILE_RATE_HZ', 'start_profilers', 'summarize_pyspy']

PROFILE_RATE_HZ = 500

PROFILE_CATEGORIES = (
    'core update (Controller.update / BallScrewSimulator.step)',
    'rclpy publish (C++: convert, serialize, DDS write)',
    'message construction (rosidl Python classes, stamps)',
    'executor spin_once (C++: wait, take, convert, dispatch)',
    'recorder: take from the readers (C++)',
    'recorder: bag write (rosbags MCAP, stamps, counts)',
    'other Python (callbacks, checks, rclpy.ok, logging)',
)


def _category(frames: List[str]) -> str:
    leaf = frames[-1]
    if any(f.startswith(('Controller.update (', 'BallScrewSimulator.step (', 'StageStepper.step ('))
           for f in frames):
        return PROFILE_CATEGORIES[0]
    if leaf.startswith('Publisher.publish ('):
        return PROFILE_CATEGORIES[1]
    if '/msg/_' in leaf or leaf.startswith(('step_stamp (', 'sim_stamp (')):
        return PROFILE_CATEGORIES[2]
    if leaf.startswith(('spin_until_done (', 'spin_until_done_future (', 'PlantNode._run_realtime (',
                        'PlantNode._run_lockstep (', 'PlantLoop._run_realtime (',
                        'PlantLoop._run_lockstep (')):
        return PROFILE_CATEGORIES[3]
    if any(f.startswith('BagRecorder.write (') for f in frames):
        return PROFILE_CATEGORIES[5]
    if leaf.startswith('PolledReaders.take ('):
        return PROFILE_CATEGORIES[4]
    return PROFILE_CATEGORIES[6]


def summarize_pyspy(path: str, top: int = 6) -> Optional[dict]:
    """Shares of the samples of a ``py-spy record --format raw`` file: by category, top leaves."""
    try:
        lines = open(path).read().splitlines()
    except OSError:
        return None
    total = 0
    categories: Dict[str, int] = {c: 0 for c in PROFILE_CATEGORIES}
    leaves: Dict[str, int] = {}
    for line in lines:
        stack, _, count = line.rstrip().rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = stack.split(';')
        total += n
        categories[_category(frames)] += n
        leaves[frames[-1]] = leaves.get(frames[-1], 0) + n
    if not total:
        return None
    return {'samples': total,
            'categories': {c: n / total for c, n in categories.items()},
            'top_leaves': [(f, n / total) for f, n in
                           sorted(leaves.items(), key=lambda kv: -kv[1])[:top]]}


def start_profilers(outputs: Dict[int, Path], duration_s: int) -> List[subprocess.Popen]:
    """``py-spy record`` (raw format) of each process id into its output for ``duration_s``;
    none when py-spy is not installed in the venv (said once)."""
    py_spy = shutil.which('py-spy') or str(Path(sys.executable).parent / 'py-spy')
    if not os.path.exists(py_spy):
        progress('py-spy not found (pip install py-spy into the venv): no profile')
        return []
    procs = []
    for pid, out in outputs.items():
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        procs.append(subprocess.Popen(
            [py_spy, 'record', '--pid', str(pid), '--rate', str(PROFILE_RATE_HZ), '--duration',
             str(duration_s), '--format', 'raw', '--nonblocking', '--output', str(out)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return procs
