"""The ``metadata.yaml`` of a rosbag2 bag directory (format version 9, as ROS 2 Jazzy writes it).

Layout (key order and style as rosbag2 writes them)::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration:
        nanoseconds: 2000000000
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      message_count: 40
      topics_with_message_count:
        - topic_metadata:
            name: /joint_states
            type: sensor_msgs/msg/JointState
            serialization_format: cdr
            offered_qos_profiles:
              - history: unknown
                ...
            type_description_hash: RIHS01_a13e...
          message_count: 40
      compression_format: ""
      compression_mode: ""
      relative_file_paths:
        - mybag_0.mcap
      files:
        - path: mybag_0.mcap
          starting_time:
            nanoseconds_since_epoch: 1700000000000000000
          duration:
            nanoseconds: 2000000000
          message_count: 40
      custom_data: ~
      ros_distro: jazzy

``duration`` is the last minus the first receive time (MCAP log time); an empty bag has
``starting_time`` 2**63 - 1 and duration 0, as in rosbag2. The same mapping (without the
``rosbag2_bagfile_information`` key) is stored in the MCAP file itself as the Metadata record
``rosbag2`` / ``serialized_metadata``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

import yaml

from drdmp_ros.bag._qos import dump_yaml, parse_qos_profiles

__all__ = [
    "BAG_FORMAT_VERSION",
    "METADATA_FILE",
    "FileStats",
    "TopicStats",
    "build_metadata",
    "read_metadata",
    "write_metadata",
]

BAG_FORMAT_VERSION = 9
METADATA_FILE = "metadata.yaml"
EMPTY_START_NS = 2**63 - 1


@dataclass
class TopicStats:
    """What metadata.yaml records of one topic."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


@dataclass
class FileStats:
    """What metadata.yaml records of one storage file."""

    path: str
    start_ns: int = EMPTY_START_NS
    end_ns: int = 0
    message_count: int = 0

    def add(self, t_ns: int) -> None:
        self.message_count += 1
        self.start_ns = min(self.start_ns, t_ns)
        self.end_ns = max(self.end_ns, t_ns)

    @property
    def duration_ns(self) -> int:
        return max(self.end_ns - self.start_ns, 0) if self.message_count else 0


def ros_distro() -> str:
    """``$ROS_DISTRO``, or ``jazzy`` (the wheels are Jazzy; a venv does not set the variable)."""
    return os.environ.get("ROS_DISTRO") or "jazzy"


def build_metadata(
    topics: list[TopicStats], files: list[FileStats], custom_data: dict[str, str] | None = None
) -> dict[str, Any]:
    """The inner mapping of metadata.yaml (what rosbag2 calls BagMetadata)."""
    count = sum(f.message_count for f in files)
    start = min((f.start_ns for f in files if f.message_count), default=EMPTY_START_NS)
    end = max((f.end_ns for f in files if f.message_count), default=0)
    return {
        "version": BAG_FORMAT_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(end - start, 0) if count else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": parse_qos_profiles(t.offered_qos_profiles),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [
            {
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                "duration": {"nanoseconds": f.duration_ns},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro(),
    }


def write_metadata(bag_dir: str | Path, metadata: dict[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (a temporary file renamed over the old one)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + ".tmp")
    tmp.write_text(dump_yaml({"rosbag2_bagfile_information": metadata}) + "\n")
    os.replace(tmp, path)
    return path


def _get(mapping: dict, key: str, expected: type, where: str):
    if key not in mapping:
        raise ValueError(f"{where}: missing key {key!r}")
    value = mapping[key]
    if not isinstance(value, expected):
        raise ValueError(f"{where}: {key!r} should be {expected.__name__}, got {value!r}")
    return value


def read_metadata(bag_dir: str | Path) -> dict[str, Any] | None:
    """Read and normalize ``metadata.yaml``; ``None`` if the directory has none.

    Accepts every format version rosbag2 wrote (1 to 9): QoS strings of version <= 8 become
    lists of v9 mappings, missing later keys get their defaults, and file paths keep only their
    name (versions < 4 prefixed them with the bag directory).

    Raises
    ------
    ValueError
        If the file is not a rosbag2 metadata file, names another storage than mcap, or uses a
        newer format version than 9.
    """
    path = Path(bag_dir) / METADATA_FILE
    if not path.is_file():
        return None
    where = str(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{where}: not valid YAML ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("rosbag2_bagfile_information"), dict):
        raise ValueError(f"{where}: no 'rosbag2_bagfile_information' mapping")
    info = doc["rosbag2_bagfile_information"]
    version = _get(info, "version", int, where)
    if version > BAG_FORMAT_VERSION:
        raise ValueError(
            f"{where}: bag format version {version} is newer than the supported "
            f"{BAG_FORMAT_VERSION}"
        )
    storage = _get(info, "storage_identifier", str, where)
    if storage != "mcap":
        raise ValueError(f"{where}: storage_identifier {storage!r} is not supported (only mcap)")
    if info.get("compression_mode") and str(info["compression_mode"]).lower() == "file":
        raise ValueError(
            f"{where}: file-compressed bags ({info.get('compression_format')}) are "
            "not supported; decompress the .mcap files first"
        )
    topics = []
    for entry in _get(info, "topics_with_message_count", list, where) or []:
        tm = entry["topic_metadata"]
        topics.append(
            {
                "topic_metadata": {
                    "name": str(tm["name"]),
                    "type": str(tm["type"]),
                    "serialization_format": str(tm.get("serialization_format", "cdr")),
                    "offered_qos_profiles": parse_qos_profiles(tm.get("offered_qos_profiles")),
                    "type_description_hash": str(tm.get("type_description_hash") or ""),
                },
                "message_count": int(entry.get("message_count", 0)),
            }
        )
    files = [PurePath(str(p)).name for p in _get(info, "relative_file_paths", list, where)]
    return {
        "version": version,
        "storage_identifier": storage,
        "duration": {"nanoseconds": int(info.get("duration", {}).get("nanoseconds", 0))},
        "starting_time": {
            "nanoseconds_since_epoch": int(
                info.get("starting_time", {}).get("nanoseconds_since_epoch", EMPTY_START_NS)
            )
        },
        "message_count": int(info.get("message_count", 0)),
        "topics_with_message_count": topics,
        "compression_format": str(info.get("compression_format") or ""),
        "compression_mode": str(info.get("compression_mode") or ""),
        "relative_file_paths": files,
        "files": list(info.get("files") or []),
        "custom_data": info.get("custom_data") or None,
        "ros_distro": str(info.get("ros_distro") or ""),
    }
