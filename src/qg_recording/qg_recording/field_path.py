"""A topic's fields by path (no rclpy): ``'reference_m'``, ``'pose.position.x'``,
``'position[0]'`` checked against the message type, and the columns of one topic read by them
(vectorized by ``fast_read`` where the storage allows it, else message by message)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys.store import Typestore

from .bag_open import _READ_ERRORS, _one_line, _open_error, _store_for, _topic_connections
from .errors import BagError
from .fast_read import gather_fields, raw_messages

RECEIVE_TIME = 'receive'        # --time-field value: the bag's receive (log) time


def _parse_path(text: str) -> List[Union[str, int]]:
    """'a.b[2].c' -> ['a', 'b', 2, 'c']."""
    ops: List[Union[str, int]] = []
    for part in text.split('.'):
        name, _, rest = part.partition('[')
        if not name.isidentifier():
            raise BagError(f'field path "{text}": "{part}" is not a field name')
        ops.append(name)
        while rest:
            index, _, rest = rest.partition(']')
            if not index.lstrip('-').isdigit():
                raise BagError(f'field path "{text}": index "[{index}]" is not an integer')
            ops.append(int(index))
            rest = rest[1:] if rest.startswith('[') else rest
            if rest and not rest.startswith('['):
                raise BagError(f'field path "{text}": cannot read "{rest}"')
    return ops


def _field_names(store: Typestore, msgtype: str) -> List[str]:
    return [name for name, _ in store.fielddefs[msgtype][1]]


def _check_path(store: Typestore, msgtype: str, text: str, topic: str, path: Path) -> str:
    """The type name at the end of the field path (``'float64'``, ``'builtin_interfaces/msg/
    Time'``, ...); BagError naming the fields there when a name does not exist."""
    current: Tuple = (2, msgtype)            # (Nodetype, detail)
    for op in _parse_path(text):
        kind, detail = int(current[0]), current[1]
        if isinstance(op, int):
            if kind not in (3, 4):
                raise BagError(f'{path}: {topic} ({msgtype}): "{text}" indexes a field that is '
                               'not an array')
            current = detail[0]
            continue
        if kind != 2:
            raise BagError(f'{path}: {topic} ({msgtype}): "{text}": "{op}" is inside a field '
                           'that is not a message')
        names = dict(store.fielddefs[detail][1])
        if op not in names:
            raise BagError(f'{path}: {topic} carries {msgtype}, which has no field "{op}" in '
                           f'"{text}" (fields there: {", ".join(names) or "none"})')
        current = names[op]
    kind, detail = int(current[0]), current[1]
    if kind == 1:
        return str(detail[0])
    if kind == 2:
        return str(detail)
    raise BagError(f'{path}: {topic} ({msgtype}): "{text}" is an array; index it, e.g. '
                   f'"{text}[0]"')


def _getter(text: str) -> Callable[[object], object]:
    ops = _parse_path(text)

    def get(msg: object) -> object:
        value = msg
        for op in ops:
            value = value[op] if isinstance(op, int) else getattr(value, op)
        return value
    return get


def _time_ns(value: object) -> int:
    return int(value.sec) * 1_000_000_000 + int(value.nanosec)


_NUMERIC = {'float64', 'float32', 'int8', 'int16', 'int32', 'int64', 'uint8', 'uint16',
            'uint32', 'uint64', 'bool', 'byte', 'char'}


def _fast_columns(storage_files: Sequence[Path], topic: str, connections: List[Connection],
                  store: Typestore, msgtype: str, specs: Dict[str, str],
                  time_path: Optional[str]) -> Optional[Tuple[Dict[str, np.ndarray], list]]:
    """The columns gathered with numpy (qg_recording.fast_read), or None to decode one by one."""
    raw = raw_messages(storage_files, topic)
    if raw is None or len(raw) != sum(int(c.msgcount) for c in connections) or not len(raw):
        return None
    paths = list(dict.fromkeys(list(specs.values()) + ([time_path] if time_path else [])))
    got = gather_fields(store, msgtype, raw, paths)
    if got is None:
        return None
    return {name: got[text] for name, text in specs.items()}, [got[time_path] if time_path
                                                               else None, raw.receive_ns]


def _read_columns(reader: AnyReader, path: Path, topic: str, specs: Dict[str, str],
                  time_field: Optional[str], storage_files: Sequence[Path] = ()
                  ) -> Tuple[Dict[str, np.ndarray], str, str]:
    """Columns of one topic: {name: values} for the field paths in specs, plus '_t_ns' (int)
    and '_receive_ns'. Returns (columns, msgtype, time source). Fast (vectorized) when the
    storage files are given and the layout allows it, else message by message."""
    connections, msgtype = _topic_connections(reader, topic, path)
    store = _store_for(reader, connections, msgtype, path)
    kinds = {name: _check_path(store, msgtype, text, topic, path) for name, text in specs.items()}
    for name, kind in kinds.items():
        if kind not in _NUMERIC and kind != 'string':
            raise BagError(f'{path}: {topic} ({msgtype}): "{specs[name]}" is a {kind}, not a number')
    has_header = 'header' in _field_names(store, msgtype)
    if time_field is None:
        time_field = 'header.stamp' if has_header else RECEIVE_TIME
    time_kind = None
    if time_field != RECEIVE_TIME:
        time_kind = _check_path(store, msgtype, time_field, topic, path)
        if time_kind != 'builtin_interfaces/msg/Time' and time_kind not in _NUMERIC:
            raise BagError(f'{path}: {topic} ({msgtype}): the time field "{time_field}" is a '
                           f'{time_kind}, not a builtin_interfaces/Time or a number')
    stamp_is_time = time_kind == 'builtin_interfaces/msg/Time'
    fast = _fast_columns(storage_files, topic, connections, store, msgtype, specs,
                         time_field if time_kind is not None else None) if storage_files else None
    if fast is not None:
        values_fast, (times_fast, receive_fast) = fast
        return _columns_of(kinds, values_fast, times_fast, receive_fast, time_kind,
                           time_field), msgtype, _time_source(time_kind, time_field)
    getters = {name: _getter(text) for name, text in specs.items()}
    get_time = _getter(time_field) if time_kind is not None else None
    values: Dict[str, list] = {name: [] for name in specs}
    times: list = []
    received: list = []
    try:
        iterator = reader.messages(connections=connections)
        for index, (_, receive_ns, raw) in enumerate(iterator):
            try:
                msg = store.deserialize_cdr(raw, msgtype)
            except Exception as exc:  # noqa: BLE001 - any decoding failure is a corrupt message
                raise BagError(f'{path}: message {index} of {topic} cannot be decoded '
                               f'({_one_line(exc) or type(exc).__name__})') from None
            try:
                for name, get in getters.items():
                    values[name].append(get(msg))
                if get_time is not None:
                    stamp = get_time(msg)
                    times.append(_time_ns(stamp) if stamp_is_time else float(stamp))
            except IndexError:
                raise BagError(f'{path}: message {index} of {topic}: an indexed field is shorter '
                               f'than the index ({", ".join(specs.values())})') from None
            received.append(receive_ns)
    except _READ_ERRORS as exc:
        raise _open_error(path, exc) from None
    return (_columns_of(kinds, values, times, received, time_kind, time_field), msgtype,
            _time_source(time_kind, time_field))


def _time_source(time_kind: Optional[str], time_field: str) -> str:
    """Where the times of a topic's columns come from, as the notes say it."""
    if time_kind is None:
        return 'bag receive time'
    if time_kind == 'builtin_interfaces/msg/Time' and time_field == 'header.stamp':
        return 'header stamp'
    return f'field {time_field}'


def _columns_of(kinds: Dict[str, str], values: Dict[str, Sequence], times: Sequence,
                received: Sequence, time_kind: Optional[str],
                time_field: str) -> Dict[str, np.ndarray]:
    """The columns of _read_columns from the values per field, the times (stamps [ns] or
    seconds; unused for the receive time) and the receive times [ns], as either reader got them."""
    columns: Dict[str, np.ndarray] = {
        name: (np.asarray(values[name], dtype=object) if kind == 'string'
               else np.asarray(values[name], dtype=np.float64)) for name, kind in kinds.items()}
    columns['_receive_ns'] = np.asarray(received, dtype=np.int64)
    if time_kind is None:
        columns['_t_ns'] = columns['_receive_ns']
    elif time_kind == 'builtin_interfaces/msg/Time':
        columns['_t_ns'] = np.asarray(times, dtype=np.int64)
    else:
        columns['_t_s'] = np.asarray(times, dtype=np.float64)
    return columns

