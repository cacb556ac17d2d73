"""Fast reading of numeric fields of one topic from a bag, vectorized over messages (no rclpy).

rosbags decodes message by message in Python (about 40 us each with the MCAP records of every
other topic parsed on the way): 60 s of a 1 kHz graph with six topics took 2-3 s to read. Here

1. the raw messages of one topic are fetched without touching the others: from an MCAP file
   through its summary (chunk indexes) and each chunk's message index, or from an sqlite3
   file with one query;
2. the byte offset of each wanted field is found by walking the CDR layout of the first
   message (qg's typestore or the bag's own definitions: alignment, strings and
   sequences as they are in that message), and the fields of every message are gathered with
   numpy at those offsets;
3. the walk is valid for every message only if the variable-length parts before the wanted
   fields (strings such as header.frame_id, sequence counts) have the same length in every
   message: their length prefixes are checked for all messages, and a few messages are also
   decoded in full by rosbags and compared.

Anything else (compressed chunks of an unknown kind, no summary, a layout that varies) returns
None and the caller reads message by message. Values are exactly those rosbags decodes.
"""

from __future__ import annotations

import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ['RawMessages', 'raw_messages', 'gather_fields']

MAGIC = b'\x89MCAP0\r\n'
_SIZES = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
          'int32': 4, 'uint32': 4, 'float32': 4, 'int64': 8, 'uint64': 8, 'float64': 8}
_DTYPES = {'bool': 'u1', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1', 'int16': 'i2',
           'uint16': 'u2', 'int32': 'i4', 'uint32': 'u4', 'float32': 'f4', 'int64': 'i8',
           'uint64': 'u8', 'float64': 'f8'}
_TIME = 'builtin_interfaces/msg/Time'


@dataclass(frozen=True, eq=False)
class RawMessages:
    """The serialized messages of one topic, in receive-time order: receive_ns[i], and
    message i is buffers[buffer_of[i]][starts[i]:starts[i] + lengths[i]] (the buffers are the
    chunks of an MCAP file, mapped, or one blob)."""

    receive_ns: np.ndarray
    buffers: Tuple[np.ndarray, ...]     # uint8
    buffer_of: np.ndarray               # int64
    starts: np.ndarray                  # int64
    lengths: np.ndarray                 # int64

    def message(self, i: int) -> bytes:
        s = int(self.starts[i])
        return self.buffers[int(self.buffer_of[i])][s:s + int(self.lengths[i])].tobytes()

    def __len__(self) -> int:
        return int(self.starts.size)

    def __post_init__(self) -> None:
        if len(self.buffers) == 1:
            groups = [np.arange(self.starts.size)]
        else:
            order = np.argsort(self.buffer_of, kind='stable')
            bounds = np.searchsorted(self.buffer_of[order], np.arange(len(self.buffers) + 1))
            groups = [order[bounds[b]:bounds[b + 1]] for b in range(len(self.buffers))]
        object.__setattr__(self, '_groups', groups)

    def gather(self, offset: int, size: int) -> np.ndarray:
        """(n, size) uint8: the bytes at ``offset`` of every message."""
        out = np.empty((len(self), size), dtype=np.uint8)
        span = np.arange(size)[None, :]
        for buf, index in zip(self.buffers, self._groups):
            if index.size:
                out[index] = buf[(self.starts[index] + offset)[:, None] + span]
        return out


# -- raw messages -----------------------------------------------------------------------------

