"""The simulator's PlantDiagnostics of a bag (no rclpy): ``read_plant_diagnostics``,
``with_plant_diagnostics``, and ``read_graph_topics`` (several topics of one bag, opened once)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys.store import Typestore

from .axis_recording import AxisRecording, values_at_steps
from .bag_open import _READ_ERRORS, PathLike, _decoded, _default_typestore, _OpenBag, _storage_files
from .bag_tracking import _tracking_error_in
from .fast_read import gather_fields, raw_messages

PLANT_DIAGNOSTICS_TYPE = 'qg_msgs/msg/PlantDiagnostics'


def read_plant_diagnostics(path: PathLike,
                           topic: str = '/plant/diagnostics') -> Optional[AxisRecording]:
    """What only the simulator knows, from its diagnostics in the bag (None when the bag has
    none, as a real machine's): per control period, its step, start t_s [s] and current [A],
    the true friction at every substep as current (friction_substeps_a = T_rf / K_T [A];
    None when no message carries it, the plant asked for the true state alone; NaN rows for
    the messages without it among others with it), and position_true_m at each sample [m]
    (the true position the plant reported at the end of the period before; NaN at a sample
    whose previous period was not recorded)."""
    path = Path(path)
    with _OpenBag(path, _default_typestore()) as reader:
        return _diagnostics_in(reader, path, topic)


def _diagnostics_in(reader: AnyReader, path: Path, topic: str) -> Optional[AxisRecording]:
    connections = [c for c in reader.connections
                   if c.topic == topic and c.msgtype == PLANT_DIAGNOSTICS_TYPE]
    if not connections:
        return None
    store = (reader.typestore if PLANT_DIAGNOSTICS_TYPE in reader.typestore.fielddefs
             else _default_typestore())
    fast = _fast_diagnostics(path, topic, connections, store)
    if fast is not None:
        return fast
    steps, starts, currents, friction, end_positions = [], [], [], [], []
    for msg in _decoded(reader, connections, path, store, PLANT_DIAGNOSTICS_TYPE, topic):
        steps.append(int(msg.step))
        starts.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) / 1e9)
        currents.append(float(msg.current_a))
        end_positions.append(float(msg.position_m))
        friction.append(np.asarray(msg.friction_torque_nm, dtype=float)
                        / msg.torque_constant_nm_per_a)
    if not steps:
        return None
    substeps = max(len(row) for row in friction)
    return _diagnostics_recording(
        path, topic, steps, starts, currents,
        np.vstack([row if len(row) else np.full(substeps, np.nan) for row in friction])
        if substeps else None, end_positions)


def read_graph_topics(path: PathLike, tracking_error_topics: Sequence[str],
                      diagnostics_topics: Sequence[str] = ()
                      ) -> Tuple[Dict[str, AxisRecording], Dict[str, Optional[AxisRecording]]]:
    """``read_tracking_error`` and ``read_plant_diagnostics`` of several topics of one bag,
    opened once (an open parses the bag's metadata: 0.1-0.3 s here), by topic.

    Raises:
        BagError: one line, as those two.
    """
    path = Path(path)
    with _OpenBag(path, _default_typestore()) as reader:
        return ({topic: _tracking_error_in(reader, path, topic) for topic in tracking_error_topics},
                {topic: _diagnostics_in(reader, path, topic) for topic in diagnostics_topics})


def _diagnostics_recording(path: Path, topic: str, step: np.ndarray, t_s: np.ndarray,
                           current_a: np.ndarray, friction_substeps_a: np.ndarray,
                           end_position_m: np.ndarray) -> AxisRecording:
    step = np.asarray(step, dtype=np.int64)
    return AxisRecording(
        t_s=np.asarray(t_s), step=step, current_total_a=np.asarray(current_a),
        friction_substeps_a=friction_substeps_a,
        position_true_m=values_at_steps(step, step + 1, np.asarray(end_position_m)),
        time_source='header stamp', source=str(path), topic=topic)


def _fast_diagnostics(path: Path, topic: str, connections: List[Connection],
                      store: Optional[Typestore]) -> Optional[AxisRecording]:
    """read_plant_diagnostics gathered with numpy (``qg_recording.fast_read``: the values of
    decoding each message), or None where that does not apply (then decoded one by one)."""
    if store is None:
        return None
    try:
        raw = raw_messages(_storage_files(path), topic)
        if raw is None or not len(raw) or len(raw) != sum(int(c.msgcount) for c in connections):
            return None
        substeps = len(store.deserialize_cdr(raw.message(0), PLANT_DIAGNOSTICS_TYPE)
                       .friction_torque_nm)
        friction_paths = [f'friction_torque_nm[{i}]' for i in range(substeps)]
        got = gather_fields(store, PLANT_DIAGNOSTICS_TYPE, raw, [
            'step', 'header.stamp', 'current_a', 'position_m', 'torque_constant_nm_per_a',
            *friction_paths])
    except _READ_ERRORS:
        return None
    if got is None:
        return None
    friction = np.column_stack([got[p] for p in friction_paths]) if friction_paths else None
    return _diagnostics_recording(
        path, topic, got['step'], got['header.stamp'] / 1e9, got['current_a'],
        None if friction is None else friction / got['torque_constant_nm_per_a'][:, None],
        got['position_m'])


def with_plant_diagnostics(recording: AxisRecording, diagnostics: AxisRecording) -> AxisRecording:
    """``recording`` (of the controller, with steps) with the simulator's friction at every
    substep (None where the diagnostics have none) and true position, matched by step (NaN
    where the diagnostics lack a step)."""
    recording.require('step', purpose='matching the plant diagnostics')
    friction = diagnostics.friction_substeps_a      # None: the plant sent none
    return replace(recording,
                   friction_substeps_a=None if friction is None else values_at_steps(
                       recording.step, diagnostics.step, friction),
                   position_true_m=values_at_steps(recording.step, diagnostics.step,
                                            diagnostics.position_true_m))

