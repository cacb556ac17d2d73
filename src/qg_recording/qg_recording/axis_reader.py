"""Any topic of any type of a bag as an AxisRecording (no rclpy): ``read_axis_recording``
with ``TopicFields`` (field paths of r, e or x and t; fields of other topics matched by time)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from rosbags.highlevel import AnyReader

from qg_common.notes import Notes

from .axis_recording import AxisRecording
from .bag_open import (
    _LAZY,
    TRACKING_ERROR_TOPIC,
    PathLike,
    _OpenBag,
    _storage_files,
    _store_for,
    _topic_connections,
)
from .bag_types import TRACKING_ERROR_TYPE
from .errors import BagError
from .field_path import RECEIVE_TIME, _field_names, _read_columns


@dataclass(frozen=True)
class TopicFields:
    """Where the tuner finds r, e (or x) and t in a bag.

    topic: the main topic. reference, error, position: field paths of its messages
    ('reference_m', 'pose.position.x', 'position[0]'), or '/other_topic:path' for a field of
    another topic, matched to the main topic's samples by time (within half a sample period);
    error or position may be None (e = r - x is formed from the other). time: a field path of
    a builtin_interfaces/Time or of seconds, 'receive' (the bag's receive time), or None for
    header.stamp when the type has a header, else the receive time. Scales multiply the values
    into metres and seconds; error_sign -1 for a recording whose error is x - r.
    """

    topic: str = TRACKING_ERROR_TOPIC
    reference: Optional[str] = None
    error: Optional[str] = None
    position: Optional[str] = None
    time: Optional[str] = None
    reference_scale: float = 1.0
    error_scale: float = 1.0
    position_scale: float = 1.0
    time_scale: float = 1.0
    error_sign: float = 1.0

    @property
    def is_default(self) -> bool:
        return self.reference is None and self.error is None and self.position is None


_TRACKING_ERROR_FIELDS = {'reference': 'reference_m', 'error': 'error_m', 'position': 'position_m'}


def _split_field(text: Optional[str], main: str) -> Tuple[str, Optional[str]]:
    """'/topic:path' -> ('/topic', 'path'); 'path' -> (main, 'path')."""
    if text is None:
        return main, None
    if text.startswith('/') and ':' in text:
        topic, _, field_path = text.partition(':')
        return topic, field_path
    return main, text


def _relative_seconds(columns: Dict[str, np.ndarray], time_scale: float
                      ) -> Tuple[np.ndarray, float]:
    """(t - t0 [s], t0 [s]) exact in integer nanoseconds when the times are stamps."""
    if '_t_ns' in columns:
        t_ns = columns['_t_ns']
        t0 = int(t_ns.min()) if t_ns.size else 0
        return (t_ns - t0).astype(np.float64) / 1e9 * time_scale, t0 / 1e9 * time_scale
    t = columns['_t_s'] * time_scale
    t0 = float(t.min()) if t.size else 0.0
    return t - t0, t0


def _constant(values: np.ndarray) -> bool:
    return values.size == 0 or bool(np.all(values == values[0]))


def _match(t_main: np.ndarray, t_other: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values of another topic at the main topic's times: the nearest sample within half the
    main topic's median spacing (NaN where none)."""
    order = np.argsort(t_other, kind='stable')
    t_other, values = t_other[order], values[order]
    spacing = np.median(np.diff(np.sort(t_main))) if t_main.size > 1 else 0.0
    pos = np.clip(np.searchsorted(t_other, t_main), 1, max(t_other.size - 1, 1))
    left = np.clip(pos - 1, 0, t_other.size - 1)
    right = np.clip(pos, 0, t_other.size - 1)
    pick = np.where(np.abs(t_other[left] - t_main) <= np.abs(t_other[right] - t_main), left, right)
    out = values[pick].astype(float)
    out[np.abs(t_other[pick] - t_main) > 0.5 * spacing + 1e-12] = np.nan
    return out


_FieldSpecs = Dict[str, Tuple[str, str]]     # name ('reference', ...) -> (topic, field path)


def _field_specs(path: Path, fields: TopicFields, main_type: str) -> _FieldSpecs:
    """Where r, e and x are read: qg's TrackingError fields by default, else the paths given."""
    if fields.is_default:
        if main_type != TRACKING_ERROR_TYPE:
            raise BagError(f'{path}: {fields.topic} carries {main_type}, not '
                           f'{TRACKING_ERROR_TYPE}: name the fields to read '
                           '(--reference-field and --error-field or --position-field)')
        return {name: (fields.topic, field_path)
                for name, field_path in _TRACKING_ERROR_FIELDS.items()}
    if fields.reference is None:
        raise BagError(f'{path}: --reference-field is needed with --error-field or '
                       '--position-field')
    if fields.error is None and fields.position is None:
        raise BagError(f'{path}: give --error-field or --position-field (or both)')
    specs: _FieldSpecs = {}
    for name in ('reference', 'error', 'position'):
        topic, field_path = _split_field(getattr(fields, name), fields.topic)
        if field_path is not None:
            specs[name] = (topic, field_path)
    return specs


def _bookkeeping_specs(reader: AnyReader, path: Path, fields: TopicFields, main_type: str,
                       notes: Notes) -> Dict[str, str]:
    """The controller's bookkeeping fields a TrackingError topic has ('_step': 'step', ...);
    a note on those an older TrackingError lacks."""
    if main_type != TRACKING_ERROR_TYPE:
        return {}
    store = _store_for(reader, _topic_connections(reader, fields.topic, path)[0], main_type, path)
    present = set(_field_names(store, main_type))
    missing = [n for n in ('current_limited', 'mode', 'time_since_reversal_s',
                           'reversal_direction') if n not in present]
    if missing:
        notes.say(f'{fields.topic}: an older TrackingError without {", ".join(missing)} (not '
                  'needed: reversals come from the reference)')
    return {'_' + name: name for name in ('step', 'time_since_reversal_s', 'reversal_direction',
                                          'mode') if name in present}


def _main_columns(reader: AnyReader, path: Path, fields: TopicFields, specs: _FieldSpecs,
                  bookkeeping: Dict[str, str], storage: Sequence[Path],
                  notes: Notes) -> Tuple[Dict[str, np.ndarray], str]:
    """The main topic's columns and where its times come from (its receive times when every
    header stamp is the same)."""
    main_specs = {name: fp for name, (topic, fp) in specs.items() if topic == fields.topic}
    columns, _, time_from = _read_columns(reader, path, fields.topic,
                                          {**main_specs, **bookkeeping}, fields.time, storage)
    if columns['_receive_ns'].size == 0:
        raise BagError(f'{path}: {fields.topic} has no messages')
    if time_from == 'header stamp' and _constant(columns['_t_ns']):
        notes.say(f'{fields.topic}: every header stamp is the same '
                  f'({columns["_t_ns"][0] / 1e9:.9g} s): the bag\'s receive times are used')
        columns['_t_ns'] = columns['_receive_ns']
        time_from = 'bag receive time'
    return columns, time_from


def _match_other_topics(reader: AnyReader, path: Path, fields: TopicFields, specs: _FieldSpecs,
                        columns: Dict[str, np.ndarray], t_abs_main: np.ndarray,
                        storage: Sequence[Path], notes: Notes) -> None:
    """The fields of other topics, matched to the main topic's times, into ``columns``."""
    for name, (topic, field_path) in specs.items():
        if topic == fields.topic:
            continue
        other, _, other_source = _read_columns(reader, path, topic, {name: field_path},
                                               fields.time if fields.time == RECEIVE_TIME
                                               else None, storage)
        if other['_receive_ns'].size == 0:
            raise BagError(f'{path}: {topic} has no messages')
        other_rel, other_t0 = _relative_seconds(other, fields.time_scale)
        columns[name] = _match(t_abs_main, other_rel + other_t0, other[name])
        unmatched = int(np.isnan(columns[name]).sum())
        notes.say(f'{name} from {topic}:{field_path} ({other_source}), matched by time'
                  + (f'; {unmatched} sample(s) without a match dropped' if unmatched else ''))


def _check_own_samples(path: Path, fields: TopicFields, specs: _FieldSpecs,
                       columns: Dict[str, np.ndarray]) -> None:
    """NaN samples of the main topic itself are a bad recording (unmatched ones are dropped)."""
    n = columns['_receive_ns'].size
    own_bad = ~np.isfinite(columns['reference']) if specs['reference'][0] == fields.topic else \
        np.zeros(n, dtype=bool)
    for name in ('error', 'position'):
        if name in specs and specs[name][0] == fields.topic:
            own_bad |= ~np.isfinite(columns[name])
    if own_bad.any():
        first = int(np.argmax(own_bad))
        raise BagError(f'{path}: {int(own_bad.sum())} sample(s) of {fields.topic} are NaN or '
                       f'infinite (first: message {first})')


def _filled_in(columns: Dict[str, np.ndarray]) -> Dict[str, object]:
    """The bookkeeping columns an AxisRecording takes, None where not filled in (a foreign
    writer of the type leaves them constant)."""
    step = columns.get('_step')
    tau = columns.get('_time_since_reversal_s')
    direction = columns.get('_reversal_direction')
    modes = columns.get('_mode')
    if step is not None and _constant(step):
        step = None
    if tau is not None and direction is not None and (_constant(tau) and _constant(direction)):
        tau = direction = None
    if modes is not None and all(m == '' for m in modes):
        modes = None
    return dict(step=None if step is None else step.astype(np.int64),
                time_since_reversal_s=tau,
                reversal_direction=None if direction is None else direction.astype(np.int8),
                modes=None if modes is None else tuple(str(m) for m in modes))


def read_axis_recording(path: PathLike, fields: Optional[TopicFields] = None) -> AxisRecording:
    """The axis samples of a bag as an AxisRecording (see TopicFields and the module docstring).

    With the default fields, the topic must carry qg_msgs/TrackingError (reference_m,
    position_m, error_m, header stamp); its bookkeeping is kept where it is filled in.
    Raises BagError (one line).
    """
    path = Path(path)
    fields = fields or TopicFields()
    notes = Notes()
    storage = _storage_files(path)
    with _OpenBag(path, _LAZY) as reader:
        _, main_type = _topic_connections(reader, fields.topic, path)
        specs = _field_specs(path, fields, main_type)
        bookkeeping = _bookkeeping_specs(reader, path, fields, main_type, notes)
        columns, time_from = _main_columns(reader, path, fields, specs, bookkeeping, storage,
                                           notes)
        t_rel, t0 = _relative_seconds(columns, fields.time_scale)
        _match_other_topics(reader, path, fields, specs, columns, t_rel + t0, storage, notes)
    reference = columns['reference'] * fields.reference_scale
    position = columns['position'] * fields.position_scale if 'position' in columns else None
    if 'error' in columns:
        error = columns['error'] * fields.error_scale * fields.error_sign
    else:
        error = reference - position
        notes.say('error formed as e = r - x from the reference and the position')
    keep = np.isfinite(reference) & np.isfinite(error)
    if position is not None:
        keep &= np.isfinite(position)
    _check_own_samples(path, fields, specs, columns)
    trace = AxisRecording(
        t_s=t_rel, reference_m=reference, error_m=error, position_m=position,
        time_origin_s=t0, time_source=time_from, source=str(path), topic=fields.topic,
        notes=tuple(notes.lines), **_filled_in(columns))
    if not keep.all():
        trace = trace.select(keep)
    return trace
