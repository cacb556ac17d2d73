"""Writing a rosbag2 bag (MCAP storage, metadata.yaml version 9) of serialized messages (no rclpy).

``BagRecorder`` is the whole recorder except for the subscriptions: it takes the CDR
bytes of each message as received, time-stamps it, writes it unchanged, and keeps
per-topic counts. The ``recorder`` node only feeds it.

Time stamps: one clock per bag. The bag's clock is that of the first stamped message of a
streamed (not latched) topic: a type starting with a ``std_msgs/Header`` or a
``builtin_interfaces/Time`` (``rosgraph_msgs/Clock``), its stamp read straight from the CDR
bytes (the graph runs on simulated time, so the bag's time axis is the simulated one and does
not depend on delivery jitter). Then every message is written on that clock:

* a stamped message at its stamp, when the stamp is on the bag's clock (within an hour of
  it); a stamp on another clock (the tuner's /step_injection stamped with the wall clock,
  1.8e9 s, in a bag of simulated time from 0) is not used: the message is written at the
  bag's current time (the latest streamed stamp) and the summary counts it;
* a message without a stamp at the bag's current time;
* what arrives before the first streamed stamp (latched messages published before the run,
  unstamped ones) is held and written at the bag's start, the first streamed stamp.

A bag whose streamed topics carry no stamp at all (or that holds more than 10000 messages
before one) uses the receive time ``clock_ns()`` for every message instead.

Gaps: for types that start with ``Header header`` then ``uint64 step`` (TrackingError,
EncoderSample, CurrentCommand, PlantDiagnostics) the step of each message is read too;
the published count of such a topic is ``last - first + 1`` and the summary says how
many steps are missing. Steps are expected in increasing order per topic (a reliable
DDS reader keeps each publisher's order); a step not above the last one is counted as
repeated.
"""

from __future__ import annotations

import os
import re
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys.store import Typestore

from .bag_types import (
    CLOCK_TYPE,
    CURRENT_COMMAND_TYPE,
    ENCODER_SAMPLE_TYPE,
    HEADER_TYPE,
    PLANT_DIAGNOSTICS_TYPE,
    STEP_INJECTION_SET_TYPE,
    TIME_TYPE,
    TRACKING_ERROR_TYPE,
    BagTypesError,
    first_fields,
    qg_typestore,
)
from .errors import RecordingError

__all__ = ['BAG_VERSION', 'CHUNK_BYTES', 'CHUNK_EVERY_S', 'DEFAULT_TOPICS', 'DEFAULT_TOPIC_NAMES',
           'OTHER_CLOCK_NS', 'PENDING_LIMIT', 'RESERVE_BYTES', 'BagRecorder', 'BagSummary', 'CdrLayout',
           'QosProvider', 'RecordingError', 'TopicSpec', 'TopicStats', 'cdr_header_step', 'cdr_layout',
           'cdr_stamp_ns', 'parse_topics']

