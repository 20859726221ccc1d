"""rosbag2-compatible MCAP bags, in-process: BagWriter, BagReader, bag_info, reindex_bag.

Everything written is read back by a second, independent implementation too (rosbags 0.11.9:
its rosbag2 Reader, its own MCAP parser and CDR deserializer, with types built only from the
message definitions stored in our bags), and by the mcap library for chunk boundaries. Expected
values come from the messages the tests build, from the .msg files, and from the rosbag2
conventions (docs/bags.md), never from the code under test.
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.records import Chunk, Message  # noqa: E402
from mcap.stream_reader import breakup_chunk  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.rosbag2 import Reader as RosbagsReader  # noqa: E402
from rosbags.rosbag2 import Writer as RosbagsWriter  # noqa: E402
from rosbags.rosbag2.enums import StoragePlugin  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import (  # noqa: E402
    Float64MultiArray,
    Header,
    MultiArrayDimension,
    MultiArrayLayout,
    String,
)
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from drdmp_ros.bag import (  # noqa: E402
    BagReader,
    BagWriter,
    bag_info,
    format_bag_info,
    message_definition,
    reindex_bag,
)
from drdmp_ros.bag._cdr import serialize_exact  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_bag_messages import STACK_TOPICS, T0, same_fields, stack_message  # noqa: E402

pytestmark = pytest.mark.ros

SEP = "=" * 80 + "\n"


def independent_typestore(reader: RosbagsReader):
    """A rosbags typestore knowing only the definitions stored in the bag itself."""
    store = get_typestore(Stores.EMPTY)
    for conn in reader.connections:
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    return store


def write_stack_bag(path: Path, n: int, **kwargs) -> dict[str, list]:
    """Write n messages per stack topic (interleaved, 10 ms apart); return what was written."""
    written = {t: [] for t in STACK_TOPICS}
    with BagWriter(path, **kwargs) as bag:
        for topic, type_name in STACK_TOPICS.items():
            bag.add_topic(topic, type_name)
        k = 0
        for i in range(n):
            for topic in STACK_TOPICS:
                msg = stack_message(topic, i, width=32, height=24)
                t = T0 + k * 10_000_000
                bag.write(topic, msg, t)
                written[topic].append((t, msg))
                k += 1
    return written


def share(package: str) -> Path:
    return Path(sys.prefix, "share", package)


# --------------------------------------------------------------------------------------------
def test_full_message_definition_has_rosbag2_layout():
    """The .msg text of the type, then each nested type once: 80 '=' + 'MSG: pkg/Type' + text."""
    js = (share("sensor_msgs") / "msg" / "JointState.msg").read_text()
    header = (share("std_msgs") / "msg" / "Header.msg").read_text()
    stamp = (share("builtin_interfaces") / "msg" / "Time.msg").read_text()
    expected = (
        js
        + "\n"
        + SEP
        + "MSG: std_msgs/Header\n"
        + header
        + "\n"
        + SEP
        + "MSG: builtin_interfaces/Time\n"
        + stamp
    )
    d = message_definition("sensor_msgs/msg/JointState")
    assert (d.encoding, d.text) == ("ros2msg", expected)
    # several dependencies: visited depth-first, each one's in sorted order, each type once
    jt = message_definition("trajectory_msgs/JointTrajectory")
    assert jt.type_name == "trajectory_msgs/msg/JointTrajectory"
    names = [line for line in jt.text.splitlines() if line.startswith("MSG: ")]
    assert names == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: trajectory_msgs/JointTrajectoryPoint",
        "MSG: builtin_interfaces/Duration",
    ]
    assert jt.text.startswith(
        (share("trajectory_msgs") / "msg" / "JointTrajectory.msg").read_text()
    )
    assert message_definition("builtin_interfaces/msg/Time").text == stamp
    assert message_definition("nonexistent_pkg/msg/Nothing").encoding == "unknown"
    with pytest.raises(ValueError, match="type_name"):
        message_definition("not a type")


@pytest.mark.parametrize("type_name", sorted(set(STACK_TOPICS.values())))
def test_definitions_define_the_same_fields_as_the_installed_types(type_name):
    """rosbags builds the type from our schema text alone; its fields are rclpy's."""
    d = message_definition(type_name)
    types = get_types_from_msg(d.text, type_name)
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    pkg, _, name = type_name.split("/")
    cls = getattr(__import__(f"{pkg}.msg", fromlist=[name]), name)
    ours = list(cls.get_fields_and_field_types())
    theirs = [f[0] for f in store.get_msgdef(type_name).fields]
    assert theirs == ours


