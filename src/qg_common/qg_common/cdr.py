"""The loop's messages as CDR bytes, written and read with ``struct``: no message objects.

Why: at 1 kHz a ROS message object cost more than the physics. Building one (rosidl's
``__init__`` and checked setters) and converting it to C to serialize it took 20-60 us per
message here; ``struct.pack`` of the same bytes about 1 us, and publishing bytes
(``Publisher.publish(bytes)``, rclpy's raw path) skips the conversion; a raw subscription
(``raw=True``) likewise skips building the received message. The messages are those of
rclpy's ``serialize_message`` (tested message by message: as long, every field the same; the
alignment padding, which rclpy leaves uninitialised, is zero here), so every reader - another
node, ``ros2 topic echo``, a bag - sees the same messages.

The encoding is XCDR1 little endian (encapsulation ``00 01 00 00``), as Fast DDS and rclpy write
it: each primitive aligned to its size (8 at most) counted from the end of the 4-byte
encapsulation; a string is a uint32 length counting its NUL, its bytes and the NUL; a sequence a
uint32 count and its elements. ``std_msgs/Header`` is (int32 sec, uint32 nanosec, string
frame_id). A message in another encoding (big endian) raises ``CdrError``: the caller then
decodes it the ordinary way (``rclpy.serialization.deserialize_message``).
"""

from __future__ import annotations

import struct
from typing import Dict, Tuple

__all__ = ['CdrError', 'ENCAPSULATION', 'Layout', 'stamped_layout', 'string_items',
           'read_header', 'StampedReader', 'Strings', 'encoder_sample_from_cdr']

ENCAPSULATION = b'\x00\x01\x00\x00'     # CDR_LE, no options
_HEADER = struct.Struct('<iII')          # sec, nanosec, frame_id length (with its NUL)


class CdrError(ValueError):
    """Bytes this module does not read (another encoding, too short)."""


class Layout:
    """A struct format of CDR fields in order, with the alignment padding between them."""

    def __init__(self) -> None:
        self.format = '<'
        self.offset = 0          # from the end of the encapsulation [bytes]

    def add(self, codes: str) -> 'Layout':
        """Primitives by struct code (``b ? i I q Q d``), each aligned to its size."""
        for code in codes:
            size = struct.calcsize(code)
            pad = -self.offset % size
            self.format += (f'{pad}x' if pad else '') + code
            self.offset += pad + size
        return self

    def array(self, code: str, count: int) -> 'Layout':
        """A sequence of ``count`` primitives: its uint32 count, then the elements (aligned)."""
        self.add('I')
        if count == 0:       # no element, no alignment (an empty sequence is its count alone)
            return self
        size = struct.calcsize(code)
        pad = -self.offset % size
        self.format += (f'{pad}x' if pad else '') + f'{count}{code}'
        self.offset += pad + count * size
        return self

    def string(self, text: str) -> 'Layout':
        """A string whose bytes are packed as one ``s`` item (its uint32 length first)."""
        length = len(text.encode()) + 1
        self.add('I')
        self.format += f'{length}s'
        self.offset += length
        return self

    def struct(self) -> struct.Struct:
        return struct.Struct(self.format)


def stamped_layout(frame_id: str) -> Layout:
    """The layout of a ``std_msgs/Header`` with ``frame_id``: pack (sec, nanosec, length,
    frame bytes with their NUL) first."""
    return Layout().add('iI').string(frame_id)


def string_items(text: str) -> Tuple[int, bytes]:
    """What ``Layout.string`` packs: the length with the NUL, and the bytes with it."""
    data = text.encode() + b'\0'
    return len(data), data


def read_header(raw: bytes) -> Tuple[int, int, int]:
    """(sec, nanosec, offset in ``raw`` of the first field after the header) of a stamped
    message; CdrError for bytes not in CDR_LE."""
    if len(raw) < 16 or raw[1] != 1 or raw[0] != 0:
        raise CdrError(f'not little-endian CDR ({bytes(raw[:4]).hex()}, {len(raw)} bytes)')
    sec, nanosec, length = _HEADER.unpack_from(raw, 4)
    return sec, nanosec, 4 + 12 + length


class StampedReader:
    """The fields after the header of a stamped message whose first one aligns to 8
    (``body``: their struct codes, e.g. ``'Qd'``)."""

    def __init__(self, body: str) -> None:
        self._body = struct.Struct('<' + body)

    def read(self, raw: bytes) -> Tuple:
        """(sec, nanosec, *fields); CdrError for bytes it cannot read."""
        sec, nanosec, offset = read_header(raw)
        offset += -(offset - 4) % 8
        try:
            return (sec, nanosec, *self._body.unpack_from(raw, offset))
        except struct.error as exc:
            raise CdrError(str(exc)) from None


class Strings:
    """Structs of one layout per value of its last field, a string (e.g. a mode's name):
    ``get(text)`` builds a layout once per distinct text."""

    def __init__(self, build) -> None:
        self._build = build
        self._cache: Dict[str, Tuple[struct.Struct, int, bytes]] = {}

    def get(self, text: str) -> Tuple[struct.Struct, int, bytes]:
        found = self._cache.get(text)
        if found is None:
            found = self._cache[text] = (self._build(text).struct(), *string_items(text))
        return found


_ENCODER_SAMPLE = StampedReader('Qqdd')


def encoder_sample_from_cdr(raw: bytes) -> Tuple[int, int, int, float]:
    """(sec, nanosec, step, position [m]) of an /encoder message's bytes (any frame id; another
    encoding decoded the ordinary way): what the controller and another axis' plant read."""
    try:
        sec, nanosec, step, _counts, position_m, _resolution = _ENCODER_SAMPLE.read(raw)
    except CdrError:
        from rclpy.serialization import deserialize_message

        from qg_msgs.msg import EncoderSample
        msg = deserialize_message(raw, EncoderSample)
        return msg.header.stamp.sec, msg.header.stamp.nanosec, msg.step, msg.position_m
    return sec, nanosec, step, position_m
