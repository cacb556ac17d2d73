"""Reading the tracking error e_c from a rosbag2 bag (no rclpy).

``read_tracking_error(path)`` opens, with rosbags' ``AnyReader``:

- a bag folder (``metadata.yaml`` + MCAP or SQLite3 storage): from the ``recorder`` node,
  from rosbags' own Writer, or from ``ros2 bag record`` of Jazzy (MCAP by default);
- a bare ``.mcap`` or ``.db3`` file, or a folder holding exactly one of them without
  ``metadata.yaml`` (a recording whose metadata was never written).

Messages are decoded with the definitions embedded in the bag; a bag without them
(older rosbag2 SQLite3 bags) is decoded with the qg_msgs typestore of ``bag_types``.

``read_axis_recording(path, fields)`` reads any topic of any type into an ``AxisRecording`` (the
reference, the error or the position, and a time, by field paths such as ``reference_m``,
``pose.position.x``, ``position[0]``), the controller's bookkeeping only when the topic is qg's
TrackingError and has it filled in (a foreign bag of that type with only r, x and e is fine,
and so is an older TrackingError without ``current_limited`` or ``mode``).

``read_motion_recording(path)`` reads an identification run: the encoder (/encoder, step and
position) and the commanded current (/current_command, step and current), joined by step into
one ``AxisRecording`` (``position_m``, ``current_total_a``; NaN where one topic lacks a step).

Every problem with the bag is a ``BagError`` whose message is one line naming the path:
missing path, unreadable (permission), not a bag, a bag still being written (an MCAP
without its footer, or a folder without metadata.yaml whose storage file a live process
holds open), a storage file that metadata.yaml lists but that is missing, truncated or
corrupt storage, no such topic (the topics the bag has are listed), wrong message type or
fields, no messages, non-finite samples.
"""

from __future__ import annotations

import math
import os
import sqlite3
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore

from qg_common.topics import CURRENT_COMMAND_TOPIC as _CURRENT_COMMAND
from qg_common.topics import ENCODER_TOPIC as _ENCODER
from qg_common.topics import absolute_topic

from .axis_recording import AxisRecording, join_by_step, values_at_steps
from .bag_types import CURRENT_COMMAND_TYPE, ENCODER_SAMPLE_TYPE, TRACKING_ERROR_TYPE, qg_typestore
from .errors import BagError, BagTypesError
from .fast_read import gather_fields, raw_messages

__all__ = ['BagError', 'TRACKING_ERROR_TOPIC', 'ENCODER_TOPIC', 'CURRENT_COMMAND_TOPIC',
           'STORAGE_SUFFIXES', 'RECEIVE_TIME', 'PLANT_DIAGNOSTICS_TYPE', 'TopicFields',
           'resolve_bag_path', 'bag_topics', 'read_tracking_error', 'read_axis_recording',
           'read_plant_diagnostics', 'read_graph_topics', 'with_plant_diagnostics',
           'read_motion_recording']

TRACKING_ERROR_TOPIC = '/tracking_error'
ENCODER_TOPIC = absolute_topic(_ENCODER)                 # as the recorder names them in a bag
CURRENT_COMMAND_TOPIC = absolute_topic(_CURRENT_COMMAND)
STORAGE_SUFFIXES = ('.mcap', '.db3')

PathLike = Union[str, Path]


def _one_line(text: object) -> str:
    return ' '.join(str(text).split()).rstrip('.')


# -- the trace -------------------------------------------------------------------------
_FLOAT_FIELDS = ('reference_m', 'position_m', 'error_m', 'current_feedforward_a',
                 'current_feedback_a', 'current_friction_compensation_a',
                 'current_step_injection_a', 'current_total_a', 'time_since_reversal_s')


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