def _string(buf: bytes, pos: int) -> Tuple[str, int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    return buf[pos + 4:pos + 4 + n].decode('utf-8', 'replace'), pos + 4 + n


def _decompress(data: bytes, compression: str, size: int) -> Optional[bytes]:
    if compression == '':
        return data
    try:
        from rosbags.rosbag2.storage_mcap import DECOMPRESSORS
    except ImportError:
        return None
    if compression not in DECOMPRESSORS:
        return None
    return DECOMPRESSORS[compression](data, size)


def _mcap_messages(data: np.ndarray, topic: str
                   ) -> Optional[List[Tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Per chunk holding the topic: (receive times, its records as uint8, message offsets)."""
    size = data.size
    if size < 8 + 29 + 8 or bytes(data[:8]) != MAGIC or bytes(data[-8:]) != MAGIC:
        return None
    footer = size - 8 - 29
    if data[footer] != 0x02:
        return None
    summary_start = int(data[footer + 9:footer + 17].view('<u8')[0])
    if not summary_start:
        return None
    summary = bytes(data[summary_start:footer])
    channels: List[int] = []
    chunks = []
    pos = 0
    while pos < len(summary):
        op = summary[pos]
        (length,) = struct.unpack_from('<Q', summary, pos + 1)
        body = pos + 9
        if op == 0x04:                                  # Channel
            channel_id, _ = struct.unpack_from('<HH', summary, body)
            name, _ = _string(summary, body + 4)
            if name == topic:
                channels.append(channel_id)
        elif op == 0x08:                                # ChunkIndex
            chunk_start = struct.unpack_from('<Q', summary, body + 16)[0]
            (map_len,) = struct.unpack_from('<I', summary, body + 32)
            entries = {}
            for e in range(body + 36, body + 36 + map_len, 10):
                cid, offset = struct.unpack_from('<HQ', summary, e)
                entries[cid] = offset
            p = body + 36 + map_len + 8
            _, p = _string(summary, p)
            _, uncompressed_size = struct.unpack_from('<QQ', summary, p)
            chunks.append((chunk_start, entries, uncompressed_size))
        pos = body + length
    if not channels:
        return None
    found = []
    for chunk_start, entries, uncompressed_size in chunks:
        wanted = [entries[c] for c in channels if c in entries]
        if not wanted:
            continue
        if data[chunk_start] != 0x06:
            return None
        p = chunk_start + 9 + 28
        name_len = int(data[p:p + 4].view('<u4')[0])
        p += 4
        compression = bytes(data[p:p + name_len]).decode()
        p += name_len
        records_len = int(data[p:p + 8].view('<u8')[0])
        records = data[p + 8:p + 8 + records_len]
        if compression:
            out = _decompress(records.tobytes(), compression, uncompressed_size)
            if out is None or len(out) != uncompressed_size:
                return None
            records = np.frombuffer(out, dtype=np.uint8)
        for index_offset in wanted:
            if data[index_offset] != 0x07:
                return None
            byte_len = int(data[index_offset + 11:index_offset + 15].view('<u4')[0])
            start = index_offset + 15
            pairs = data[start:start + byte_len].view('<u8').reshape(-1, 2)
            found.append((pairs[:, 0].astype(np.int64), records, pairs[:, 1].astype(np.int64)))
    return found


def _from_mcap(path: Path, topic: str) -> Optional[RawMessages]:
    """The topic's messages, read through a memory map (only their bytes are ever read)."""
    import mmap
    with open(path, 'rb') as stream:
        mapped = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
    data = np.frombuffer(mapped, dtype=np.uint8)        # keeps the map open while in use
    found = _mcap_messages(data, topic)
    if found is None:
        return None
    buffers, buffer_of, starts, lengths, receive = [], [], [], [], []
    for t, records, off in found:
        if off.size and (records[off] != 0x05).any():
            return None
        record_len = records[(off[:, None] + 1 + np.arange(8)[None, :])].copy().view('<u8')
        buffer_of.append(np.full(off.size, len(buffers), dtype=np.int64))
        buffers.append(records)
        starts.append(off + 9 + 22)
        lengths.append(record_len.reshape(-1).astype(np.int64) - 22)
        receive.append(t)
    if not buffers:
        empty = np.zeros(0, np.int64)
        return RawMessages(empty, (np.zeros(0, np.uint8),), empty, empty, empty)
    receive_ns = np.concatenate(receive)
    order = np.argsort(receive_ns, kind='stable')
    return RawMessages(receive_ns[order], tuple(buffers), np.concatenate(buffer_of)[order],
                       np.concatenate(starts)[order], np.concatenate(lengths)[order])


def _from_sqlite(path: Path, topic: str) -> Optional[RawMessages]:
    with sqlite3.connect(f'file:{path}?mode=ro', uri=True) as con:
        row = con.execute('SELECT id FROM topics WHERE name = ?', (topic,)).fetchone()
        if row is None:
            return None
        rows = con.execute('SELECT timestamp, data FROM messages WHERE topic_id = ? '
                           'ORDER BY timestamp, id', (row[0],)).fetchall()
    lengths = np.fromiter((len(d) for _, d in rows), dtype=np.int64, count=len(rows))
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1])) if rows else np.zeros(0, np.int64)
    blob = np.frombuffer(b''.join(d for _, d in rows), dtype=np.uint8)
    return RawMessages(np.fromiter((t for t, _ in rows), dtype=np.int64, count=len(rows)),
                       (blob,), np.zeros(len(rows), dtype=np.int64), starts.astype(np.int64),
                       lengths)


