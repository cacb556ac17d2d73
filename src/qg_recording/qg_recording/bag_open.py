"""Opening a rosbag2 bag (no rclpy): path checks, storage files, rosbags' errors as one-line
BagErrors, and the typestore a bag's messages decode with.

A bag folder (``metadata.yaml`` + MCAP or SQLite3 storage), a bare ``.mcap`` or ``.db3`` file,
or a folder holding exactly one of them without ``metadata.yaml``. Messages decode with the
definitions embedded in the bag; a bag without them (older rosbag2 SQLite3 bags) with the
qg_msgs typestore of ``bag_types``. Every problem is a ``BagError`` whose message is one line
naming the path (``qg_recording.bag``'s docstring lists them). The readers are
``bag_tracking`` (qg's TrackingError), ``axis_reader`` (any topic by field paths,
``field_path``), ``bag_diagnostics`` and ``bag_motion``.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple, Union

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore

from qg_common.topics import CURRENT_COMMAND_TOPIC as _CURRENT_COMMAND
from qg_common.topics import ENCODER_TOPIC as _ENCODER
from qg_common.topics import absolute_topic

from .bag_types import TRACKING_ERROR_TYPE, qg_typestore
from .errors import BagError, BagTypesError

TRACKING_ERROR_TOPIC = '/tracking_error'
ENCODER_TOPIC = absolute_topic(_ENCODER)                 # as the recorder names them in a bag
CURRENT_COMMAND_TOPIC = absolute_topic(_CURRENT_COMMAND)
STORAGE_SUFFIXES = ('.mcap', '.db3')

PathLike = Union[str, Path]


def _one_line(text: object) -> str:
    return ' '.join(str(text).split()).rstrip('.')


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