def test_round_trip_of_every_stack_message_type(tmp_path):
    """BagWriter -> BagReader gives equal messages, in time order, with their topics and types."""
    bag = tmp_path / "rollout"
    written = {t: [] for t in STACK_TOPICS}
    with BagWriter(bag) as w:
        k = 0
        for i in range(3):
            for topic in STACK_TOPICS:
                msg = stack_message(topic, i)  # 320 x 240 images, the stack's size
                w.write(topic, msg, T0 + k)  # topics are added from the messages' types
                written[topic].append(msg)
                k += 1
    reader = BagReader(bag)
    assert reader.complete
    assert {n: t.type for n, t in reader.topics().items()} == STACK_TOPICS
    got = {t: [] for t in STACK_TOPICS}
    times = []
    for topic, type_name, t_ns, msg in reader.messages():
        assert type_name == STACK_TOPICS[topic]
        got[topic].append(msg)
        times.append(t_ns)
    assert times == sorted(times) and times[0] == T0 and len(times) == 3 * len(STACK_TOPICS)
    for topic in STACK_TOPICS:
        assert got[topic] == written[topic], topic
    # raw bytes: the exact CDR, i.e. rclpy's buffer without the padding of its size estimate
    first = next(reader.messages("/joint_states", raw=True)).msg
    full = serialize_message(written["/joint_states"][0])
    assert len(first) < len(full)  # rclpy's buffer is longer than the message for this one
    assert reader.deserialize("sensor_msgs/msg/JointState", first) == written["/joint_states"][0]


def test_rosbags_reads_our_bag_with_types_from_our_schemas(tmp_path):
    """Independent reader: rosbags' rosbag2 Reader + CDR deserializer, no installed types."""
    written = write_stack_bag(tmp_path / "b", 4)
    with RosbagsReader(tmp_path / "b") as r:
        assert {c.topic: c.msgtype for c in r.connections} == STACK_TOPICS
        assert {c.topic: c.msgcount for c in r.connections} == dict.fromkeys(STACK_TOPICS, 4)
        assert r.message_count == 4 * len(STACK_TOPICS)
        assert r.duration == (4 * len(STACK_TOPICS) - 1) * 10_000_000 + 1
        for c in r.connections:  # offered QoS and the installed type's RIHS01 hash
            (qos,) = c.ext.offered_qos_profiles
            assert (qos.history.name, qos.depth, qos.reliability.name, qos.durability.name) == (
                "KEEP_LAST",
                10,
                "RELIABLE",
                "VOLATILE",
            )
            pkg, _, name = c.msgtype.split("/")
            doc = json.loads((share(pkg) / "msg" / f"{name}.json").read_text())
            assert c.digest == doc["type_hashes"][0]["hash_string"]
            assert c.digest.startswith("RIHS01_")
        store = independent_typestore(r)
        seen = {t: 0 for t in STACK_TOPICS}
        for conn, t_ns, raw in r.messages():
            obj = store.deserialize_cdr(raw, conn.msgtype)  # strict about the buffer length
            t_expected, msg = written[conn.topic][seen[conn.topic]]
            assert t_ns == t_expected
            same_fields(msg, obj, conn.topic)
            assert len(store.serialize_cdr(obj, conn.msgtype)) == len(raw)  # exact CDR size
            seen[conn.topic] += 1
    assert seen == dict.fromkeys(STACK_TOPICS, 4)


