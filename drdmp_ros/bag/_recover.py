"""reindex_bag: turn an unfinished bag (killed recorder) into a clean one (ros2 bag reindex).

A recorder killed with SIGKILL (or a power cut, or a full disk) leaves an .mcap file without its
summary and footer, possibly ending in a half-written chunk, and no metadata.yaml. Every complete
chunk before that point is intact. :func:`reindex_bag` copies the readable records of each such
file into a new, finished file (same schemas, channels, QoS metadata, log and publish times),
checks that the copy holds them all, swaps it in, and writes metadata.yaml for the whole bag
from what the files contain. Complete files are left untouched; metadata.yaml is always
regenerated, as ``ros2 bag reindex`` does.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

from mcap.records import Channel, Message, Schema

from drdmp_ros.bag._metadata import (
    FileStats,
    TopicStats,
    build_metadata,
    read_metadata,
    write_metadata,
)
from drdmp_ros.bag._msgdefs import MessageDefinition
from drdmp_ros.bag._qos import parse_qos_profiles
from drdmp_ros.bag._reader import _File, _FileState, scan_records, storage_files, topics_from_states
from drdmp_ros.bag._writer import BagWriter

__all__ = ["reindex_bag"]


def _rewrite(path: Path, work: Path) -> tuple[Path, int]:
    """Copy the complete records of ``path`` into a finished file; return it and its count."""
    writer = BagWriter(work, file_name=path.name, background_flush=False, max_chunk_interval=0)
    schemas: dict[int, Schema] = {}
    topics: dict[int, str] = {}
    count = 0
    try:
        for record in scan_records(path, _FileState(path)):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                schema = schemas.get(record.schema_id)
                if schema is None:
                    continue
                writer.add_topic(
                    record.topic,
                    schema.name,
                    qos=parse_qos_profiles(record.metadata.get("offered_qos_profiles", "")),
                    type_hash=record.metadata.get("topic_type_hash", ""),
                    serialization_format=record.message_encoding,
                    definition=MessageDefinition(
                        schema.name, schema.encoding, schema.data.decode("utf-8", "replace")
                    ),
                )
                topics[record.id] = record.topic
            elif isinstance(record, Message) and record.channel_id in topics:
                writer.write(
                    topics[record.channel_id],
                    record.data,
                    record.log_time,
                    publish_time_ns=record.publish_time,
                )
                count += 1
    finally:
        writer.close()
    return writer.file_path, count


def reindex_bag(path: str | Path, *, keep_original: bool = False) -> dict[str, Any]:
    """Repair a bag directory and (re)write its metadata.yaml.

    Parameters
    ----------
    path : str or Path
        The bag directory.
    keep_original : bool, optional
        Keep each damaged file as ``<name>.mcap.damaged`` (default: replace it).

    Returns
    -------
    report : dict
        ``path``, ``message_count``, ``metadata`` (the mapping written) and ``files``: for each
        file its ``path``, whether it was ``rewritten``, its ``messages``, the
        ``discarded_bytes`` of its incomplete tail and the ``problem`` found.

    Raises
    ------
    ValueError
        If ``path`` is not a directory with .mcap files, or a rewritten file does not hold
        every readable message (the original is then left in place).
    """
    bag = Path(path)
    if not bag.is_dir():
        raise ValueError(f"path: expected a bag directory, got {str(bag)!r}")
    paths = storage_files(bag)
    if not paths:
        raise ValueError(f"path: {str(bag)!r} has no .mcap files")
    try:
        old_meta = read_metadata(bag)
    except ValueError:
        old_meta = None  # unreadable: rebuilt from the files
    report_files = []
    for p in paths:
        state = _File(p).state
        entry = {
            "path": p.name,
            "rewritten": False,
            "messages": state.message_count,
            "discarded_bytes": 0,
            "problem": state.problem,
        }
        if not state.complete:
            size = p.stat().st_size
            work = bag / f".reindex-{p.stem}"
            shutil.rmtree(work, ignore_errors=True)
            try:
                new_file, count = _rewrite(p, work)
                check = _File(new_file).state
                if (
                    not check.complete
                    or check.message_count != count
                    or count != state.message_count
                ):
                    raise ValueError(
                        f"{p.name}: the rewritten file holds {check.message_count} "
                        f"of {state.message_count} readable messages; original "
                        "left in place"
                    )
                if keep_original:
                    os.replace(p, p.with_name(p.name + ".damaged"))
                os.replace(new_file, p)
            finally:
                shutil.rmtree(work, ignore_errors=True)
            entry.update(rewritten=True, messages=count, discarded_bytes=size - state.valid_end)
        report_files.append(entry)
    states = [_File(p).state for p in paths]
    infos = topics_from_states(states, old_meta)
    topics = [
        TopicStats(
            t.name,
            t.type,
            t.serialization_format,
            t.offered_qos_profiles,
            t.type_description_hash,
            t.message_count,
        )
        for t in infos.values()
    ]
    files = [FileStats(st.path.name, st.start_ns, st.end_ns, st.message_count) for st in states]
    meta = build_metadata(topics, files, old_meta.get("custom_data") if old_meta else None)
    if old_meta and old_meta.get("ros_distro"):
        meta["ros_distro"] = old_meta["ros_distro"]
    write_metadata(bag, meta)
    return {
        "path": str(bag),
        "message_count": meta["message_count"],
        "files": report_files,
        "metadata": meta,
    }