# -- opening a bag ---------------------------------------------------------------------
MCAP_MAGIC = b'\x89MCAP0\r\n'
def _check_readable(path: Path) -> None:
    """BagError when the path (a file, or a folder to list) cannot be read."""
    wanted = os.R_OK | (os.X_OK if path.is_dir() else 0)
    if not os.access(path, wanted):
        raise BagError(f'{path}: cannot read it (permission denied)')


def _writers_of(path: Path) -> List[int]:
    """Process ids (other than this one) holding ``path`` open, from /proc (Linux only)."""
    try:
        target = os.path.realpath(path)
        pids = []
        for entry in os.listdir('/proc'):
            if not entry.isdigit() or int(entry) == os.getpid():
                continue
            fd_dir = f'/proc/{entry}/fd'
            try:
                for fd in os.listdir(fd_dir):
                    if os.path.realpath(os.path.join(fd_dir, fd)) == target:
                        pids.append(int(entry))
                        break
            except OSError:
                continue
        return pids
    except OSError:
        return []


def _not_closed(path: Path, what: str, storage: Optional[Path] = None) -> BagError:
    storage = storage or path
    pids = _writers_of(storage)
    who = f' (process {pids[0]} still has {storage.name} open)' if pids else ''
    return BagError(f'{path}: the bag is not closed{who}: stop the recorder first ({what})')


def _check_mcap_end(path: Path) -> None:
    """An MCAP file must end with its footer's magic; without it, it is being written (a live
    writer, or modified in the last seconds) or was cut off."""
    try:
        size = path.stat().st_size
        with open(path, 'rb') as stream:
            head = stream.read(8)
            if size >= 16:
                stream.seek(-8, os.SEEK_END)
            tail = stream.read(8)
    except PermissionError:
        raise BagError(f'{path}: cannot read it (permission denied)') from None
    except OSError as exc:
        raise BagError(f'{path}: cannot read it ({_one_line(exc)})') from None
    if head != MCAP_MAGIC:
        if size == 0:
            if _writers_of(path):
                raise _not_closed(path, 'the MCAP file is still empty')
            raise BagError(f'{path}: empty file, not an MCAP bag')
        raise BagError(f'{path}: not a ROS 2 MCAP file (file magic is invalid)')
    if size >= 16 and tail == MCAP_MAGIC:
        return
    if _writers_of(path):
        raise _not_closed(path, 'the MCAP file has no footer and summary yet')
    raise BagError(f'{path}: truncated or corrupt MCAP file (no footer: the recording was cut '
                   'off, e.g. the recorder was killed)')


def _listed_storage(folder: Path) -> List[Path]:
    """The storage files metadata.yaml lists (BagError when it cannot be read)."""
    import yaml
    meta = folder / 'metadata.yaml'
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    try:
        data = yaml.load(meta.read_text(), Loader=loader)  # noqa: S506 - a safe loader
    except PermissionError:
        raise BagError(f'{meta}: cannot read it (permission denied)') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BagError(f'{meta}: cannot read it ({_one_line(exc)})') from None
    except yaml.YAMLError as exc:
        raise BagError(f'{folder}: invalid rosbag2 metadata.yaml ({_one_line(exc)})') from None
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{folder}: invalid rosbag2 metadata.yaml (no rosbag2_bagfile_information)')
    paths = info.get('relative_file_paths') or []
    if not isinstance(paths, list):
        raise BagError(f'{folder}: invalid rosbag2 metadata.yaml (relative_file_paths)')
    return [folder / Path(str(p)).name for p in paths]