def raw_messages(storage_files: Sequence[Path], topic: str) -> Optional[RawMessages]:
    """The raw messages of ``topic`` from the storage files of a bag (in order), or None."""
    found = []
    try:
        for path in storage_files:
            path = Path(path)
            raw = _from_mcap(path, topic) if path.suffix == '.mcap' else (
                _from_sqlite(path, topic) if path.suffix == '.db3' else None)
            if raw is None:
                return None
            found.append(raw)
    except (OSError, sqlite3.Error, struct.error, ValueError, IndexError):
        return None
    if len(found) == 1:
        return found[0]
    buffers, buffer_of = [], []
    for raw in found:
        buffer_of.append(raw.buffer_of + len(buffers))
        buffers.extend(raw.buffers)
    receive = np.concatenate([r.receive_ns for r in found])
    order = np.argsort(receive, kind='stable')
    return RawMessages(receive[order], tuple(buffers), np.concatenate(buffer_of)[order],
                       np.concatenate([r.starts for r in found])[order],
                       np.concatenate([r.lengths for r in found])[order])


# -- the CDR layout of the first message ------------------------------------------------------

class _Layout:
    """Offsets (from the message start) of the fields walked in one message, and the length
    prefixes met on the way (which must be equal in every message for the offsets to hold)."""

    def __init__(self, store, raw: bytes) -> None:
        self.store = store
        self.raw = raw
        self.little = raw[1] == 1
        self.prefix = '<' if self.little else '>'
        self.fields: Dict[str, Tuple[int, str]] = {}   # path -> (offset, base type name)
        self.guards: List[int] = []                     # offsets of uint32 length prefixes
        self.strings: Dict[str, int] = {}               # path -> offset of its length prefix

    def _align(self, pos: int, size: int) -> int:
        body = pos - 4
        return 4 + body + (-body % min(size, 8))

    def _u32(self, pos: int) -> int:
        return struct.unpack_from(self.prefix + 'I', self.raw, pos)[0]

    def walk(self, msgtype: str, pos: int, path: str) -> int:
        for name, (kind, detail) in self.store.fielddefs[msgtype][1]:
            pos = self._walk_field(int(kind), detail, pos, f'{path}.{name}' if path else name)
        return pos

    def _walk_field(self, kind: int, detail, pos: int, path: str) -> int:
        if kind == 1:                                   # base type
            typename = str(detail[0])
            if typename == 'string':
                pos = self._align(pos, 4)
                self.guards.append(pos)
                self.strings[path] = pos
                return pos + 4 + self._u32(pos)
            if typename not in _SIZES:
                raise ValueError(typename)
            pos = self._align(pos, _SIZES[typename])
            self.fields[path] = (pos, typename)
            return pos + _SIZES[typename]
        if kind == 2:                                   # nested message
            return self.walk(str(detail), pos, path)
        inner_kind, inner_detail = int(detail[0][0]), detail[0][1]
        if kind == 3:                                   # fixed array
            count = int(detail[1])
        elif kind == 4:                                 # sequence
            pos = self._align(pos, 4)
            self.guards.append(pos)
            count = self._u32(pos)
            pos += 4
        else:
            raise ValueError(kind)
        for i in range(count):
            pos = self._walk_field(inner_kind, inner_detail, pos, f'{path}[{i}]')
        return pos


