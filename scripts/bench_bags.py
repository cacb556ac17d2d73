"""Bags of the conventional compensation for scripts/bench.py, made without the node graph.

The tracking error of ``qg_stack.closed_loop.simulate`` (the same cores the graph runs,
bit-identical to it) written with rosbags' Writer (MCAP, metadata.yaml v9) as the
controller would publish it on /tracking_error, like tests/bag_helpers.py does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict

import numpy as np


def write_tracking_error_bag(path: Path, run: Dict[str, np.ndarray], steps: int, mode: str,
                             sample_period_s: float) -> int:
    """Write the first ``steps`` samples of ``run`` to a new bag at ``path``; returns bytes."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from qg_tuner.bag_types import TRACKING_ERROR_TYPE, qg_typestore

    ts = qg_typestore()
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    TrackingError = ts.types[TRACKING_ERROR_TYPE]
    serialize = ts.serialize_cdr
    period_ns = int(round(sample_period_s * 1e9))
    cols = {name: run[name][:steps].tolist() for name in (
        'r', 'x_encoder', 'e', 'current_feedforward_a', 'current_feedback_a', 'current_friction_compensation_a', 'current_step_injection_a', 'current_total_a', 'tau')}
    limited = run['limited'][:steps].tolist()
    direction = run['direction'][:steps].astype(int).tolist()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/tracking_error', TRACKING_ERROR_TYPE, typestore=ts)
        for k in range(steps):
            ns = k * period_ns
            msg = TrackingError(
                header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                              frame_id='x_axis'),
                step=k, reference_m=cols['r'][k], position_m=cols['x_encoder'][k],
                error_m=cols['e'][k], current_feedforward_a=cols['current_feedforward_a'][k],
                current_feedback_a=cols['current_feedback_a'][k],
                current_friction_compensation_a=cols['current_friction_compensation_a'][k],
                current_step_injection_a=cols['current_step_injection_a'][k], current_total_a=cols['current_total_a'][k],
                current_limited=bool(limited[k]), time_since_reversal_s=cols['tau'][k],
                reversal_direction=direction[k], mode=mode)
            writer.write(connection, ns, serialize(msg, TRACKING_ERROR_TYPE))
    return sum(p.stat().st_size for p in Path(path).rglob('*') if p.is_file())