def resolve_bag_path(path: PathLike) -> Path:
    """The path rosbags opens for ``path``: a bag folder, or a bare storage file.

    Checks what rosbags would report badly: permissions, a listed storage file that is
    missing, a bag still being written (see the module docstring).
    """
    path = Path(path)
    try:
        exists = path.exists()
    except PermissionError:
        raise BagError(f'{path}: cannot read it (permission denied)') from None
    if not exists:
        raise BagError(f'{path}: no such bag (the path does not exist)')
    _check_readable(path)
    if path.name == 'metadata.yaml' and path.is_file():
        path = path.parent
    if path.is_dir():
        try:
            entries = list(path.iterdir())
        except PermissionError:
            raise BagError(f'{path}: cannot read the folder (permission denied)') from None
        except OSError as exc:
            raise BagError(f'{path}: cannot read the folder ({_one_line(exc)})') from None
        if (path / 'metadata.yaml').is_file():
            listed = _listed_storage(path)
            missing = [p.name for p in listed if not p.exists()]
            if missing:
                raise BagError(f'{path}: metadata.yaml lists {", ".join(missing)}, which '
                               f'{"is" if len(missing) == 1 else "are"} missing from the folder')
            for storage in listed:
                _check_readable(storage)
                if storage.suffix == '.mcap':
                    _check_mcap_end(storage)
            return path
        storage = sorted(p for p in entries if p.suffix in STORAGE_SUFFIXES and p.is_file())
        if len(storage) == 1:
            if _writers_of(storage[0]):
                raise _not_closed(path, 'no metadata.yaml yet', storage[0])
            return _resolve_file(storage[0])
        if not storage:
            raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml, no .mcap or .db3 file)')
        raise BagError(f'{path}: no metadata.yaml and {len(storage)} storage files '
                       f'({", ".join(p.name for p in storage)}): open one of them')
    if path.suffix in STORAGE_SUFFIXES:
        return _resolve_file(path)
    raise BagError(f'{path}: not a rosbag2 bag (expected a bag folder with metadata.yaml, '
                   'an .mcap or a .db3 file)')


def _resolve_file(path: Path) -> Path:
    _check_readable(path)
    if path.suffix == '.mcap':
        _check_mcap_end(path)
    return path


def _open_error(path: Path, exc: BaseException) -> BagError:
    """One line for what rosbags or sqlite said when opening or reading ``path``."""
    detail = _one_line(exc) or type(exc).__name__
    lowered = detail.lower()
    if isinstance(exc, PermissionError) or 'permission denied' in lowered:
        return BagError(f'{path}: cannot read it (permission denied)')
    if 'files are missing' in lowered:
        return BagError(f'{path}: a storage file listed in metadata.yaml is missing ({detail})')
    if isinstance(exc, sqlite3.Error) or 'database' in lowered:
        return BagError(f'{path}: truncated or corrupt SQLite3 storage ({detail})')
    if any(word in lowered for word in ('metadata', 'yaml', 'key is missing', 'version')):
        return BagError(f'{path}: invalid rosbag2 metadata.yaml ({detail})')
    if 'file magic is invalid' in lowered or 'profile is not ros2' in lowered:
        return BagError(f'{path}: not a ROS 2 MCAP file ({detail})')
    if any(word in lowered for word in ('magic', 'truncated', 'footer', 'summary', 'chunk',
                                        'record', 'empty', 'checksum', 'offset')):
        return BagError(f'{path}: truncated or corrupt MCAP file ({detail})')
    if 'hash mismatch' in lowered:
        return BagError(f'{path}: a message definition in the bag does not match its type '
                        f'hash ({detail})')
    return BagError(f'{path}: cannot read the bag ({detail})')


def _sqlite_errors() -> tuple:
    """sqlite3's errors and apsw's (rosbags' SQLite3 storage reads with apsw)."""
    try:
        import apsw
    except ImportError:
        return (sqlite3.Error,)
    return (sqlite3.Error, apsw.Error)


_READ_ERRORS = (AnyReaderError, ReaderError, SerdeError, TypesysError, OSError, KeyError,
                ValueError, TypeError, AssertionError, IndexError, EOFError) + _sqlite_errors()


_LAZY = object()     # _OpenBag's default typestore: built only when the bag has no definitions


