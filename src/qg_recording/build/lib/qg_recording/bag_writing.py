"""Bags written with rosbags' Writer (not qg's recorder): the closed-loop run as /tracking_error.

``write_tracking_error_bag`` writes the per-sample arrays of ``qg_stack.closed_loop.simulate``
(the cores the node graph runs, bit-identical to it) as the controller publishes them, so the
tuner can be tested and measured on bags of another writer. MCAP (or SQLite3) storage,
``metadata.yaml`` version 9 (Jazzy), the qg_msgs definitions embedded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator, Optional, Sequence, Tuple

from rosbags.rosbag2 import StoragePlugin, Writer

from qg_common.topics import AXIS_FRAME_ID, absolute_topic
from qg_common.topics import TRACKING_ERROR_TOPIC as _TRACKING_ERROR

from .axis_recording import AxisRecording
from .bag_types import HEADER_TYPE, TIME_TYPE, TRACKING_ERROR_TYPE, qg_typestore

TRACKING_ERROR_TOPIC = absolute_topic(_TRACKING_ERROR)     # as a bag names it

__all__ = ['write_messages', 'tracking_error_messages', 'write_tracking_error_bag']

NS_PER_S = 1_000_000_000


def write_messages(path: Path, messages: Iterable[object], topic: str = TRACKING_ERROR_TOPIC,
                   msgtype: str = TRACKING_ERROR_TYPE,
                   storage: StoragePlugin = StoragePlugin.MCAP,
                   extra_topics: Sequence[Tuple[str, str]] = (),
                   period_ns: int = 1_000_000) -> Path:
    """A new bag at ``path`` with ``messages`` (rosbags message objects) on ``topic``, message
    k at k * period_ns [ns]; ``extra_topics`` (name, type) are declared with no messages."""
    ts = qg_typestore()
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=ts)
        for name, extra_type in extra_topics:
            writer.add_connection(name, extra_type, typestore=ts)
        for k, msg in enumerate(messages):
            writer.write(connection, k * period_ns, ts.serialize_cdr(msg, msgtype))
    return Path(path)


def tracking_error_messages(run: AxisRecording, mode: str, sample_period_s: float,
                            steps: Optional[int] = None) -> Iterator[object]:
    """The TrackingError of each of the first ``steps`` samples (default: all) of ``run``,
    stamped k Ts on simulated time, as the controller node publishes them."""
    ts = qg_typestore()
    header, time, tracking_error = (ts.types[HEADER_TYPE], ts.types[TIME_TYPE],
                                    ts.types[TRACKING_ERROR_TYPE])
    n = run.t_s.size if steps is None else int(steps)
    # Python floats once per column: converting per element costs more than the writing.
    cols = {name: getattr(run, name)[:n].tolist() for name in (
        'reference_m', 'position_m', 'error_m', 'current_feedforward_a', 'current_feedback_a',
        'current_friction_compensation_a', 'current_step_injection_a', 'current_total_a',
        'time_since_reversal_s')}
    limited = run.current_limited[:n].astype(bool).tolist()
    direction = run.reversal_direction[:n].astype(int).tolist()
    period_ns = int(round(sample_period_s * NS_PER_S))
    for k in range(n):
        ns = k * period_ns
        yield tracking_error(
            header=header(stamp=time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S),
                          frame_id=AXIS_FRAME_ID),
            step=k, reference_m=cols['reference_m'][k], position_m=cols['position_m'][k],
            error_m=cols['error_m'][k], current_feedforward_a=cols['current_feedforward_a'][k],
            current_feedback_a=cols['current_feedback_a'][k],
            current_friction_compensation_a=cols['current_friction_compensation_a'][k],
            current_step_injection_a=cols['current_step_injection_a'][k],
            current_total_a=cols['current_total_a'][k], current_limited=limited[k],
            time_since_reversal_s=cols['time_since_reversal_s'][k],
            reversal_direction=direction[k], mode=mode)


def write_tracking_error_bag(path: Path, run: AxisRecording, mode: str,
                             sample_period_s: float, steps: Optional[int] = None,
                             storage: StoragePlugin = StoragePlugin.MCAP) -> Path:
    """A new bag at ``path`` with /tracking_error of the first ``steps`` samples of ``run``
    (an AxisRecording with the controller's columns, e.g. a simulation; default: all), each at
    its simulated time."""
    return write_messages(path, tracking_error_messages(run, mode, sample_period_s, steps),
                          storage=storage, period_ns=int(round(sample_period_s * NS_PER_S)))
