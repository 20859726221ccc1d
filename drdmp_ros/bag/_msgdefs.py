"""Full message definitions and type hashes of ROS 2 message types, the way rosbag2 stores them.

rosbag2's MCAP storage puts, in each Schema record, the *full* definition of the channel's type:
the type's ``.msg`` text followed, for every type it uses (recursively, each type once), by a
separator line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text. The order is
a depth-first walk in which each type's dependencies are visited in sorted order, and the names
are spelled as in the ``.msg`` field (``std_msgs/Header``, or ``pkg/Type`` with the enclosing
package for a bare ``Type``). A type without ``.msg`` files falls back to ``.idl`` files (schema
encoding ``ros2idl``, separators ``IDL: pkg/msg/Type``, the root included). This module follows
that behaviour (read from rosbag2_storage_mcap's message_definition_cache), including its list of
primitive type names.

The files are found the way ``ament_index`` finds them: ``<prefix>/share/<pkg>/msg/<Type>.msg``
for each prefix of ``AMENT_PREFIX_PATH`` (completed by :func:`drdmp_ros._env.ros_environment`, so a
plain virtual environment with the ros-jazzy-* wheels works). Nothing here imports rclpy.
"""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from drdmp_ros._env import ros_environment

__all__ = [
    "MessageDefinition",
    "find_share_dir",
    "message_definition",
    "normalize_type_name",
    "type_description_hash",
]

SEPARATOR = "=" * 80 + "\n"

# Type names `pkg/Type` or `pkg/msg/Type` (rosbag2 accepts `srv/` too).
_TYPENAME_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
# The field type at the start of a .msg line ("pkg/Type" in "pkg/Type[] name").
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
# The included files of an .idl definition.
_IDL_INCLUDE_RE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
# rosbag2's list (wstring is missing there too, so a wstring field makes it fall back to IDL).
_PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
    }
)


@dataclass(frozen=True)
class MessageDefinition:
    """A schema as rosbag2 writes it: ``encoding`` is ``ros2msg``, ``ros2idl`` or ``unknown``."""

    type_name: str
    encoding: str
    text: str


class _NotFound(Exception):
    pass


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``.

    Raises
    ------
    ValueError
        If ``type_name`` is not of either form.
    """
    m = _TYPENAME_RE.match(str(type_name))
    if m is None:
        raise ValueError(f"type_name: expected 'pkg/msg/Type' (or 'pkg/Type'), got {type_name!r}")
    return f"{m.group(1)}/{(m.group(2) or 'msg/')}{m.group(3)}"


def _prefixes() -> list[Path]:
    value = ros_environment().get("AMENT_PREFIX_PATH", "")
    return [Path(p) for p in value.split(os.pathsep) if p]


@functools.lru_cache(maxsize=512)
def _share_dir_cached(package: str, prefixes: tuple[Path, ...]) -> Path | None:
    for prefix in prefixes:
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            return prefix / "share" / package
    for prefix in prefixes:  # a package installed without its ament index marker
        if (prefix / "share" / package).is_dir():
            return prefix / "share" / package
    return None


def find_share_dir(package: str) -> Path | None:
    """The ``share/<package>`` directory of the first prefix of ``AMENT_PREFIX_PATH`` having it."""
    return _share_dir_cached(package, tuple(_prefixes()))


def _split(resource: str) -> tuple[str, str, str]:
    m = _TYPENAME_RE.match(resource)
    if m is None:
        raise ValueError(resource)
    return m.group(1), (m.group(2) or "msg/").rstrip("/"), m.group(3)


def _load(resource: str, ext: str) -> str:
    package, namespace, name = _split(resource)
    share = find_share_dir(package)
    if share is None:
        raise _NotFound(resource)
    path = share / namespace / f"{name}{ext}"
    try:
        return path.read_bytes().decode("utf-8")
    except OSError:
        raise _NotFound(resource) from None


def _dependencies(text: str, ext: str, package: str) -> list[str]:
    deps: set[str] = set()
    if ext == ".msg":
        for m in _MSG_FIELD_TYPE_RE.finditer(text):
            t = m.group(1)
            if t in _PRIMITIVES:
                continue
            deps.add(t if "/" in t else f"{package}/{t}")
    else:
        deps.update(m.group(1) for m in _IDL_INCLUDE_RE.finditer(text))
    return sorted(deps)  # std::set<std::string> order (byte order; names are ASCII)


def _full_text(root: str, ext: str, tag: str) -> str:
    seen: set[str] = set()

    def walk(resource: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"message definition of {root} nests too deeply")
        text = _load(resource, ext)
        out = text
        for dep in _dependencies(text, ext, _split(resource)[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + SEPARATOR + f"{tag}: {dep}\n" + walk(dep, depth - 1)
        return out

    if ext == ".msg":
        return walk(root, 50)
    return SEPARATOR + f"{tag}: {root}\n" + walk(root, 50)


@functools.lru_cache(maxsize=512)
def _message_definition_cached(type_name: str, prefixes: tuple[Path, ...]) -> MessageDefinition:
    try:
        return MessageDefinition(type_name, "ros2msg", _full_text(type_name, ".msg", "MSG"))
    except _NotFound:
        pass
    try:
        return MessageDefinition(type_name, "ros2idl", _full_text(type_name, ".idl", "IDL"))
    except (_NotFound, ValueError, RecursionError):
        return MessageDefinition(type_name, "unknown", "")


def message_definition(type_name: str) -> MessageDefinition:
    """The full definition of a message type, as rosbag2 writes it in an MCAP Schema record.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``).

    Returns
    -------
    definition : MessageDefinition
        ``encoding`` is ``ros2msg`` (from ``.msg`` files), ``ros2idl`` (from ``.idl`` files, when
        a ``.msg`` is missing) or ``unknown`` with empty text when neither is installed; rosbag2
        also records the topic in that last case.
    """
    return _message_definition_cached(normalize_type_name(type_name), tuple(_prefixes()))


@functools.lru_cache(maxsize=512)
def _type_hash_cached(type_name: str, prefixes: tuple[Path, ...]) -> str:
    package, namespace, name = _split(type_name)
    share = find_share_dir(package)
    if share is None:
        return ""
    try:
        data = json.loads((share / namespace / f"{name}.json").read_text())
    except (OSError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return str(entry.get("hash_string", ""))
    return ""


def type_description_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``type_name`` from its installed ``<Type>.json``, or ``""``.

    This is the same string rosbag2 stores as ``type_description_hash`` (it takes it from the
    publishers on the graph; rosidl generates the ``.json`` files with the hashes).
    """
    return _type_hash_cached(normalize_type_name(type_name), tuple(_prefixes()))