class _OpenBag:
    """AnyReader, with every error of rosbags turned into a one-line BagError."""

    def __init__(self, path: PathLike, default_typestore: Optional[Typestore]) -> None:
        self.path = Path(path)
        self.target = resolve_bag_path(self.path)
        self.default_typestore = default_typestore
        self.reader: Optional[AnyReader] = None

    def __enter__(self) -> AnyReader:
        # The qg_msgs typestore (about 1 s to build) only for bags without definitions.
        store = None if self.default_typestore is _LAZY else self.default_typestore
        try:
            try:
                reader = AnyReader([self.target], default_typestore=store)
                reader.open()
            except AnyReaderError as exc:
                if store is not None or 'no type definitions' not in str(exc):
                    raise
                reader = AnyReader([self.target], default_typestore=_default_typestore())
                reader.open()
        except BagError:
            raise
        except _READ_ERRORS as exc:
            raise _open_error(self.path, exc) from None
        self.reader = reader
        return reader

    def __exit__(self, *exc_info) -> None:
        if self.reader is not None:
            try:
                self.reader.close()
            except _READ_ERRORS:
                pass


def _default_typestore() -> Optional[Typestore]:
    try:
        return qg_typestore()
    except BagTypesError:
        return None          # only bags that embed their definitions can be read then


def bag_topics(path: PathLike) -> Dict[str, Tuple[Optional[str], int]]:
    """``{topic: (message type, message count)}`` of a bag."""
    with _OpenBag(path, _default_typestore()) as reader:
        return {name: (info.msgtype, int(info.msgcount)) for name, info in reader.topics.items()}


def _describe_topics(reader: AnyReader) -> str:
    topics = reader.topics
    if not topics:
        return 'the bag has no topics'
    return 'it has ' + ', '.join(f'{name} ({info.msgtype})' for name, info in sorted(topics.items()))


def _typestore_for(reader: AnyReader, connections: List[Connection], path: Path) -> Typestore:
    """The bag's own definitions when it has them, else the qg_msgs typestore."""
    if TRACKING_ERROR_TYPE in reader.typestore.fielddefs:
        return reader.typestore
    store = _default_typestore()
    if store is None:
        raise BagError(f'{path}: the bag has no definition of {TRACKING_ERROR_TYPE} and the '
                       'qg_msgs definitions were not found')
    digests = {c.digest for c in connections if c.digest}
    ours = store.hash_rihs01(TRACKING_ERROR_TYPE)
    if digests and ours not in digests:
        raise BagError(f'{path}: the bag was recorded with another definition of '
                       f'{TRACKING_ERROR_TYPE} (type hash {sorted(digests)[0]}, this qg_msgs '
                       f'has {ours})')
    return store


def _messages(reader: AnyReader, connections: List[Connection], path: Path) -> Iterator[Tuple[int, bytes]]:
    try:
        for index, (_, _, raw) in enumerate(reader.messages(connections=connections)):
            yield index, raw
    except _READ_ERRORS as exc:
        raise _open_error(path, exc) from None


def _decoded(reader: AnyReader, connections: List[Connection], path: Path, store: Typestore,
             msgtype: str, topic: str) -> Iterator[object]:
    """The messages of ``connections``, decoded; a message that does not decode is a BagError."""
    for index, raw in _messages(reader, connections, path):
        try:
            yield store.deserialize_cdr(raw, msgtype)
        except Exception as exc:  # noqa: BLE001 - any decoding failure is a corrupt message
            raise BagError(f'{path}: message {index} of {topic} cannot be decoded '
                           f'({_one_line(exc) or type(exc).__name__})') from None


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


# -- any topic, any type: an AxisRecording --------------------------------------------------
RECEIVE_TIME = 'receive'        # --time-field value: the bag's receive (log) time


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


def _topic_connections(reader: AnyReader, topic: str, path: Path) -> Tuple[List[Connection], str]:
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        raise BagError(f'{path}: no topic {topic} in the bag ({_describe_topics(reader)})')
    types = sorted({c.msgtype for c in connections})
    if len(types) > 1:
        raise BagError(f'{path}: {topic} carries several types ({", ".join(types)})')
    return connections, types[0]