def test_mcap_file_layout_follows_rosbag2(tmp_path):
    """Profile ros2, ros2msg schemas, cdr channels with QoS + type hash, indexes, metadata."""
    write_stack_bag(tmp_path / "b", 2, chunk_size=4096)
    (mcap_file,) = (tmp_path / "b").glob("*.mcap")
    assert mcap_file.name == "b_0.mcap"
    with open(mcap_file, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 2 * len(STACK_TOPICS)
        assert len(summary.chunk_indexes) > 1
        assert all(ci.message_index_length > 0 for ci in summary.chunk_indexes)
        assert {s.name: s.encoding for s in summary.schemas.values()} == dict.fromkeys(
            STACK_TOPICS.values(), "ros2msg"
        )
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable" and qos[0]["history"] == "keep_last"
        (meta,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        inner = yaml.safe_load(meta.metadata["serialized_metadata"])
    outer = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    assert inner == outer["rosbag2_bagfile_information"]
    info = inner
    assert (info["version"], info["storage_identifier"]) == (9, "mcap")
    assert info["relative_file_paths"] == ["b_0.mcap"]
    assert info["message_count"] == 2 * len(STACK_TOPICS)
    assert info["starting_time"] == {"nanoseconds_since_epoch": T0}
    assert info["duration"] == {"nanoseconds": (2 * len(STACK_TOPICS) - 1) * 10_000_000}
    assert info["files"][0]["message_count"] == 2 * len(STACK_TOPICS)
    counts = {
        e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]
    }
    assert counts == dict.fromkeys(STACK_TOPICS, 2)
    # yaml-cpp's style: sequences indented under their key, "" for empty strings
    text = (tmp_path / "b" / "metadata.yaml").read_text()
    assert "\n  topics_with_message_count:\n    - topic_metadata:\n" in text
    assert '\n  compression_format: ""\n' in text and "\n  custom_data: ~\n" in text


def _chunk_message_counts(path: Path) -> list[tuple[int, int]]:
    """(end offset of chunk + its message indexes, messages in it), from the mcap library."""
    out = []
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            from mcap.data_stream import ReadDataStream

            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


def test_truncated_bag_is_readable_up_to_its_last_complete_chunk(tmp_path):
    """Cut the file anywhere: every message of every chunk that ends before the cut is read."""
    src = tmp_path / "full"
    topics = ["/joint_states", "/drdmp/status", "/camera/depth/image_raw"]
    written = []
    with BagWriter(src, chunk_size=3000) as w:
        for i in range(40):
            for topic in topics:
                msg = stack_message(topic, i, width=16, height=8)
                w.write(topic, msg, T0 + len(written))
                written.append((topic, msg))
    (full_file,) = src.glob("*.mcap")
    chunks = _chunk_message_counts(full_file)
    assert len(chunks) > 5 and sum(n for _, n in chunks) == len(written)
    data = full_file.read_bytes()
    cuts = [
        8 + 20,
        chunks[0][0] - 1,
        chunks[0][0],
        chunks[2][0] + 5,
        (chunks[3][0] + chunks[4][0]) // 2,
        chunks[-1][0],
        len(data) - 10,
    ]
    for cut in cuts:
        bag = tmp_path / f"cut_{cut}"
        bag.mkdir()
        (bag / full_file.name).write_bytes(data[:cut])
        expected = sum(n for end, n in chunks if end <= cut)
        reader = BagReader(bag)
        assert not reader.complete and reader.metadata is None
        got = [(topic, msg) for topic, _, _, msg in reader.messages()]
        assert got == written[:expected], cut
        info = bag_info(bag)
        assert (info["complete"], info["message_count"]) == (False, expected)
        assert any("reindex" in p for p in info["problems"])
        assert "WARNING" in format_bag_info(info)
        # repair: a finished file and metadata.yaml that other tools read
        report = reindex_bag(bag)
        assert report["message_count"] == expected
        assert report["files"][0]["rewritten"]
        fixed = BagReader(bag)
        assert fixed.complete and fixed.message_count == expected
        assert [(t, m) for t, _, _, m in fixed.messages()] == written[:expected]
        if expected:
            with RosbagsReader(bag) as r:
                store = independent_typestore(r)
                assert (
                    sum(
                        1
                        for c, _, raw in r.messages()
                        if store.deserialize_cdr(raw, c.msgtype) is not None
                    )
                    == expected
                )
        assert bag_info(bag)["problems"] == []


def test_writer_flushes_chunks_by_age_without_close(tmp_path):
    """A message written and then left alone reaches the file within max_chunk_interval."""
    bag = tmp_path / "open"
    w = BagWriter(bag, max_chunk_interval=0.2)
    try:
        w.write("/drdmp/status", String(data="persisted"), T0)
        deadline = time.monotonic() + 10.0  # waits on the file, not a fixed time
        seen = []
        while time.monotonic() < deadline:
            seen = [m for _, _, _, m in BagReader(bag).messages()]
            if seen:
                break
            time.sleep(0.02)
        assert seen == [String(data="persisted")]
        assert not BagReader(bag).complete
    finally:
        w.close()
    assert BagReader(bag).complete


def test_reads_bags_written_by_rosbags_in_rosbag2_formats_8_and_9(tmp_path):
    """A bag another rosbag2 implementation wrote (v9 as Jazzy, v8 as Iron) reads back equal."""
    store = get_typestore(Stores.ROS2_JAZZY)
    Js = store.types["sensor_msgs/msg/JointState"]
    Hd = store.types["std_msgs/msg/Header"]
    Tm = store.types["builtin_interfaces/msg/Time"]
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    qos = Qos(
        QosHistory.KEEP_LAST,
        5,
        QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL,
        QosTime(0, 0),
        QosTime(0, 0),
        QosLiveliness.AUTOMATIC,
        QosTime(0, 0),
        False,
    )
    for version in (8, 9):
        path = tmp_path / f"v{version}"
        with RosbagsWriter(path, version=version, storage_plugin=StoragePlugin.MCAP) as w:
            conn = w.add_connection(
                "/joint_states", Js.__msgtype__, typestore=store, offered_qos_profiles=[qos]
            )
            for i in range(5):
                m = Js(
                    header=Hd(stamp=Tm(sec=i, nanosec=0), frame_id="f"),
                    name=["a", "b"],
                    position=np.array([i, -i], float),
                    velocity=np.array([], float),
                    effort=np.array([1.0, 2.0]),
                )
                w.write(conn, T0 + i, store.serialize_cdr(m, Js.__msgtype__))
        reader = BagReader(path)
        assert reader.complete and reader.metadata["version"] == version
        (info,) = reader.topics().values()
        assert (info.name, info.type, info.message_count) == (
            "/joint_states",
            "sensor_msgs/msg/JointState",
            5,
        )
        (offer,) = info.offered_qos_profiles
        assert (offer["history"], offer["depth"], offer["reliability"], offer["durability"]) == (
            "keep_last",
            5,
            "best_effort",
            "transient_local",
        )
        msgs = list(reader.messages())
        assert [m.t_ns for m in msgs] == [T0 + i for i in range(5)]
        assert [list(m.msg.position) for m in msgs] == [[i, -i] for i in range(5)]
        assert all(m.msg.name == ["a", "b"] and list(m.msg.effort) == [1.0, 2.0] for m in msgs)
        assert bag_info(path)["problems"] == []


def test_split_bag_is_read_in_receive_time_order(tmp_path):
    """Two storage files listed in metadata.yaml (rosbag2 splitting): merged by time."""
    bag = tmp_path / "split"
    bag.mkdir()
    for part, times in ((0, [0, 2, 4]), (1, [1, 3, 5])):
        tmp = tmp_path / f"part{part}"
        with BagWriter(tmp, file_name=f"split_{part}.mcap") as w:
            for t in times:
                w.write("/drdmp/status", String(data=str(t)), T0 + t)
        shutil.move(tmp / f"split_{part}.mcap", bag / f"split_{part}.mcap")
    meta = yaml.safe_load((tmp_path / "part0" / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = ["split_0.mcap", "split_1.mcap"]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    reader = BagReader(bag)
    assert [m.msg.data for m in reader.messages()] == [str(t) for t in range(6)]
    assert reader.topics()["/drdmp/status"].message_count == 6


def test_bag_info_and_cli_output(tmp_path, capsys):
    written = write_stack_bag(tmp_path / "b", 3, custom_data={"rollout": "12"})
    n = sum(len(v) for v in written.values())
    times = sorted(t for v in written.values() for t, _ in v)
    info = bag_info(tmp_path / "b")
    assert info["complete"] and info["problems"] == []
    assert info["message_count"] == n
    assert (info["start_ns"], info["end_ns"]) == (times[0], times[-1])
    assert info["duration_ns"] == times[-1] - times[0]
    assert info["size_bytes"] == sum(p.stat().st_size for p in (tmp_path / "b").glob("*.mcap"))
    assert {t["name"]: (t["type"], t["message_count"]) for t in info["topics"]} == {
        name: (STACK_TOPICS[name], 3) for name in STACK_TOPICS
    }
    assert info["custom_data"] == {"rollout": "12"}

    from drdmp_ros._bag_cli import register_bag

    parser = argparse.ArgumentParser(prog="drdmp")
    register_bag(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bag", "info", str(tmp_path / "b")])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert f"Messages:          {n}\n" in out
    assert f"Duration:          {(times[-1] - times[0]) / 1e9:.9f}s" in out
    for name, type_name in STACK_TOPICS.items():
        assert f"Topic: {name}" in out and type_name in out
    assert out.count("| Count: 3 |") == len(STACK_TOPICS)
    args = parser.parse_args(["bag", "info", "--json", str(tmp_path / "b")])
    args.func(args)
    assert json.loads(capsys.readouterr().out)["message_count"] == n
    with pytest.raises(SystemExit):
        parser.parse_args(["bag", "play", str(tmp_path / "b"), "--rate", "0"])
    with pytest.raises(SystemExit):
        parser.parse_args(["bag", "play", str(tmp_path / "b"), "--remap", "nocolon"])


def test_cli_errors_are_one_line(tmp_path):
    import subprocess

    out = subprocess.run(
        [sys.executable, "-m", "drdmp_ros._bag_cli", "info", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "does not exist" in out.stderr


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="already exists"):
        (tmp_path / "full").mkdir()
        (tmp_path / "full" / "x").write_text("x")
        BagWriter(tmp_path / "full")
    with BagWriter(tmp_path / "w") as w:
        with pytest.raises(ValueError, match="fully qualified"):
            w.add_topic("joint_states", "sensor_msgs/msg/JointState")
        with pytest.raises(ValueError, match="add_topic"):
            w.write("/raw", b"\x00\x01\x00\x00")
        w.write("/s", String(data="a"), T0)
        with pytest.raises(ValueError, match="std_msgs/msg/String"):
            w.write("/s", Time(sec=1), T0)
        with pytest.raises(ValueError, match="added with type"):
            w.add_topic("/s", "builtin_interfaces/msg/Time")
        with pytest.raises(ValueError, match="t_ns"):
            w.write("/s", String(data="a"), -1)
        with pytest.raises(ValueError, match="msg"):
            w.write("/s", "not a message", T0)
    with pytest.raises(ValueError, match="closed"):
        w.write("/s", String(data="late"), T0)
    with pytest.raises(ValueError, match="compression"):
        BagWriter(tmp_path / "c", compression="gzip")


def test_qos_profiles_round_trip_through_rosbags(tmp_path):
    """Offered profiles given as rclpy QoSProfile are stored so that rosbags reads them back."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    profiles = [
        QoSProfile(
            depth=3,
            reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        ),
        QoSProfile(depth=7),
    ]
    with BagWriter(tmp_path / "q") as w:
        w.add_topic("/a", "std_msgs/msg/String", profiles)
        w.write("/a", String(data="x"), T0)
    with RosbagsReader(tmp_path / "q") as r:
        (conn,) = r.connections
        got = [
            (q.depth, q.reliability.name, q.durability.name, q.history.name)
            for q in conn.ext.offered_qos_profiles
        ]
    assert got == [
        (3, "BEST_EFFORT", "TRANSIENT_LOCAL", "KEEP_LAST"),
        (7, "RELIABLE", "VOLATILE", "KEEP_LAST"),
    ]


@functools.cache
def _jazzy_store():
    return get_typestore(Stores.ROS2_JAZZY)


_names = st.text(st.characters(codec="utf-8", exclude_categories=["Cs", "Cc"]), max_size=6)
_floats = st.floats(allow_nan=False, width=64)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    names=st.lists(_names, max_size=4),
    pos=st.lists(_floats, max_size=4),
    vel=st.lists(_floats, max_size=3),
    eff=st.lists(_floats, max_size=2),
    frame=_names,
    label=_names,
    level=st.integers(0, 255),
    npts=st.integers(0, 3),
)
def test_exact_cdr_size_matches_an_independent_serializer(
    names, pos, vel, eff, frame, label, level, npts
):
    """serialize_exact == rosbags' own serialization length, and nothing is cut off."""
    store = _jazzy_store()
    msgs = [
        JointState(
            header=Header(frame_id=frame), name=names, position=pos, velocity=vel, effort=eff
        ),
        Float64MultiArray(
            layout=MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=1)] * npts), data=pos
        ),
        DiagnosticArray(
            status=[
                DiagnosticStatus(
                    level=bytes([level]), name=label, values=[KeyValue(key=n) for n in names]
                )
            ]
        ),
        JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(positions=vel)] * npts),
        Image(encoding=label, data=bytes(range(len(names) * 3)), step=level),
    ]
    for msg in msgs:
        exact = serialize_exact(msg)
        type_name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
        obj = store.deserialize_cdr(exact, type_name)  # raises if bytes are missing or left
        assert len(store.serialize_cdr(obj, type_name)) == len(exact)
        assert len(serialize_message(msg)) >= len(exact)


