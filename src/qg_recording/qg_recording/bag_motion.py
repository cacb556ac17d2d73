"""An identification run of a bag (no rclpy): the encoder and the commanded current, joined by
step (``read_motion_recording``)."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np
from rosbags.highlevel import AnyReader

from .axis_reader import _constant
from .axis_recording import AxisRecording, join_by_step
from .bag_open import (
    _LAZY,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PathLike,
    _OpenBag,
    _storage_files,
    _topic_connections,
)
from .bag_types import CURRENT_COMMAND_TYPE, ENCODER_SAMPLE_TYPE
from .errors import BagError
from .field_path import _read_columns


def _motion_topic(reader: AnyReader, path: Path, topic: str, msgtype: str, value_field: str,
                  storage: Sequence[Path]) -> Dict[str, np.ndarray]:
    """step, value (``value_field``) and '_t_ns' (header stamp) of the messages of ``topic``;
    BagError when it has none or a value is NaN or infinite."""
    columns, _, _ = _read_columns(reader, path, topic, {'step': 'step', 'value': value_field},
                                  None, storage)
    if columns['_receive_ns'].size == 0:
        raise BagError(f'{path}: {topic} has no messages')
    bad = ~np.isfinite(columns['value'])
    if bad.any():
        count = int(bad.sum())
        raise BagError(f'{path}: {count} sample{"s" if count > 1 else ""} of {topic} '
                       f'{"are" if count > 1 else "is"} NaN or infinite (first at step '
                       f'{int(columns["step"][int(np.argmax(bad))])}: {value_field})')
    return columns


def read_motion_recording(path: PathLike, encoder_topic: str = ENCODER_TOPIC,
                          current_topic: str = CURRENT_COMMAND_TOPIC) -> AxisRecording:
    """The encoder samples (qg_msgs/EncoderSample: step, position_m) and the current commands
    (qg_msgs/CurrentCommand: step, current_a) of a bag, joined by step (``join_by_step``).

    One sample per step that either topic has, in step order: position_m NaN where the encoder
    lacks the step, current_total_a NaN where the command does (the command of step k answers
    the encoder sample k and is held over the period after it). t_s: the header stamp, the
    encoder's where it has the step, else the command's. Raises BagError (one line).
    """
    path = Path(path)
    storage = _storage_files(path)
    wanted = ((encoder_topic, ENCODER_SAMPLE_TYPE, 'position_m'),
              (current_topic, CURRENT_COMMAND_TYPE, 'current_a'))
    with _OpenBag(path, _LAZY) as reader:
        for topic, msgtype, _ in wanted:
            _, carried = _topic_connections(reader, topic, path)
            if carried != msgtype:
                raise BagError(f'{path}: {topic} carries {carried}, not {msgtype}')
        encoder, command = (_motion_topic(reader, path, topic, msgtype, value_field, storage)
                            for topic, msgtype, value_field in wanted)
    t0_ns = int(min(encoder['_t_ns'].min(), command['_t_ns'].min()))
    encoder_step = encoder['step'].astype(np.int64)
    command_step = command['step'].astype(np.int64)
    step, (position, current, t_encoder, t_command) = join_by_step(
        (encoder_step, encoder['value']), (command_step, command['value']),
        (encoder_step, (encoder['_t_ns'] - t0_ns) / 1e9),
        (command_step, (command['_t_ns'] - t0_ns) / 1e9))
    notes: List[str] = []
    for name, values, topic in (('encoder sample', position, encoder_topic),
                                ('current command', current, current_topic)):
        lacking = int(np.isnan(values).sum())
        if lacking:
            notes.append(f'{lacking} step(s) with no {name} ({topic})')
    if _constant(encoder['_t_ns']):
        notes.append(f'{encoder_topic}: every header stamp is the same: the steps alone place '
                     'the samples')
    return AxisRecording(
        t_s=np.where(np.isnan(t_encoder), t_command, t_encoder), step=step, position_m=position,
        current_total_a=current, time_origin_s=t0_ns / 1e9, time_source='header stamp',
        source=str(path), topic=encoder_topic, notes=tuple(notes))
