"""Exact CDR sizes of rclpy messages.

``rclpy.serialization.serialize_message`` returns a buffer whose length is rmw's *estimate*: for
some messages (a JointState with an empty ``effort``, for instance) it ends with 4 to 8 bytes that
are not part of the message. Lenient readers ignore them; strict ones (rosbags, and anything that
checks that a message consumes its whole buffer) reject the message. :func:`serialize_exact`
trims the buffer to the exact length, computed here from the message's rosidl field types with
the rules of classic little-endian CDR (XCDR1, what rmw_fastrtps uses): a 4-byte encapsulation
header, then each primitive aligned to its own size (at most 8) relative to the end of the
header; strings and sequences are a uint32 count then their elements (a string includes its
terminating NUL); fixed arrays have no count; nested messages are inlined.
"""

from __future__ import annotations

from rosidl_parser.definition import (
    AbstractNestedType,
    AbstractSequence,
    AbstractString,
    AbstractWString,
    Array,
    BasicType,
    NamespacedType,
)

__all__ = ["cdr_size", "serialize_exact"]

_ENCAPSULATION = 4

_BASIC_SIZES = {
    "boolean": 1,
    "octet": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "int64": 8,
    "uint64": 8,
    "double": 8,
}


class UnsupportedCdrType(Exception):
    """The message uses a type whose exact CDR size is not computed here (wstring, long double)."""


def _align(pos: int, n: int) -> int:
    return (pos + n - 1) & -n


def _basic_size(t: BasicType) -> int:
    try:
        return _BASIC_SIZES[t.typename]
    except KeyError:
        raise UnsupportedCdrType(t.typename) from None


def _string_end(pos: int, value: str) -> int:
    return _align(pos, 4) + 4 + len(value.encode("utf-8")) + 1


def _value_end(pos: int, slot_type, value) -> int:
    if isinstance(slot_type, BasicType):
        n = _basic_size(slot_type)
        return _align(pos, n) + n
    if isinstance(slot_type, AbstractString):
        return _string_end(pos, value)
    if isinstance(slot_type, AbstractWString):
        raise UnsupportedCdrType("wstring")
    if isinstance(slot_type, NamespacedType):
        return _message_end(pos, value)
    if isinstance(slot_type, AbstractNestedType):
        count = len(value)
        if isinstance(slot_type, AbstractSequence):
            pos = _align(pos, 4) + 4
        elif not isinstance(slot_type, Array):  # pragma: no cover - no other nested kinds exist
            raise UnsupportedCdrType(type(slot_type).__name__)
        if count == 0:
            return pos
        item = slot_type.value_type
        if isinstance(item, BasicType):
            n = _basic_size(item)
            return _align(pos, n) + n * count
        for element in value:
            pos = _value_end(pos, item, element)
        return pos
    raise UnsupportedCdrType(type(slot_type).__name__)


def _message_end(pos: int, msg) -> int:
    cls = type(msg)
    for name, slot_type in zip(cls._fields_and_field_types, cls.SLOT_TYPES, strict=True):
        pos = _value_end(pos, slot_type, getattr(msg, name))
    return pos


def cdr_size(msg) -> int:
    """Exact length in bytes of ``msg`` serialized as CDR, the 4-byte encapsulation included.

    Parameters
    ----------
    msg : rclpy message
        Any generated ROS 2 message instance.

    Raises
    ------
    UnsupportedCdrType
        For fields of type wstring or long double.
    """
    return _ENCAPSULATION + _message_end(0, msg)


def serialize_exact(msg) -> bytes:
    """``rclpy.serialization.serialize_message(msg)`` without the trailing bytes of the estimate.

    If the message has a field type :func:`cdr_size` does not handle, or the computed length
    exceeds the buffer (which would mean a rule is missing here), rclpy's buffer is returned
    unchanged.
    """
    from rclpy.serialization import serialize_message

    data = serialize_message(msg)
    try:
        size = cdr_size(msg)
    except UnsupportedCdrType:
        return data
    return data[:size] if size < len(data) else data