def gather_fields(store, msgtype: str, raw: RawMessages, paths: Sequence[str],
                  decode_check: int = 16) -> Optional[Dict[str, np.ndarray]]:
    """{path: values of every message} for numeric field paths (and builtin_interfaces/Time
    paths, as int64 nanoseconds), or None when the layout is not the same in every message."""
    n = len(raw)
    if n == 0:
        return None
    first = raw.message(0)
    if len(first) < 4 or first[0] != 0 or first[1] not in (0, 1):
        return None
    layout = _Layout(store, first)
    try:
        layout.walk(msgtype, 4, '')
    except (ValueError, KeyError, struct.error, IndexError):
        return None
    wanted: Dict[str, List[Tuple[str, int, str]]] = {}
    for path in paths:
        if path in layout.fields:
            offset, typename = layout.fields[path]
            wanted[path] = [('value', offset, typename)]
        elif f'{path}.sec' in layout.fields and f'{path}.nanosec' in layout.fields:
            wanted[path] = [('sec',) + layout.fields[f'{path}.sec'],
                            ('nanosec',) + layout.fields[f'{path}.nanosec']]
        elif path in layout.strings:
            wanted[path] = [('string', layout.strings[path], 'uint32')]
        else:
            return None
    last = max(offset + _SIZES[t] for parts in wanted.values() for _, offset, t in parts)
    if (raw.lengths < last).any():
        return None
    # A wanted string's own length prefix is read per message, it need not be constant.
    last = max(offset if kind == 'string' else offset + _SIZES[t]
               for parts in wanted.values() for kind, offset, t in parts)
    # Every length prefix before the last wanted byte must be the same in every message.
    for guard in layout.guards:
        if guard + 4 > last:
            continue
        values = _column(raw, guard, 'uint32', layout.prefix)
        if (values != values[0]).any():
            return None
    if (raw.gather(1, 1)[:, 0] != first[1]).any():      # one endianness for all
        return None
    out: Dict[str, np.ndarray] = {}
    for path, parts in wanted.items():
        if parts[0][0] == 'string':
            out[path] = _strings(raw, parts[0][1], layout.prefix)
            if out[path] is None:
                return None
        elif parts[0][0] == 'value':
            out[path] = _column(raw, parts[0][1], parts[0][2], layout.prefix)
        else:
            sec = _column(raw, parts[0][1], parts[0][2], layout.prefix).astype(np.int64)
            nsec = _column(raw, parts[1][1], parts[1][2], layout.prefix).astype(np.int64)
            out[path] = sec * 1_000_000_000 + nsec
    # A few messages decoded in full must agree exactly.
    for i in np.unique(np.linspace(0, n - 1, min(decode_check, n)).astype(int)):
        msg = store.deserialize_cdr(raw.message(int(i)), msgtype)
        for path, values in out.items():
            value = msg
            for part in path.replace(']', '').replace('[', '.').split('.'):
                value = value[int(part)] if part.isdigit() else getattr(value, part)
            if hasattr(value, 'sec'):
                value = int(value.sec) * 1_000_000_000 + int(value.nanosec)
            if isinstance(value, str):
                if values[i] != value:
                    return None
            elif values[i] != value and not (isinstance(value, float) and np.isnan(value)
                                             and np.isnan(values[i])):
                return None
    return out


def _column(raw: RawMessages, offset: int, typename: str, prefix: str) -> np.ndarray:
    values = raw.gather(offset, _SIZES[typename]).view(prefix + _DTYPES[typename]).reshape(-1)
    if typename == 'bool':
        return values.astype(bool)
    return values


def _strings(raw: RawMessages, offset: int, prefix: str) -> Optional[np.ndarray]:
    """The string at ``offset`` (its uint32 length prefix, NUL included) of every message."""
    sizes = _column(raw, offset, 'uint32', prefix).astype(np.int64)
    if (sizes < 1).any() or (offset + 4 + sizes > raw.lengths).any():
        return None
    out = np.empty(len(raw), dtype=object)
    if (sizes == sizes[0]).all():
        rows = raw.gather(offset + 4, int(sizes[0]) - 1)
        if (rows == rows[0]).all():                       # the common case: one value
            out[:] = bytes(rows[0]).decode('utf-8', 'replace')
            return out
    cache: Dict[bytes, str] = {}
    for i in range(len(raw)):
        message = raw.message(i)
        key = message[offset + 4:offset + 4 + int(sizes[i]) - 1]
        text = cache.get(key)
        if text is None:
            text = cache[key] = key.decode('utf-8', 'replace')
        out[i] = text
    return out
