"""``sensor_msgs/JointState`` and ``std_msgs/Float64MultiArray`` as CDR bytes (no message objects).

The loop's standard joint messages (``qg_common.joint_interface``) at 1 kHz, written and read
with ``struct`` as the project's own (``qg_common.cdr``: why, and the encoding). JointState:
Header, string[] name, float64[] position, velocity, effort. Float64MultiArray: layout
(MultiArrayDimension[] dim of (string label, uint32 size, uint32 stride), uint32 data_offset),
float64[] data. The bytes written are rclpy's ``serialize_message`` of the same message
(tested field for field); a message in another encoding is read the ordinary way.
"""

from __future__ import annotations

import struct
from typing import Sequence, Tuple

from .cdr import ENCAPSULATION, CdrError, Layout, read_header, stamped_layout, string_items
from .joint_interface import JointLookupError, JointSlot, step_of_stamp

__all__ = ['JointStateWriter', 'Float64ArrayWriter', 'JointStateFields', 'joint_state_from_cdr',
           'float64_array_from_cdr', 'JointStateReader']

_U32 = struct.Struct('<I')

# (sec, nanosec, names, position, velocity, effort)
JointStateFields = Tuple[int, int, Tuple[str, ...], Tuple[float, ...], Tuple[float, ...],
                         Tuple[float, ...]]


class JointStateWriter:
    """JointStates of fixed ``names`` in ``frame_id``; ``fields``: which of position,
    velocity and effort hold one value per joint (the others are empty)."""

    def __init__(self, frame_id: str, names: Sequence[str],
                 fields: Sequence[str] = ('position', 'velocity', 'effort')) -> None:
        layout = stamped_layout(frame_id).add('I')
        self._fixed = [*string_items(frame_id), len(names)]
        for name in names:
            layout.string(name)
            self._fixed += string_items(name)
        for field in ('position', 'velocity', 'effort'):
            layout.array('d', len(names) if field in fields else 0)
        self._struct = layout.struct()
        self._counts = [len(names) if f in fields else 0 for f in ('position', 'velocity',
                                                                   'effort')]

    def pack(self, sec: int, nanosec: int, *values: float) -> bytes:
        """The message stamped (sec, nanosec) with ``values``: the filled fields' in order."""
        items = [sec, nanosec, *self._fixed]
        at = 0
        for count in self._counts:
            items.append(count)
            items += values[at:at + count]
            at += count
        return ENCAPSULATION + self._struct.pack(*items)


class Float64ArrayWriter:
    """Float64MultiArrays of ``count`` values and no dimensions (as forward_command_controller
    takes them)."""

    def __init__(self, count: int) -> None:
        self._struct = Layout().add('II').array('d', count).struct()
        self._count = count

    def pack(self, values: Sequence[float]) -> bytes:
        return ENCAPSULATION + self._struct.pack(0, 0, self._count, *values)


def _align(offset: int, size: int) -> int:
    """``offset`` in the bytes (encapsulation included) aligned to ``size`` from its end."""
    return offset + (-(offset - 4) % size)


def _string(raw: bytes, offset: int) -> Tuple[str, int]:
    offset = _align(offset, 4)
    (length,) = _U32.unpack_from(raw, offset)
    end = offset + 4 + length
    if length < 1 or end > len(raw):
        raise CdrError(f'a string of {length} bytes at {offset} in {len(raw)} bytes')
    return bytes(raw[offset + 4:end - 1]).decode(), end


def _doubles(raw: bytes, offset: int) -> Tuple[Tuple[float, ...], int]:
    offset = _align(offset, 4)
    (count,) = _U32.unpack_from(raw, offset)
    offset += 4
    if not count:
        return (), offset
    offset = _align(offset, 8)
    return struct.unpack_from(f'<{count}d', raw, offset), offset + 8 * count


