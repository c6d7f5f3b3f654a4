# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Messages in their serialized form (CDR), for the hot path of the nodes.

Building a ROS message in Python and publishing it costs tens of microseconds; at 200 samples
of simulation time per second and several times real time that is most of the CPU.  A
`Template` serializes a message once and then only writes the changing numbers (stamps,
floats) into a copy of the bytes at offsets it found by itself (it serializes the template
with a distinct sentinel in each field and looks them up), so no layout is hard-coded.
`CdrReader` walks serialized bytes and reads just the fields a node needs.  Both follow the
XCDR1 encoding rmw_fastrtps uses (a 4-byte encapsulation header, then each primitive aligned
to its size relative to the start of the body).  The tests hold both to rclpy's own
`serialize_message`/`deserialize_message` for random messages.
"""

import struct
from typing import Sequence, Tuple

from rclpy.serialization import deserialize_message, serialize_message

_SENTINEL_BASE = 0x5A17C0DE


def first_stamp_ns(data: bytes) -> int:
    """
    Return the first stamp of a serialized message, in ns (CDR, either byte order).

    The stamp of a rosgraph_msgs/Clock, or of the header of a message that starts with one.
    """
    sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


class CdrError(ValueError):
    """Serialized bytes that do not have the expected form."""


def _split(part: str):
    """Return (attribute, index or None) of one part of a path, such as ``position[1]``."""
    if part.endswith(']'):
        name, index = part[:-1].split('[')
        return name, int(index)
    return part, None


def _resolve(msg, path: str):
    """Return (object, attribute, index) of a path such as ``transforms[1].header.stamp``."""
    parts = path.split('.')
    target = msg
    for part in parts[:-1]:
        name, index = _split(part)
        target = getattr(target, name)
        if index is not None:
            target = target[index]
    name, index = _split(parts[-1])
    return target, name, index


def _set(msg, path: str, value):
    target, name, index = _resolve(msg, path)
    if index is None:
        setattr(target, name, value)
    else:
        values = list(getattr(target, name))
        values[index] = value
        setattr(target, name, values)


def _exact(data: bytes, msg_type) -> bytes:
    """
    Return the serialized message without the padding `serialize_message` may append.

    rclpy sizes its buffer by a bound that counts the alignment of empty sequences; what a
    publisher sends (and strict readers such as rosbags expect) ends with the last field.
    """
    reference = deserialize_message(data, msg_type)
    length = len(data)
    while length > 4:
        try:
            if serialize_message(deserialize_message(data[:length - 1], msg_type)) != \
                    serialize_message(reference):
                break
        except Exception:      # noqa: B902 - too short to deserialize: the end is found
            break
        length -= 1
    return data[:length]


class Template:
    """
    A message serialized once, with some fields to fill in: ``fill(values) -> bytes``.

    Parameters
    ----------
    msg : ROS message
        The template: every field not named in ``fields`` keeps its value (frame ids,
        covariances, joint names); sequences must have their final length.
    fields : sequence of str
        Dotted paths of the fields to fill, in the order ``fill`` takes the values:
        ``float64`` fields, ``header.stamp.sec`` (int32) and ``header.stamp.nanosec``
        (uint32), e.g. ``('header.stamp.sec', 'header.stamp.nanosec', 'twist.twist.linear.x')``;
        a sequence element is written ``position[0]``.

    """

    def __init__(self, msg, fields: Sequence[str]):
        msg = deserialize_message(serialize_message(msg), type(msg))    # a copy of our own
        kinds = tuple('i' if path.endswith('.sec') else 'I' if path.endswith('.nanosec')
                      else 'd' for path in fields)
        patterns = []
        for i, (path, kind) in enumerate(zip(fields, kinds)):
            if kind == 'd':
                pattern = struct.pack('<Q', (_SENTINEL_BASE << 32) | (i + 1))
                _set(msg, path, struct.unpack('<d', pattern)[0])
            else:
                value = _SENTINEL_BASE - i - 1 if kind == 'i' else _SENTINEL_BASE + i + 1
                pattern = struct.pack('<' + kind, value)
                _set(msg, path, value)
            patterns.append(pattern)
        data = _exact(serialize_message(msg), type(msg))
        if data[:2] != b'\x00\x01':
            raise CdrError('only little-endian CDR (encapsulation 0x0001) is supported')
        self._data = bytes(data)
        self._packers = []
        for path, kind, pattern in zip(fields, kinds, patterns):
            offset = self._data.find(pattern)
            if offset < 0 or self._data.find(pattern, offset + 1) >= 0:
                raise CdrError(f'field {path} not found once in the serialized template')
            self._packers.append((struct.Struct('<' + kind).pack_into, offset))
        self.fields = tuple(fields)

    def fill(self, values) -> bytes:
        """Return the serialized message with ``values`` in the template's fields."""
        out = bytearray(self._data)
        for (pack, offset), value in zip(self._packers, values):
            pack(out, offset, value)
        return bytes(out)


def stamp_values(nanoseconds: int) -> Tuple[int, int]:
    """Return (sec, nanosec) of a stamp in integer nanoseconds."""
    return nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000


class CdrReader:
    """
    Read primitives from serialized CDR bytes in order, aligned as XCDR1 aligns them.

    Raises `CdrError` for bytes that end early or are not little-endian CDR.
    """

    __slots__ = ('_data', '_pos')

    def __init__(self, data):
        if len(data) < 4 or data[1] != 1:
            raise CdrError('not little-endian CDR')
        self._data = data
        self._pos = 4

    def _take(self, size: int, fmt: str, count: int = 1):
        pos = self._pos + (-(self._pos - 4)) % size
        end = pos + size * count
        if end > len(self._data):
            raise CdrError('serialized message ends early')
        self._pos = end
        return struct.unpack_from(f'<{count}{fmt}', self._data, pos)

    def uint32(self) -> int:
        """Read an unsigned 32-bit integer."""
        return self._take(4, 'I')[0]

    def int32(self) -> int:
        """Read a signed 32-bit integer."""
        return self._take(4, 'i')[0]

    def doubles(self, count: int) -> tuple:
        """Read ``count`` float64 values."""
        return self._take(8, 'd', count) if count else ()

    def double_sequence(self) -> tuple:
        """Read a sequence<float64>."""
        return self.doubles(self.uint32())

    def string(self) -> str:
        """Return a string read as its length (with the terminating NUL), then its bytes."""
        size = self.uint32()
        end = self._pos + size
        if size < 1 or end > len(self._data):
            raise CdrError('malformed string in serialized message')
        text = bytes(self._data[self._pos:end - 1]).decode('utf-8', 'replace')
        self._pos = end
        return text

    def string_sequence(self) -> tuple:
        """Read a sequence<string>."""
        return tuple(self.string() for _ in range(self.uint32()))

    def stamp_ns(self) -> int:
        """Read a builtin_interfaces/Time as integer nanoseconds."""
        sec = self.int32()
        return sec * 1_000_000_000 + self.uint32()

    def header(self) -> Tuple[int, str]:
        """Read a std_msgs/Header: (stamp [ns], frame_id)."""
        return self.stamp_ns(), self.string()