BAG_VERSION = 9
OTHER_CLOCK_NS = 3600 * 1_000_000_000   # a stamp this far from the bag's time is another clock
PENDING_LIMIT = 10000                    # messages held at most before the bag's clock is known
CHUNK_EVERY_S = 1.0                      # a chunk is closed (and flushed) about this often [s]
CHUNK_BYTES = 512 * 1024                 # ... or once it holds this much
CHECK_EVERY = 16                         # messages between two looks at the chunk's age and size
RESERVE_BYTES = 256 * 1024               # kept free on the bag's disk to close it readable


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: its name, its full type name, and whether it is latched."""

    name: str
    msgtype: str                 # e.g. 'qg_msgs/msg/TrackingError'
    transient_local: bool = False


DEFAULT_TOPICS: Tuple[TopicSpec, ...] = (
    TopicSpec('/tracking_error', TRACKING_ERROR_TYPE),
    TopicSpec('/encoder', ENCODER_SAMPLE_TYPE),
    TopicSpec('/current_command', CURRENT_COMMAND_TYPE),
    TopicSpec('/plant/diagnostics', PLANT_DIAGNOSTICS_TYPE),
    TopicSpec('/step_injection', STEP_INJECTION_SET_TYPE, transient_local=True),
    TopicSpec('/clock', CLOCK_TYPE),
)
# The recorder's default ``topics``: the graph's names, relative (they follow the node's
# namespace, run_stack --namespace) but /clock, which a namespaced graph remaps.
DEFAULT_TOPIC_NAMES: Tuple[str, ...] = ('tracking_error', 'encoder', 'current_command',
                                        'plant/diagnostics', 'step_injection', '/clock')
_KNOWN = {spec.name: spec for spec in DEFAULT_TOPICS}
_TOPIC_NAME = re.compile(r'^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$')


def _graph_topic(key: str) -> Optional[TopicSpec]:
    """The graph topic ``key`` names (``/name``), or one under a namespace (``/ns/name``)."""
    for at in [0] + [i for i, c in enumerate(key) if c == '/' and i > 0]:
        known = _KNOWN.get(key[at:])
        if known is not None:
            return known
    return None


def parse_topics(entries: Sequence[str],
                 resolve: Optional[Callable[[str], str]] = None) -> List[TopicSpec]:
    """Topic specs from ``'/name'`` or ``'name'`` (one of the graph's topics) or
    ``'/name:pkg/msg/Type'``. ``resolve(name)`` gives the fully qualified name of each (the
    node's namespace and remappings; default: a relative name under ``/``); a graph topic is
    known by the name as written, made absolute (``encoder`` -> ``/encoder``), also under a
    namespace (``/x/encoder``: the X axis of an XY stage, one recorder for both axes)."""
    specs: List[TopicSpec] = []
    for entry in entries:
        entry = entry.strip()
        written, _, msgtype = entry.partition(':')
        if not _TOPIC_NAME.match(written):
            raise RecordingError(f'topic "{entry}" must be a ROS name like /tracking_error')
        key = '/' + written.lstrip('/')
        name = resolve(written) if resolve is not None else key
        known_key = _graph_topic(key)
        if msgtype:
            if msgtype.count('/') == 1:                      # pkg/Type -> pkg/msg/Type
                msgtype = msgtype.replace('/', '/msg/')
            if msgtype.count('/') != 2:
                raise RecordingError(f'topic "{entry}": type must be pkg/msg/Type')
            known = known_key
            specs.append(TopicSpec(name, msgtype,
                                   known is not None and known.msgtype == msgtype
                                   and known.transient_local))
        elif known_key is not None:
            specs.append(TopicSpec(name, known_key.msgtype, known_key.transient_local))
        else:
            raise RecordingError(
                f'topic "{name}" is not one of the graph\'s topics ('
                + ', '.join(_KNOWN) + '): give its type as /name:pkg/msg/Type')
        if [s.name for s in specs].count(name) > 1:
            raise RecordingError(f'topic "{name}" is listed twice')
    if not specs:
        raise RecordingError('no topics to record')
    return specs


# -- reading the header stamp and the step straight from CDR bytes ----------------------
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
_LE = struct.Struct('<iIi')          # header: sec, nanosec, frame_id length
_BE = struct.Struct('>iIi')
_STEP_LE = struct.Struct('<Q')
_STEP_BE = struct.Struct('>Q')


@dataclass(frozen=True)
class CdrLayout:
    """What can be read from a type's CDR bytes without decoding it."""

    stamped: bool        # the type starts with a Header or a builtin_interfaces/Time
    has_header: bool     # ... with a Header (sec, nanosec, frame_id)
    has_step: bool       # ... then a uint64 named step


def cdr_layout(typestore: Typestore, msgtype: str) -> CdrLayout:
    fields = first_fields(typestore, msgtype, 2)
    has_header = bool(fields) and fields[0][1] == HEADER_TYPE
    stamped = has_header or (bool(fields) and fields[0][1] == TIME_TYPE)
    has_step = has_header and len(fields) > 1 and fields[1] == ('step', 'uint64')
    return CdrLayout(stamped, has_header, has_step)


def cdr_stamp_ns(raw: bytes) -> Optional[int]:
    """The leading stamp [ns] of a CDR message that starts with a Time or Header; None if unreadable."""
    if len(raw) < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        return None          # not plain CDR (XCDR2, parameter lists): no fast path
    sec, nanosec = (_STAMP_LE if raw[1] else _STAMP_BE).unpack_from(raw, 4)
    return sec * 1_000_000_000 + nanosec


def cdr_header_step(raw: bytes) -> Optional[int]:
    """The ``uint64 step`` that follows a Header at the start of a CDR message; None if unreadable."""
    if len(raw) < 16 or raw[0] != 0 or raw[1] not in (0, 1):
        return None
    little = bool(raw[1])
    _, _, frame_len = (_LE if little else _BE).unpack_from(raw, 4)
    body = 12 + frame_len            # offset within the CDR body (after the 4-byte encapsulation)
    body += -body % 8                # uint64 is aligned to 8 within the body
    if frame_len < 0 or 4 + body + 8 > len(raw):
        return None
    return (_STEP_LE if little else _STEP_BE).unpack_from(raw, 4 + body)[0]


# -- per-topic statistics ------------------------------------------------------------
@dataclass
class TopicStats:
    """Counts of one topic; step statistics only for types with a step."""

    topic: str
    has_step: bool
    count: int = 0
    first_step: Optional[int] = None
    last_step: Optional[int] = None
    repeated: int = 0            # messages whose step was not above the last one
    unreadable_steps: int = 0
    other_clock: int = 0         # stamped on another clock than the bag's: written at its time
    first_other_stamp_ns: Optional[int] = None
    # /clock (no step): its ticks counted from the stamps, one tick every ``period_ns`` (the
    # smallest step between two ticks), over its own span and up to ``span_end_ns`` (the
    # bag's last stamp: a /clock that stopped before the other topics lost its tail).
    ticks: bool = False
    first_ns: Optional[int] = None
    last_ns: Optional[int] = None
    period_ns: Optional[int] = None
    span_end_ns: Optional[int] = None

    def add_tick(self, stamp_ns: Optional[int]) -> None:
        """One /clock message of time ``stamp_ns`` (after ``add``)."""
        if stamp_ns is None:
            self.unreadable_steps += 1
        elif self.last_ns is None:
            self.first_ns = self.last_ns = stamp_ns
        elif stamp_ns > self.last_ns:
            step = stamp_ns - self.last_ns
            self.period_ns = step if self.period_ns is None else min(self.period_ns, step)
            self.last_ns = stamp_ns
        else:
            self.repeated += 1

    def add_other_clock(self, stamp_ns: int) -> None:
        self.other_clock += 1
        if self.first_other_stamp_ns is None:
            self.first_other_stamp_ns = stamp_ns

    def add(self, step: Optional[int]) -> None:
        self.count += 1
        if not self.has_step:
            return
        if step is None:
            self.unreadable_steps += 1
        elif self.last_step is None:
            self.first_step = self.last_step = step
        elif step > self.last_step:
            self.last_step = step
        else:
            self.repeated += 1

    @property
    def published(self) -> Optional[int]:
        """Messages the publisher sent, as told by the steps (``last - first + 1``), or for
        /clock by its ticks."""
        if self.ticks:
            if self.first_ns is None or self.period_ns is None:
                return None
            end = self.last_ns
            if self.span_end_ns is not None and self.span_end_ns > end + self.period_ns * 3 // 2:
                end = self.span_end_ns
            return int(round((end - self.first_ns) / self.period_ns)) + 1
        if self.first_step is None or self.last_step is None:
            return None
        return self.last_step - self.first_step + 1

    @property
    def missing(self) -> int:
        """Steps between the first and the last one that never arrived."""
        published = self.published
        if published is None:
            return 0
        return max(0, published - (self.count - self.repeated - self.unreadable_steps))

    def summary(self) -> str:
        text = self._counts()
        if self.other_clock:
            text += (f'; {self.other_clock} stamped on another clock (first '
                     f'{self.first_other_stamp_ns / 1e9:.6g} s) written at the bag\'s time')
        return text

    def _counts(self) -> str:
        if self.ticks and self.published is not None:
            text = (f'{self.topic}: recorded {self.count} of {self.published} published '
                    f'(t {self.first_ns / 1e9:.6g}..{self.last_ns / 1e9:.6g} s, every '
                    f'{self.period_ns / 1e6:.6g} ms, {self.missing} missing')
            if self.repeated:
                text += f', {self.repeated} repeated'
            return text + ')'
        if self.has_step and self.published is not None:
            text = (f'{self.topic}: recorded {self.count} of {self.published} published '
                    f'(steps {self.first_step}..{self.last_step}, {self.missing} missing')
            if self.repeated:
                text += f', {self.repeated} repeated'
            if self.unreadable_steps:
                text += f', {self.unreadable_steps} without a readable step'
            return text + ')'
        return f'{self.topic}: recorded {self.count} message{"" if self.count == 1 else "s"}'


# -- the recorder ----------------------------------------------------------------------
@dataclass
class _Topic:
    spec: TopicSpec
    layout: CdrLayout
    stats: TopicStats
    connection: Optional[Connection] = None


QosProvider = Callable[[str], Sequence[Qos]]


@dataclass
class BagSummary:
    """What a closed bag holds."""

    path: Path
    topics: List[TopicStats] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def missing(self) -> int:
        return sum(t.missing for t in self.topics)

    @property
    def repeated(self) -> int:
        return sum(t.repeated for t in self.topics)

    def lines(self) -> List[str]:
        return [t.summary() for t in self.topics] + [
            f'bag {self.path}: {self.message_count} messages on {len(self.topics)} topics, '
            f'{self.missing} missing' + (f', {self.repeated} repeated' if self.repeated else '')]


class BagRecorder:
    """A rosbag2 bag (MCAP, metadata.yaml v9) being written; ``close()`` makes it complete.

    ``offered_qos(topic)`` is asked once per topic, at its first message, for the QoS
    profiles its publishers offer (stored in the bag like ``ros2 bag record`` does).
    ``clock_ns()`` gives the receive time [ns] of messages without a stamp.
    """

    def __init__(self, path: Path, topics: Sequence[TopicSpec],
                 typestore: Optional[Typestore] = None,
                 offered_qos: Optional[QosProvider] = None,
                 clock_ns: Optional[Callable[[], int]] = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f'output {self.path} exists already: choose a new bag folder')
        try:
            self.typestore = typestore or qg_typestore()
            self._topics: Dict[str, _Topic] = {}
            for spec in topics:
                layout = cdr_layout(self.typestore, spec.msgtype)
                self._topics[spec.name] = _Topic(spec, layout, TopicStats(
                    spec.name, layout.has_step, ticks=spec.msgtype == CLOCK_TYPE))
        except BagTypesError as exc:
            raise RecordingError(str(exc)) from None
        self._offered_qos = offered_qos or (lambda topic: ())
        self._clock_ns = clock_ns or (lambda: 0)
        self._clock_mode: Optional[str] = None       # None (not yet), 'stamps' or 'receive'
        self._now_ns: Optional[int] = None           # the bag's current time
        self._pending: List[Tuple[_Topic, bytes, Optional[int], int]] = []
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise RecordingError(f'cannot create {self.path}: {_cause(exc)}') from None
        self._open = True
        self._summary: Optional[BagSummary] = None
        self._last_chunk = time.monotonic()
        self._unchecked = 0            # messages written since the last look (_every_second)
        self._largest_chunk = 0
        # Space kept on the disk for closing the bag (last chunk, summary, metadata.yaml)
        # when another writer fills it; given back at close or at the first write error.
        self._reserve = self.path / '.qg_reserve'
        try:
            with open(self._reserve, 'wb') as f:
                f.write(b'\0' * RESERVE_BYTES)
        except OSError as exc:
            self._drop_reserve()
            self._writer.storage.abort()
            self._remove_empty()
            raise RecordingError(f'cannot write in {self.path}: {_cause(exc)}') from None

    def _drop_reserve(self) -> None:
        try:
            self._reserve.unlink()
        except OSError:
            pass

    def _remove_empty(self) -> None:
        """Take away a bag folder that holds nothing (so a rerun is not refused)."""
        try:
            for child in self.path.iterdir():
                child.unlink()
            self.path.rmdir()
        except OSError:
            pass

    def flush_chunk(self) -> None:
        """Close the chunk being filled and push it to the file, so that a recorder killed
        now loses at most what came after (``qg_recording.reindex`` recovers the rest). Uses the
        internals of rosbags' MCAP writer (``storage.chunk``, ``close_chunk``, ``bio``);
        guarded: another rosbags only writes its 1 MiB chunks."""
        storage = getattr(self._writer, 'storage', None)
        chunk = getattr(storage, 'chunk', None)
        bio = getattr(chunk, 'bio', None)
        if storage is None or bio is None or not hasattr(storage, 'close_chunk'):
            return
        size = bio.tell()
        if size:
            storage.close_chunk()
            self._largest_chunk = max(self._largest_chunk, size)
        file = getattr(storage, 'bio', None)
        if file is not None and hasattr(file, 'flush'):
            file.flush()

    def _chunk_size(self) -> int:
        try:
            return self._writer.storage.chunk.bio.tell()
        except AttributeError:
            return 0

    def free_bytes(self) -> Optional[int]:
        try:
            st = os.statvfs(self.path)
        except OSError:
            return None
        return st.f_bavail * st.f_frsize

    def _every_second(self) -> None:
        """A chunk closed about every second; a disk about to fill stops the bag in time,
        while it can still be closed readable. Looked at every CHECK_EVERY messages only (the
        clock and the chunk's size cost as much as writing a small message)."""
        self._unchecked += 1
        if self._unchecked < CHECK_EVERY:
            return
        self._unchecked = 0
        now = time.monotonic()
        if now - self._last_chunk < CHUNK_EVERY_S and self._chunk_size() < CHUNK_BYTES:
            return
        self._last_chunk = now
        self.flush_chunk()
        free = self.free_bytes()
        if free is not None and free < 2 * self._largest_chunk + 64 * 1024:
            raise RecordingError(f'the disk of {self.path} is full ({free // 1024} KiB left): '
                                 'stopped recording; the bag keeps what came before')

    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def topics(self) -> List[TopicSpec]:
        return [t.spec for t in self._topics.values()]

    def stats(self, topic: str) -> TopicStats:
        return self._topics[topic].stats

    @property
    def message_count(self) -> int:
        return sum(t.stats.count for t in self._topics.values())

    def _connect(self, topic: _Topic) -> Connection:
        try:
            qos = list(self._offered_qos(topic.spec.name))
        except Exception:  # noqa: BLE001 - a graph query failing must not lose the message
            qos = []
        topic.connection = self._writer.add_connection(
            topic.spec.name, topic.spec.msgtype, typestore=self.typestore,
            serialization_format='cdr', offered_qos_profiles=qos)
        return topic.connection

    def write(self, topic_name: str, raw: bytes) -> None:
        """Write one serialized (CDR) message of ``topic_name`` as it came (at the time the
        module docstring says)."""
        if not self._open:
            raise RecordingError(f'bag {self.path} is closed')
        topic = self._topics[topic_name]
        layout = topic.layout
        stamp = cdr_stamp_ns(raw) if layout.stamped else None
        topic.stats.add(cdr_header_step(raw) if layout.has_step else None)
        if topic.stats.ticks:
            topic.stats.add_tick(stamp)
        streamed = not topic.spec.transient_local
        if self._clock_mode is None:
            if streamed and stamp is not None:
                self._clock_mode, self._now_ns = 'stamps', stamp
                self._flush_pending(stamp)
            else:
                self._pending.append((topic, raw, stamp, self._clock_ns()))
                if len(self._pending) > PENDING_LIMIT:
                    self._clock_mode = 'receive'
                    self._flush_pending(None)
                return
        self._put(topic, raw, stamp, streamed)

    def _put(self, topic: _Topic, raw: bytes, stamp: Optional[int], streamed: bool) -> None:
        if self._clock_mode == 'receive':
            at = max(self._clock_ns(), self._now_ns or 0)
            self._now_ns = at
        elif stamp is not None and abs(stamp - self._now_ns) <= OTHER_CLOCK_NS:
            at = stamp
            if streamed and stamp > self._now_ns:
                self._now_ns = stamp
        else:
            at = self._now_ns
            if stamp is not None:
                topic.stats.add_other_clock(stamp)
        connection = topic.connection or self._connect(topic)
        self._writer.write(connection, at, raw)
        self._every_second()

    def _flush_pending(self, start_ns: Optional[int]) -> None:
        """Write what came before the bag's clock was known: at the bag's start (start_ns), or
        at each message's receive time (start_ns None: the receive-time clock)."""
        pending, self._pending = self._pending, []
        for topic, raw, stamp, received in pending:
            at = received if start_ns is None else start_ns
            if start_ns is not None and stamp is not None and stamp != start_ns \
                    and abs(stamp - start_ns) > OTHER_CLOCK_NS:
                topic.stats.add_other_clock(stamp)
            if start_ns is None:
                self._now_ns = max(self._now_ns or 0, received)
            connection = topic.connection or self._connect(topic)
            self._writer.write(connection, at, raw)

    def close(self) -> BagSummary:
        """Finish the MCAP file and write metadata.yaml; idempotent. The space kept free at
        the start is given back first, so a full disk still gets a readable bag."""
        if self._summary is not None:
            return self._summary
        self._open = False
        self._drop_reserve()
        end = self._now_ns
        for topic in self._topics.values():
            if topic.stats.ticks:
                topic.stats.span_end_ns = end
        try:
            if self._pending:                      # no streamed stamp ever: receive times
                self._clock_mode = 'receive'
                self._flush_pending(None)
            for topic in self._topics.values():
                if topic.connection is None:       # listed in the bag with 0 messages
                    self._connect(topic)
            self._writer.close()
        except (WriterError, OSError) as exc:
            raise RecordingError(f'cannot finish bag {self.path}: {_cause(exc)} (python -m '
                                 f'qg_recording.reindex {self.path} recovers what was written)') from None
        finally:
            self._summary = BagSummary(self.path, [t.stats for t in self._topics.values()])
        return self._summary


def _cause(exc: BaseException) -> str:
    """An OSError as its cause and file (``No space left on device: /x/bag.mcap``)."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror + (f': {exc.filename}' if exc.filename else '')
    return ' '.join(str(exc).split())