def joint_state_from_cdr(raw: bytes) -> JointStateFields:
    """(sec, nanosec, names, position, velocity, effort) of a JointState's bytes; CdrError
    for bytes that are not one."""
    try:
        sec, nanosec, offset = read_header(raw)
    except CdrError:
        if len(raw) < 4 or raw[:2] != b'\x00\x00':
            raise
        return _joint_state_decoded(raw)
    try:
        offset = _align(offset, 4)
        (count,) = _U32.unpack_from(raw, offset)
        offset += 4
        if count > len(raw):
            raise CdrError(f'{count} joint names in {len(raw)} bytes')
        names = []
        for _ in range(count):
            name, offset = _string(raw, offset)
            names.append(name)
        position, offset = _doubles(raw, offset)
        velocity, offset = _doubles(raw, offset)
        effort, _ = _doubles(raw, offset)
    except (struct.error, UnicodeDecodeError) as exc:
        raise CdrError(f'not a JointState: {exc}') from None
    return sec, nanosec, tuple(names), position, velocity, effort


def _decoded(raw: bytes, msg_type):
    """A message of another encoding (big endian), the ordinary way; CdrError if it is none."""
    from rclpy.serialization import deserialize_message
    try:
        return deserialize_message(raw, msg_type)
    except Exception as exc:     # rclpy's deserialization errors have no common type
        raise CdrError(f'not a {msg_type.__name__}: {exc}') from None


def _joint_state_decoded(raw: bytes) -> JointStateFields:
    from sensor_msgs.msg import JointState
    msg = _decoded(raw, JointState)
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, tuple(msg.name),
            tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))


def float64_array_from_cdr(raw: bytes) -> Tuple[float, ...]:
    """The data of a Float64MultiArray's bytes (its layout skipped); CdrError for bytes that
    are not one."""
    if len(raw) < 12 or raw[:2] != b'\x00\x01':
        if len(raw) >= 4 and raw[:2] == b'\x00\x00':
            from std_msgs.msg import Float64MultiArray
            return tuple(_decoded(raw, Float64MultiArray).data)
        raise CdrError(f'not little-endian CDR ({bytes(raw[:4]).hex()}, {len(raw)} bytes)')
    try:
        (dims,) = _U32.unpack_from(raw, 4)
        offset = 8
        if dims > len(raw):
            raise CdrError(f'{dims} dimensions in {len(raw)} bytes')
        for _ in range(dims):
            _label, offset = _string(raw, offset)
            offset = _align(offset, 4) + 8          # size, stride
        offset = _align(offset, 4) + 4              # data_offset
        data, _ = _doubles(raw, offset)
    except (struct.error, UnicodeDecodeError) as exc:
        raise CdrError(f'not a Float64MultiArray: {exc}') from None
    return data


_FIELDS = {'position': 3, 'velocity': 4, 'effort': 5}


class JointStateReader:
    """One joint's ``field`` (position, velocity or effort) of the JointStates of a stream,
    with the step of their stamps (``qg_common.joint_interface``: the joint by name, empty:
    the message's only one)."""

    def __init__(self, joint_name: str, field: str, sample_period_s: float) -> None:
        self._slot = JointSlot(joint_name)
        self._field = _FIELDS[field]
        self._what = field
        self._period_ns = int(round(sample_period_s * 1e9))   # as qg_common.stamps.period_ns

    def read(self, raw: bytes) -> Tuple[int, int, int, float]:
        """(sec, nanosec, step, value) of a message's bytes; CdrError or JointLookupError
        (one line) for one without the joint or its value."""
        fields = joint_state_from_cdr(raw)
        names, values = fields[2], fields[self._field]
        index = self._slot.index(names)
        if index >= len(values):
            raise JointLookupError(f'a JointState of {len(names)} joints and {len(values)} '
                                   f'{self._what} values')
        sec, nanosec = fields[0], fields[1]
        return sec, nanosec, step_of_stamp(sec, nanosec, self._period_ns), values[index]
