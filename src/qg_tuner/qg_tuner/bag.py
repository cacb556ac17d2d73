"""Reading the tracking error e_c from a rosbag2 bag (no rclpy).

``read_tracking_error(path)`` opens, with rosbags' ``AnyReader``:

- a bag folder (``metadata.yaml`` + MCAP or SQLite3 storage): from the ``recorder`` node,
  from rosbags' own Writer, or from ``ros2 bag record`` of Jazzy (MCAP by default);
- a bare ``.mcap`` or ``.db3`` file, or a folder holding exactly one of them without
  ``metadata.yaml`` (a recording whose metadata was never written).

Messages are decoded with the definitions embedded in the bag; a bag without them
(older rosbag2 SQLite3 bags) is decoded with the qg_msgs typestore of ``bag_types``.

Every problem with the bag is a ``BagError`` whose message is one line naming the path:
missing path, not a bag, truncated or corrupt storage, no such topic (the topics the
bag has are listed), wrong message type, no messages, non-finite samples.
"""

from __future__ import annotations

import math
import sqlite3
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple, Union

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore

from .bag_types import TRACKING_ERROR_TYPE, BagTypesError, qg_typestore

from .errors import BagError

TRACKING_ERROR_TOPIC = '/tracking_error'
STORAGE_SUFFIXES = ('.mcap', '.db3')

PathLike = Union[str, Path]


def _one_line(text: object) -> str:
    return ' '.join(str(text).split()).rstrip('.')


# -- the trace -------------------------------------------------------------------------
_FLOAT_FIELDS = ('reference_m', 'position_m', 'error_m', 'current_feedforward_a',
                 'current_feedback_a', 'current_friction_compensation_a',
                 'current_step_injection_a', 'current_total_a', 'time_since_reversal_s')