def test_reader_on_a_missing_or_non_bag_path(tmp_path):
    with pytest.raises(FileNotFoundError):
        BagReader(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="not a bag"):
        BagReader(tmp_path / "empty")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 42\n")
    with pytest.raises(ValueError, match="version 42"):
        BagReader(tmp_path / "bad")


def test_playback_offsets_scale_with_rate():
    from drdmp_ros.nodes.replayer import parse_remaps, playback_offsets

    times = [T0 + 0, T0 + 500_000_000, T0 + 2_000_000_000]
    assert playback_offsets(times, T0, 1.0) == [0.0, 0.5, 2.0]
    assert playback_offsets(times, T0, 4.0) == [0.0, 0.125, 0.5]
    with pytest.raises(ValueError, match="rate"):
        playback_offsets(times, T0, 0.0)
    assert parse_remaps(["/a:=/b", "/c:=/d/e"]) == {"/a": "/b", "/c": "/d/e"}
    with pytest.raises(ValueError, match="FROM:=TO"):
        parse_remaps(["/a=/b"])


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_chunks_and_time_window(tmp_path, compression):
    bag = tmp_path / compression
    with BagWriter(bag, compression=compression, chunk_size=2048) as w:
        for i in range(60):
            w.write("/drdmp/status", stack_message("/drdmp/status", i), T0 + i)
    with RosbagsReader(bag) as r:
        assert [c.msgcount for c in r.connections] == [60]
    got = [m.msg for m in BagReader(bag).messages(start_ns=T0 + 10, end_ns=T0 + 19)]
    assert got == [stack_message("/drdmp/status", i) for i in range(10, 20)]


