"""qg's TrackingError of a bag as an AxisRecording (no rclpy): ``read_tracking_error``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys.store import Typestore

from .axis_recording import AxisRecording
from .bag_open import (
    _READ_ERRORS,
    TRACKING_ERROR_TOPIC,
    PathLike,
    _decoded,
    _default_typestore,
    _describe_topics,
    _OpenBag,
    _storage_files,
    _typestore_for,
)
from .bag_types import TRACKING_ERROR_TYPE
from .errors import BagError
from .field_path import _fast_columns

# -- the trace -------------------------------------------------------------------------
_FLOAT_FIELDS = ('reference_m', 'position_m', 'error_m', 'current_feedforward_a',
                 'current_feedback_a', 'current_friction_compensation_a',
                 'current_step_injection_a', 'current_total_a', 'time_since_reversal_s')


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def read_tracking_error(path: PathLike, topic: str = TRACKING_ERROR_TOPIC) -> AxisRecording:
    """The ``qg_msgs/TrackingError`` samples of ``topic`` in the bag at ``path``.

    Raises:
        BagError: one line saying what is wrong with the bag (see the module docstring).
    """
    path = Path(path)
    with _OpenBag(path, _default_typestore()) as reader:
        return _tracking_error_in(reader, path, topic)


def _tracking_error_in(reader: AnyReader, path: Path, topic: str) -> AxisRecording:
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        raise BagError(f'{path}: no topic {topic} in the bag ({_describe_topics(reader)})')
    wrong = sorted({c.msgtype for c in connections if c.msgtype != TRACKING_ERROR_TYPE})
    if wrong:
        raise BagError(f'{path}: {topic} carries {", ".join(wrong)}, not {TRACKING_ERROR_TYPE}')
    store = _typestore_for(reader, connections, path)
    columns: Dict[str, list] = {name: [] for name in (
        'step', 't_s', *_FLOAT_FIELDS, 'current_limited', 'reversal_direction', 'mode')}
    store_fields = {name for name, _ in store.fielddefs[TRACKING_ERROR_TYPE][1]}
    essential = {'header', 'reference_m', 'position_m', 'error_m'} - store_fields
    if essential:
        raise BagError(f'{path}: the {topic} messages lack field(s) '
                       f'{", ".join(sorted(essential))} of {TRACKING_ERROR_TYPE}')
    # An older TrackingError may lack a field: 0 / False / '' then (reported by the tuner).
    floats = [(name, name in store_fields) for name in _FLOAT_FIELDS]
    has_step = 'step' in store_fields
    has_limited = 'current_limited' in store_fields
    has_direction = 'reversal_direction' in store_fields
    has_mode = 'mode' in store_fields
    fast = _fast_tracking_columns(path, topic, connections, store, store_fields)
    if fast is not None:
        columns = fast
    for msg in ([] if fast is not None else
                _decoded(reader, connections, path, store, TRACKING_ERROR_TYPE, topic)):
        stamp = msg.header.stamp
        columns['step'].append(int(msg.step) if has_step else 0)
        columns['t_s'].append((stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9)
        for name, present in floats:
            columns[name].append(float(getattr(msg, name)) if present else 0.0)
        columns['current_limited'].append(bool(msg.current_limited) if has_limited else False)
        columns['reversal_direction'].append(int(msg.reversal_direction) if has_direction
                                             else 0)
        columns['mode'].append(str(msg.mode) if has_mode else '')
    if not len(columns['step']):
        raise BagError(f'{path}: {topic} has no messages')
    trace = _build_trace(columns, str(path), topic)
    _check_finite(trace, path)
    return trace


def _fast_tracking_columns(path: Path, topic: str, connections: List[Connection], store: Typestore,
                           store_fields: set) -> Optional[Dict[str, np.ndarray]]:
    """read_tracking_error's columns gathered with numpy (``qg_recording.fast_read``: the same
    values as decoding each message), or None where that does not apply; a field the bag's
    TrackingError lacks is 0 / False / '' as when decoding."""
    present = [name for name in ('step', *_FLOAT_FIELDS, 'current_limited', 'reversal_direction',
                                 'mode') if name in store_fields]
    try:
        fast = _fast_columns(_storage_files(path), topic, connections, store, TRACKING_ERROR_TYPE,
                             {'_t_ns': 'header.stamp', **{name: name for name in present}}, None)
    except _READ_ERRORS:
        return None          # decoded one by one, which says what is wrong
    if fast is None:
        return None
    got, _ = fast
    n = len(got['_t_ns'])
    defaults = {'step': 0, 'current_limited': False, 'reversal_direction': 0, 'mode': ''}
    columns = {name: (got[name] if name in got else np.full(n, defaults.get(name, 0.0),
                                                          dtype=object if name == 'mode' else None))
               for name in ('step', *_FLOAT_FIELDS, 'current_limited', 'reversal_direction',
                            'mode')}
    columns['t_s'] = np.asarray(got['_t_ns'], dtype=np.int64) / 1e9
    columns['step'] = np.asarray(columns['step'], dtype=np.int64)
    columns['mode'] = [str(mode) for mode in columns['mode']]
    return columns


def _build_trace(columns: Dict[str, list], source: str, topic: str) -> AxisRecording:
    arrays = {name: _frozen(np.asarray(columns[name], dtype=np.float64))
              for name in ('t_s', *_FLOAT_FIELDS)}
    return AxisRecording(
        step=np.asarray(columns['step'], dtype=np.int64),
        current_limited=np.asarray(columns['current_limited'], dtype=bool),
        reversal_direction=np.asarray(columns['reversal_direction'], dtype=np.int8),
        modes=tuple(columns['mode']), source=source, topic=topic, time_source='header stamp',
        **arrays)


def _check_finite(trace: AxisRecording, path: Path) -> None:
    bad = np.zeros(len(trace), dtype=bool)
    for name in _FLOAT_FIELDS:
        bad |= ~np.isfinite(getattr(trace, name))
    if not bad.any():
        return
    first = int(np.argmax(bad))
    first_fields = [name for name in _FLOAT_FIELDS if not math.isfinite(getattr(trace, name)[first])]
    count = int(bad.sum())
    raise BagError(f'{path}: {count} sample{"s" if count > 1 else ""} of {trace.topic} '
                   f'{"are" if count > 1 else "is"} NaN or infinite (first at step '
                   f'{int(trace.step[first])}: {", ".join(first_fields)})')