@dataclass(frozen=True, eq=False)
class TrackingErrorTrace:
    """The controller's samples of one topic, in the order of the bag (read-only arrays).

    One entry per ``qg_msgs/TrackingError`` message. Sign convention: e = r - x.
    """

    step: np.ndarray                             # control step k (int64)
    t_s: np.ndarray                              # header stamp t [s] (simulated time)
    reference_m: np.ndarray                      # reference r [m]
    position_m: np.ndarray                       # measured position x [m]
    error_m: np.ndarray                          # tracking error e = r - x [m]
    current_feedforward_a: np.ndarray            # C_FF [A]
    current_feedback_a: np.ndarray               # C_FB (PID) [A]
    current_friction_compensation_a: np.ndarray  # friction table, read with r [A]
    current_step_injection_a: np.ndarray         # injected step [A]
    current_total_a: np.ndarray                  # commanded total after the limit [A]
    current_limited: np.ndarray                  # the limit clipped the total (bool)
    time_since_reversal_s: np.ndarray            # tau since the last reversal [s]
    reversal_direction: np.ndarray               # velocity sign after it: +1, -1, 0 (int8)
    modes: Tuple[str, ...]                       # controller mode of each sample
    source: str = ''                             # the bag it was read from
    topic: str = TRACKING_ERROR_TOPIC

    def __len__(self) -> int:
        return int(self.step.shape[0])

    @property
    def mode(self) -> str:
        """The controller mode of every sample, or ``'mixed'`` when it changed in the bag."""
        distinct = set(self.modes)
        return self.modes[0] if len(distinct) == 1 else 'mixed'

    @property
    def missing_steps(self) -> int:
        """Steps between the first and the last sample that are not in the trace."""
        if len(self) == 0:
            return 0
        return int(self.step.max() - self.step.min() + 1 - np.unique(self.step).size)

    def select(self, mask: np.ndarray) -> 'TrackingErrorTrace':
        """The samples where ``mask`` (bool array, or indices) selects them."""
        arrays = {f.name: _frozen(getattr(self, f.name)[mask]) for f in fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        modes = tuple(np.asarray(self.modes, dtype=object)[mask])
        return TrackingErrorTrace(**arrays, modes=modes, source=self.source, topic=self.topic)

    def with_mode(self, mode: str) -> 'TrackingErrorTrace':
        """The samples recorded in controller mode ``mode``."""
        return self.select(np.array([m == mode for m in self.modes], dtype=bool))


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


# -- opening a bag ---------------------------------------------------------------------
def resolve_bag_path(path: PathLike) -> Path:
    """The path rosbags opens for ``path``: a bag folder, or a bare storage file."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (the path does not exist)')
    if path.is_dir():
        if (path / 'metadata.yaml').is_file():
            return path
        storage = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file())
        if len(storage) == 1:
            return storage[0]
        if not storage:
            raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml, no .mcap or .db3 file)')
        raise BagError(f'{path}: no metadata.yaml and {len(storage)} storage files '
                       f'({", ".join(p.name for p in storage)}): open one of them')
    if path.name == 'metadata.yaml':
        return path.parent
    if path.suffix in STORAGE_SUFFIXES:
        return path
    raise BagError(f'{path}: not a rosbag2 bag (expected a bag folder with metadata.yaml, '
                   'an .mcap or a .db3 file)')


def _open_error(path: Path, exc: BaseException) -> BagError:
    """One line for what rosbags or sqlite said when opening or reading ``path``."""
    detail = _one_line(exc) or type(exc).__name__
    lowered = detail.lower()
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


_READ_ERRORS = (AnyReaderError, ReaderError, SerdeError, TypesysError, sqlite3.Error, OSError,
                KeyError, ValueError, TypeError, AssertionError, IndexError, EOFError)


class _OpenBag:
    """AnyReader, with every error of rosbags turned into a one-line BagError."""

    def __init__(self, path: PathLike, default_typestore: Optional[Typestore]) -> None:
        self.path = Path(path)
        self.target = resolve_bag_path(self.path)
        self.default_typestore = default_typestore
        self.reader: Optional[AnyReader] = None

    def __enter__(self) -> AnyReader:
        try:
            reader = AnyReader([self.target], default_typestore=self.default_typestore)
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


def read_tracking_error(path: PathLike, topic: str = TRACKING_ERROR_TOPIC) -> TrackingErrorTrace:
    """The ``qg_msgs/TrackingError`` samples of ``topic`` in the bag at ``path``.

    Raises:
        BagError: one line saying what is wrong with the bag (see the module docstring).
    """
    path = Path(path)
    with _OpenBag(path, _default_typestore()) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            raise BagError(f'{path}: no topic {topic} in the bag ({_describe_topics(reader)})')
        wrong = sorted({c.msgtype for c in connections if c.msgtype != TRACKING_ERROR_TYPE})
        if wrong:
            raise BagError(f'{path}: {topic} carries {", ".join(wrong)}, not {TRACKING_ERROR_TYPE}')
        store = _typestore_for(reader, connections, path)
        columns: Dict[str, list] = {name: [] for name in (
            'step', 't_s', *_FLOAT_FIELDS, 'current_limited', 'reversal_direction', 'mode')}
        for msg in _decoded(reader, connections, path, store, TRACKING_ERROR_TYPE, topic):
            try:
                stamp = msg.header.stamp
                columns['step'].append(int(msg.step))
                columns['t_s'].append((stamp.sec * 1_000_000_000 + stamp.nanosec) / 1e9)
                for name in _FLOAT_FIELDS:
                    columns[name].append(float(getattr(msg, name)))
                columns['current_limited'].append(bool(msg.current_limited))
                columns['reversal_direction'].append(int(msg.reversal_direction))
                columns['mode'].append(str(msg.mode))
            except AttributeError as exc:
                raise BagError(f'{path}: the {topic} messages lack a field of '
                               f'{TRACKING_ERROR_TYPE} ({_one_line(exc)}): recorded with '
                               'another version of qg_msgs') from None
    if not columns['step']:
        raise BagError(f'{path}: {topic} has no messages')
    trace = _build_trace(columns, str(path), topic)
    _check_finite(trace, path)
    return trace


def _build_trace(columns: Dict[str, list], source: str, topic: str) -> TrackingErrorTrace:
    arrays = {name: _frozen(np.asarray(columns[name], dtype=np.float64))
              for name in ('t_s', *_FLOAT_FIELDS)}
    return TrackingErrorTrace(
        step=_frozen(np.asarray(columns['step'], dtype=np.int64)),
        current_limited=_frozen(np.asarray(columns['current_limited'], dtype=bool)),
        reversal_direction=_frozen(np.asarray(columns['reversal_direction'], dtype=np.int8)),
        modes=tuple(columns['mode']), source=source, topic=topic, **arrays)


def _check_finite(trace: TrackingErrorTrace, path: Path) -> None:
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


PLANT_DIAGNOSTICS_TYPE = 'qg_msgs/msg/PlantDiagnostics'


@dataclass(frozen=True, eq=False)
class PlantDiagnosticsTrace:
    """What only the simulator knows, per control period: the true friction between samples.

    step, t_s [s] (start of each period), current_a [A]; substep_t_s [s] and
    substep_friction_a [A] (= T_rf / K_T), flattened over all periods, one per 10 us substep.
    """

    step: np.ndarray
    t_s: np.ndarray
    current_a: np.ndarray
    substep_t_s: np.ndarray
    substep_friction_a: np.ndarray


def read_plant_diagnostics(path: PathLike,
                           topic: str = '/plant/diagnostics') -> Optional[PlantDiagnosticsTrace]:
    """The plant's diagnostics in the bag, or None when the bag has none (a real machine's)."""
    path = Path(path)
    with _OpenBag(path, _default_typestore()) as reader:
        connections = [c for c in reader.connections
                       if c.topic == topic and c.msgtype == PLANT_DIAGNOSTICS_TYPE]
        if not connections:
            return None
        store = (reader.typestore if PLANT_DIAGNOSTICS_TYPE in reader.typestore.fielddefs
                 else _default_typestore())
        steps, starts, currents, sub_t, sub_f = [], [], [], [], []
        for msg in _decoded(reader, connections, path, store, PLANT_DIAGNOSTICS_TYPE, topic):
            t0 = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) / 1e9
            friction = np.asarray(msg.friction_torque_nm, dtype=float)
            steps.append(int(msg.step))
            starts.append(t0)
            currents.append(float(msg.current_a))
            sub_t.append(t0 + np.arange(friction.size) * msg.substep_period_s)
            sub_f.append(friction / msg.torque_constant_nm_per_a)
    if not steps:
        return None
    return PlantDiagnosticsTrace(
        step=_frozen(np.asarray(steps, dtype=np.int64)), t_s=_frozen(np.asarray(starts)),
        current_a=_frozen(np.asarray(currents)), substep_t_s=_frozen(np.concatenate(sub_t)),
        substep_friction_a=_frozen(np.concatenate(sub_f)))