JAZZY_QOS = """- history: unknown
  depth: 0
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def test_reads_a_bag_laid_out_like_ros2_bag_record(tmp_path):
    """The layout ``ros2 bag record -s mcap`` (Jazzy) produces, written here by hand with the
    mcap library: zstd chunks without CRC (preset zstd_fast), channel metadata as yaml-cpp
    dumps it, and a metadata.yaml as rosbag2 writes it (publishers seen with history unknown)."""
    from mcap.writer import CompressionType, Writer

    bag = tmp_path / "rosbag2_2026_10_07-10_34_02"
    bag.mkdir()
    name = f"{bag.name}_0.mcap"
    text = (share("std_msgs") / "msg" / "String.msg").read_text()
    with open(bag / name, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, enable_crcs=False)
        w.start(profile="ros2", library="libmcap 1.4.0")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", text.encode())
        cid = w.register_channel(
            "/number_count",
            "cdr",
            sid,
            {"offered_qos_profiles": JAZZY_QOS, "topic_type_hash": "RIHS01_df66"},
        )
        for i in range(29):
            w.add_message(
                cid,
                T0 + i * 10**9,
                serialize_exact(String(data=f"n{i}")),
                T0 + i * 10**9 - 1000,
                sequence=0,
            )
        w.finish()
    qos_block = textwrap.indent(JAZZY_QOS, " " * 10)
    (bag / "metadata.yaml").write_text(f"""rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 28000000000
  starting_time:
    nanoseconds_since_epoch: {T0}
  message_count: 29
  topics_with_message_count:
    - topic_metadata:
        name: /number_count
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
{qos_block}
        type_description_hash: RIHS01_df66
      message_count: 29
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - {name}
  files:
    - path: {name}
      starting_time:
        nanoseconds_since_epoch: {T0}
      duration:
        nanoseconds: 28000000000
      message_count: 29
  custom_data: ~
  ros_distro: jazzy
""")
    assert yaml.safe_load((bag / "metadata.yaml").read_text())  # the fixture itself is valid
    reader = BagReader(bag)
    assert reader.complete
    (info,) = reader.topics().values()
    assert (info.name, info.type, info.message_count) == (
        "/number_count",
        "std_msgs/msg/String",
        29,
    )
    (offer,) = info.offered_qos_profiles
    assert (offer["history"], offer["depth"], offer["reliability"]) == ("unknown", 0, "reliable")
    assert [m.msg.data for m in reader.messages()] == [f"n{i}" for i in range(29)]
    summary = bag_info(bag)
    assert summary["problems"] == [] and summary["duration_ns"] == 28 * 10**9
    from drdmp_ros.bag._qos import publisher_qos_for_replay

    replay = publisher_qos_for_replay(info.offered_qos_profiles, depth=10)
    assert (replay["history"], replay["depth"], replay["reliability"]) == (
        "keep_last",
        10,
        "reliable",
    )
