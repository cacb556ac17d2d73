"""Bags written with rosbags' own Writer (another tool than qg's recorder), for tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from qg_tuner.bag_types import TRACKING_ERROR_TYPE, qg_typestore


def write_bag(path: Path, messages, topic: str = '/tracking_error', msgtype: str = TRACKING_ERROR_TYPE,
              storage: StoragePlugin = StoragePlugin.MCAP, extra_topics=()) -> Path:
    ts = qg_typestore()
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=ts)
        for name, extra_type in extra_topics:
            writer.add_connection(name, extra_type, typestore=ts)
        for k, msg in enumerate(messages):
            writer.write(connection, 1_000_000 * k, ts.serialize_cdr(msg, msgtype))
    return path


def tracking_error_messages(run: dict, mode: str, sample_period_s: float):
    """TrackingError messages of an in-process run (qg_stack.closed_loop.simulate)."""
    ts = qg_typestore()
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    TrackingError = ts.types[TRACKING_ERROR_TYPE]
    period_ns = int(round(sample_period_s * 1e9))
    for k in range(run['t'].size):
        ns = k * period_ns
        yield TrackingError(
            header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                          frame_id='x_axis'),
            step=k, reference_m=float(run['r'][k]), position_m=float(run['x_encoder'][k]),
            error_m=float(run['e'][k]), current_feedforward_a=float(run['current_feedforward_a'][k]),
            current_feedback_a=float(run['current_feedback_a'][k]),
            current_friction_compensation_a=float(run['current_friction_compensation_a'][k]),
            current_step_injection_a=float(run['current_step_injection_a'][k]), current_total_a=float(run['current_total_a'][k]),
            current_limited=bool(run['limited'][k]), time_since_reversal_s=float(run['tau'][k]),
            reversal_direction=int(np.int8(run['direction'][k])), mode=mode)
