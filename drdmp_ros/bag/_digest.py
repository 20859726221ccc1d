"""A digest of a ROS message's content, the same for every way the message travelled.

The recorder acknowledges what it wrote by a digest that the publisher can compute of what it
published (docs/ros_stack.md, "Integrity"). The serialized CDR bytes cannot be that digest:

- rmw_fastrtps leaves the alignment padding inside a serialized message uninitialized, so
  ``rclpy.serialization.serialize_message`` of one message gives different bytes from call to
  call (a RolloutRequest: the 3 bytes after ``session_id``);
- a received sample may carry 1-3 zero bytes of trailing padding that the encapsulation
  header does not announce (seen for payloads under the fragment size; larger ones arrive
  unpadded).

:func:`message_sha256` hashes the message's fields instead, in their declared order, through
a canonical text: strings and integers as they are, floats by :meth:`float.hex` (exact; NaN
and the infinities included), byte fields as hex, sequences as lists, nested messages as
objects. It works for any generated rclpy message class.
"""

from __future__ import annotations

import array
import hashlib
import json

__all__ = ["message_sha256"]


def _canonical(value):
    if hasattr(value, "get_fields_and_field_types"):  # a message
        return {name: _canonical(getattr(value, name))
                for name in value.get_fields_and_field_types()}
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return value.hex()
    if isinstance(value, bytes | bytearray):  # byte / uint8[] fields, a `byte` value
        return bytes(value).hex()
    if isinstance(value, list | tuple | array.array):
        return [_canonical(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays (fixed-size numeric arrays) and scalars
        return _canonical(value.tolist())
    raise ValueError(f"message field value: expected a ROS message field, got "
                     f"{type(value).__name__}")


def message_sha256(msg) -> str:
    """SHA-256 (lowercase hex) of a ROS message's content (module docstring).

    Parameters
    ----------
    msg : rclpy message
        An instance of a generated message class (received, deserialized, or about to be
        published).

    Returns
    -------
    digest : str
        64 hex digits; equal for equal field values, whatever the serialization's padding.

    Raises
    ------
    ValueError
        ``msg`` is not a message (no ``get_fields_and_field_types``).
    """
    if not hasattr(msg, "get_fields_and_field_types"):
        raise ValueError(f"msg: expected a ROS message, got {type(msg).__name__}")
    text = json.dumps(_canonical(msg), separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