def _store_for(reader: AnyReader, connections: List[Connection], msgtype: str,
               path: Path) -> Typestore:
    if msgtype == TRACKING_ERROR_TYPE:
        return _typestore_for(reader, connections, path)
    if msgtype in reader.typestore.fielddefs:
        return reader.typestore
    store = _default_typestore()
    if store is not None and msgtype in store.fielddefs:
        return store
    raise BagError(f'{path}: the bag has no definition of {msgtype} (record it with a tool that '
                   'embeds message definitions, as ros2 bag record and qg\'s recorder do)')


def _storage_files(path: Path) -> List[Path]:
    """The storage files of a bag (after resolve_bag_path's checks)."""
    target = resolve_bag_path(path)
    return _listed_storage(target) if target.is_dir() else [target]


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
        columns = {name: (np.asarray(values_fast[name], dtype=object) if kind == 'string'
                          else np.asarray(values_fast[name], dtype=np.float64))
                   for name, kind in kinds.items()}
        columns['_receive_ns'] = np.asarray(receive_fast, dtype=np.int64)
        if time_kind is None:
            columns['_t_ns'] = columns['_receive_ns']
            return columns, msgtype, 'bag receive time'
        if stamp_is_time:
            columns['_t_ns'] = np.asarray(times_fast, dtype=np.int64)
            return columns, msgtype, ('header stamp' if time_field == 'header.stamp'
                                      else f'field {time_field}')
        columns['_t_s'] = np.asarray(times_fast, dtype=np.float64)
        return columns, msgtype, f'field {time_field}'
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
    columns: Dict[str, np.ndarray] = {}
    for name, kind in kinds.items():
        columns[name] = (np.asarray(values[name], dtype=object) if kind == 'string'
                         else np.asarray(values[name], dtype=np.float64))
    columns['_receive_ns'] = np.asarray(received, dtype=np.int64)
    if get_time is None:
        columns['_t_ns'] = columns['_receive_ns']
        source = 'bag receive time'
    elif stamp_is_time:
        columns['_t_ns'] = np.asarray(times, dtype=np.int64)
        source = 'header stamp' if time_field == 'header.stamp' else f'field {time_field}'
    else:
        columns['_t_s'] = np.asarray(times, dtype=np.float64)
        source = f'field {time_field}'
    return columns, msgtype, source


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


def read_axis_recording(path: PathLike, fields: Optional[TopicFields] = None) -> AxisRecording:
    """The axis samples of a bag as an AxisRecording (see TopicFields and the module docstring).

    With the default fields, the topic must carry qg_msgs/TrackingError (reference_m,
    position_m, error_m, header stamp); its bookkeeping is kept where it is filled in.
    Raises BagError (one line).
    """
    path = Path(path)
    fields = fields or TopicFields()
    notes: List[str] = []
    storage = _storage_files(path)
    with _OpenBag(path, _LAZY) as reader:
        _, main_type = _topic_connections(reader, fields.topic, path)
        specs: Dict[str, Tuple[str, Optional[str]]] = {}
        if fields.is_default:
            if main_type != TRACKING_ERROR_TYPE:
                raise BagError(f'{path}: {fields.topic} carries {main_type}, not '
                               f'{TRACKING_ERROR_TYPE}: name the fields to read '
                               '(--reference-field and --error-field or --position-field)')
            for name, field_path in _TRACKING_ERROR_FIELDS.items():
                specs[name] = (fields.topic, field_path)
        else:
            if fields.reference is None:
                raise BagError(f'{path}: --reference-field is needed with --error-field or '
                               '--position-field')
            if fields.error is None and fields.position is None:
                raise BagError(f'{path}: give --error-field or --position-field (or both)')
            for name in ('reference', 'error', 'position'):
                topic, field_path = _split_field(getattr(fields, name), fields.topic)
                if field_path is not None:
                    specs[name] = (topic, field_path)
        main_specs = {name: fp for name, (topic, fp) in specs.items() if topic == fields.topic}
        bookkeeping: Dict[str, str] = {}
        if main_type == TRACKING_ERROR_TYPE:
            store = _store_for(reader, *(_topic_connections(reader, fields.topic, path)[0:1]),
                               main_type, path)
            present = set(_field_names(store, main_type))
            for name in ('step', 'time_since_reversal_s', 'reversal_direction', 'mode'):
                if name in present:
                    bookkeeping['_' + name] = name
            missing = [n for n in ('current_limited', 'mode', 'time_since_reversal_s',
                                   'reversal_direction') if n not in present]
            if missing:
                notes.append(f'{fields.topic}: an older TrackingError without '
                             f'{", ".join(missing)} (not needed: reversals come from the '
                             'reference)')
        columns, _, time_source = _read_columns(reader, path, fields.topic,
                                                {**main_specs, **bookkeeping}, fields.time,
                                                storage)
        n = columns['_receive_ns'].size
        if n == 0:
            raise BagError(f'{path}: {fields.topic} has no messages')
        time_from = time_source
        if time_source == 'header stamp' and _constant(columns['_t_ns']):
            notes.append(f'{fields.topic}: every header stamp is the same '
                         f'({columns["_t_ns"][0] / 1e9:.9g} s): the bag\'s receive times are used')
            columns['_t_ns'] = columns['_receive_ns']
            time_from = 'bag receive time'
        t_rel, t0 = _relative_seconds(columns, fields.time_scale)
        t_abs_main = t_rel + t0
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
            notes.append(f'{name} from {topic}:{field_path} ({other_source}), matched by time'
                         + (f'; {unmatched} sample(s) without a match dropped' if unmatched else ''))
    reference = columns['reference'] * fields.reference_scale
    position = columns['position'] * fields.position_scale if 'position' in columns else None
    if 'error' in columns:
        error = columns['error'] * fields.error_scale * fields.error_sign
    else:
        error = reference - position
        notes.append('error formed as e = r - x from the reference and the position')
    keep = np.isfinite(reference) & np.isfinite(error)
    if position is not None:
        keep &= np.isfinite(position)
    # NaN samples of the main topic itself are a bad recording; unmatched ones are dropped.
    own_bad = ~np.isfinite(columns['reference']) if specs['reference'][0] == fields.topic else \
        np.zeros(n, dtype=bool)
    for name in ('error', 'position'):
        if name in specs and specs[name][0] == fields.topic:
            own_bad |= ~np.isfinite(columns[name])
    if own_bad.any():
        first = int(np.argmax(own_bad))
        raise BagError(f'{path}: {int(own_bad.sum())} sample(s) of {fields.topic} are NaN or '
                       f'infinite (first: message {first})')
    step = columns.get('_step')
    tau = columns.get('_time_since_reversal_s')
    direction = columns.get('_reversal_direction')
    modes = columns.get('_mode')
    if step is not None and _constant(step):
        step = None
    if tau is not None and direction is not None and (_constant(tau) and _constant(direction)):
        tau = direction = None            # not filled in (a foreign writer)
    if modes is not None and all(m == '' for m in modes):
        modes = None
    trace = AxisRecording(
        t_s=t_rel, reference_m=reference, error_m=error, position_m=position,
        time_origin_s=t0, time_source=time_from,
        step=None if step is None else step.astype(np.int64),
        time_since_reversal_s=tau, reversal_direction=None if direction is None
        else direction.astype(np.int8),
        modes=None if modes is None else tuple(str(m) for m in modes),
        source=str(path), topic=fields.topic, notes=tuple(notes))
    if not keep.all():
        trace = trace.select(keep)
    return trace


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


# -- an identification run: the encoder and the commanded current, joined by step ---------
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
