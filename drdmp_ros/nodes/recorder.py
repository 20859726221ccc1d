"""Recorder node: write chosen topics to a rosbag2-compatible MCAP bag directory.

::

    recorder --topics /joint_states /camera/color/image_raw --output BAG_DIR [--duration 60]
    recorder --ros-args -p topics:="[/joint_states]" -p output:=BAG_DIR -p duration:=60.0
    drdmp bag record --topics TOPIC [TOPIC ...] --output DIR [--duration SECONDS]

The node subscribes to each topic with a *raw* (generic) subscription as soon as the topic has a
publisher on the graph, with the type the graph reports, so it records any installed message type
without deserializing it (images cost a copy, nothing more). Like rosbag2 it requests a QoS that
matches every publisher (reliable only if all are, transient-local only if all are) and stores
the publishers' offered profiles and the type hash with the topic. Receive times (node clock)
are the MCAP log times; the publishers' source timestamps are the publish times.

It stops cleanly on SIGINT or SIGTERM and after ``duration`` seconds (0: never): it takes the
messages already received, closes the MCAP file (summary, indexes) and writes metadata.yaml.
Chunks are closed at ``chunk_size`` bytes or ``max_chunk_interval`` seconds, so a recorder
killed with SIGKILL leaves a bag readable up to about ``max_chunk_interval`` seconds before the
kill; ``drdmp bag reindex DIR`` then finishes it (see docs/bags.md).

Integrity (issue 14):

- **Acknowledgements.** Each message on one of ``ack_topics`` (any type) is written, its
  chunk closed and handed to the operating system (fsync'ed with ``fsync``), then
  acknowledged on ``~/written`` (std_msgs/String, JSON ``{"topic", "sha256", "file",
  "messages"}``; ``sha256``: :func:`drdmp_ros.bag.message_sha256` of the message as
  received, a digest of its fields that the publisher computes of what it published, not of
  the CDR bytes, whose padding is not deterministic: see :mod:`drdmp_ros.bag._digest`).
  Everything received before it is in the same or an earlier chunk, so it is durable too.
  The learner waits for the acknowledgement of a rollout's request and outcome before the
  rollout counts (``wait_for_recorder``): it cannot outrun a stalled or dead recorder.
- **Append.** With ``append``, an existing bag gets a new file (``<name>_<n>.mcap``) instead of
  a refusal; unfinished files of a killed predecessor are finished first (as ``drdmp bag
  reindex`` does), a file another recorder still writes is refused.
- **The clock.** With ``use_sim_time``, messages that arrive before the first /clock are held
  and written, stamped with the first clock time, once it is known (the system time if it
  never comes): no log time 0 (``Start: Jan 01 1970``).
- **A full disk** (any failed write): one line naming the file and the error, the file cut
  back to its last complete chunk (readable, nothing half-written), exit code 1.

Parameters (``--ros-args -p name:=value``; the plain options above override them):

``topics`` (string array), ``output`` (string), ``duration`` (double, 0), ``chunk_size`` (int,
786432), ``max_chunk_interval`` (double, 0.5), ``qos_depth`` (int, 100: history depth of the
subscriptions; rosbag2 uses 10, more absorbs disk stalls without dropping images), ``fsync``
(bool, false), ``compression`` (string, "" | "zstd" | "lz4"), ``ack_topics`` (string array,
none), ``append`` (bool, false).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from drdmp_ros.bag import message_class, message_sha256
from drdmp_ros.bag._options import RECORD_OPTIONS, add_record_options, node_main
from drdmp_ros.bag._qos import (
    qos_to_dict,
    subscription_qos_for_offers,
    to_rclpy_qos,
)
from drdmp_ros.bag._writer import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_MAX_CHUNK_INTERVAL,
    BagWriter,
)
from drdmp_ros.nodes._params import param_reader
from drdmp_ros.nodes._run import ros_process

NODE_NAME = "drdmp_recorder"
# messages held while the simulated clock is unknown (beyond: later ones are dropped, counted)
MAX_EARLY = 10000


def _topic_hash(infos) -> str:
    hashes = {str(i.topic_type_hash) for i in infos}
    hashes.discard("INVALID")
    return hashes.pop() if len(hashes) == 1 else ""


class Recorder(Node):
    """Raw subscriptions to the chosen topics, written to a :class:`BagWriter`."""

    def __init__(self, overrides: dict | None = None) -> None:
        super().__init__(NODE_NAME)
        param = param_reader(self, overrides)

        topics = param("topics", Parameter.Type.STRING_ARRAY, "topics to record")
        self.output = param("output", "", "bag directory to create")
        self.duration = float(param("duration", 0.0, "seconds to record (0: until stopped)"))
        chunk_size = int(param("chunk_size", DEFAULT_CHUNK_SIZE, "MCAP chunk size in bytes"))
        interval = float(
            param(
                "max_chunk_interval", DEFAULT_MAX_CHUNK_INTERVAL, "max seconds a chunk stays open"
            )
        )
        self.qos_depth = int(param("qos_depth", 100, "history depth of the subscriptions"))
        fsync = bool(param("fsync", False, "fsync after every chunk"))
        compression = str(param("compression", "", "chunk compression: '', 'zstd' or 'lz4'"))
        ack_topics = param("ack_topics", Parameter.Type.STRING_ARRAY,
                           "topics whose messages are acknowledged on ~/written once written")
        append = bool(param("append", False, "add a new file to an existing bag"))
        topics = [t for t in (topics or []) if t]
        if not topics:
            raise ValueError("topics: expected at least one topic to record, got none")
        if not self.output:
            raise ValueError("output: expected a bag directory to create, got ''")
        if not self.duration >= 0:
            raise ValueError(f"duration: expected seconds >= 0, got {self.duration}")
        if self.qos_depth < 1:
            raise ValueError(f"qos_depth: expected an integer >= 1, got {self.qos_depth}")
        self.wanted = list(dict.fromkeys(self._resolve(t) for t in topics))
        self.ack_topics = {self._resolve(t) for t in (ack_topics or []) if t}
        if self.ack_topics - set(self.wanted):
            raise ValueError(f"ack_topics: {sorted(self.ack_topics - set(self.wanted))} are not "
                             f"among the recorded topics")
        self.repaired = self._repair_previous() if append else []
        self.writer = BagWriter(
            self.output,
            chunk_size=chunk_size,
            max_chunk_interval=interval,
            compression=compression or None,
            fsync=fsync,
            append=append,
        )
        self.counts = dict.fromkeys(self.wanted, 0)
        self.total = 0
        self.failed: dict[str, str] = {}
        self.error: str | None = None
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.early: list[tuple[str, bytes, int]] = []  # before the first /clock
        self.early_dropped = 0
        self.to_ack: list[tuple[str, str]] = []  # (topic, sha256) written, not yet durable
        self.acked = 0
        self.pub_ack = self.create_publisher(
            String, "~/written", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self._subs = {}
        self._classes = {}  # topic -> message class (the acknowledged topics' digests)
        # steady time: with use_sim_time a ROS-time timer would not fire before the first /clock
        self._timer = self.create_timer(0.1, self._discover,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._discover()

    def _repair_previous(self) -> list[dict]:
        """Appending to a bag: finish the files a killed recorder left unfinished."""
        from pathlib import Path

        from drdmp_ros.bag._recover import repair_unfinished

        if not Path(self.output).is_dir():
            return []
        return repair_unfinished(self.output)

    def _resolve(self, topic: str) -> str:
        try:
            return self.resolve_topic_name(topic)
        except RuntimeError as exc:  # rclpy's RCLError for an invalid name
            raise ValueError(f"topics: {topic!r} is not a valid topic name ({exc})") from None

    @property
    def pending(self) -> list[str]:
        """Topics not subscribed yet (no publisher seen)."""
        return [t for t in self.wanted if t not in self._subs and t not in self.failed]

    def _discover(self) -> None:
        todo = self.pending
        if not todo:
            return
        types = dict(self.get_topic_names_and_types())
        for name in todo:
            if name not in types:
                continue
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue  # only subscribers so far: wait for a publisher to learn its QoS
            type_names = types[name]
            type_name = type_names[0]
            if len(type_names) > 1:
                self.get_logger().warning(
                    f"topic {name} has several types {type_names}; recording {type_name}"
                )
            infos = [i for i in infos if i.topic_type == type_name]
            cls = message_class(type_name)
            if cls is None:
                self.failed[name] = f"type {type_name} is not installed"
                self.get_logger().error(f"cannot record {name}: type {type_name} not installed")
                continue
            self._classes[name] = cls
            offers = [qos_to_dict(i.qos_profile) for i in infos]
            self.writer.add_topic(name, type_name, offers, type_hash=_topic_hash(infos) or None)
            qos = to_rclpy_qos(subscription_qos_for_offers(offers, self.qos_depth))
            self._subs[name] = self.create_subscription(
                cls, name, self._callback(name), qos, raw=True
            )
            print(f"recording {name} [{type_name}]", flush=True)

    def _callback(self, name: str):
        def on_message(data: bytes, info: dict) -> None:
            self.record(name, data, info.get("source_timestamp") or 0)

        return on_message

    def _clock_ns(self) -> int | None:
        """ROS time now, or None while a node on simulated time has not had a /clock."""
        t_ns = self.get_clock().now().nanoseconds
        return None if self.sim_time and t_ns == 0 else t_ns

    def record(self, name: str, data: bytes, source_ns: int) -> None:
        """Write one received message (held while the clock is unknown)."""
        if self.error is not None:
            return
        t_ns = self._clock_ns()
        if t_ns is None:
            if not self.early and not self.early_dropped:
                print(f"recorder: holding {name} and the rest until the first /clock "
                      f"(use_sim_time): their log times will be the clock's", flush=True)
            if len(self.early) >= MAX_EARLY:
                self.early_dropped += 1
                return
            self.early.append((name, bytes(data), source_ns))
            return
        if self.early:
            self.write_early(t_ns)
        self._write(name, data, t_ns, source_ns or t_ns)

    def write_early(self, t_ns: int) -> None:
        """Write the messages held before the clock was known, stamped ``t_ns``."""
        early, self.early = self.early, []
        for name, data, source_ns in early:
            self._write(name, data, t_ns, source_ns or t_ns)

    def _write(self, name: str, data: bytes, t_ns: int, pub_ns: int) -> None:
        if self.error is not None:
            return
        try:
            self.writer.write(name, data, t_ns, publish_time_ns=pub_ns)
        except OSError as exc:  # disk full, ...: stop instead of losing data silently
            self._disk_error(exc)
            return
        self.counts[name] += 1
        self.total += 1
        if name in self.ack_topics:  # a digest of the content, for any type
            from rclpy.serialization import deserialize_message

            try:
                digest = message_sha256(deserialize_message(data, self._classes[name]))
            except Exception as exc:
                # acknowledged to nobody: its publisher cannot have computed its digest)
                self.get_logger().warning(f"{name}: not acknowledged, the sample does not "
                                          f"deserialize ({type(exc).__name__})")
                return
            self.to_ack.append((name, digest))

    def _disk_error(self, exc: OSError) -> None:
        self.error = (f"writing {self.writer.file_path} failed ({exc.strerror or exc}, errno "
                      f"{exc.errno}); the bag keeps the {self.writer.durable_count} messages of "
                      f"this file's complete chunks and stays readable (`drdmp bag reindex "
                      f"{self.output}` finishes it once there is space)")

    def acknowledge(self, executor) -> None:
        """Make the messages waiting for an acknowledgement durable, then acknowledge them.

        Callbacks already ready are run first, so that what arrived with the acknowledged
        message goes into the same chunk.
        """
        if self.writer.error is not None and self.error is None:
            self._disk_error(self.writer.error)  # (the background flush failed)
        if self.early and (t_ns := self._clock_ns()) is not None:
            self.write_early(t_ns)  # the clock came: what was held is written now
        if not self.to_ack or self.error is not None:
            return
        for _ in range(100):
            before = self.total
            executor.spin_once(timeout_sec=0)
            if self.total == before:
                break
        try:
            self.writer.flush()
        except OSError as exc:
            self._disk_error(exc)
            return
        acks, self.to_ack = self.to_ack, []
        for topic, digest in acks:
            self.pub_ack.publish(String(data=json.dumps(
                {"topic": topic, "sha256": digest, "file": self.writer.file_path.name,
                 "messages": self.writer.durable_count})))
            self.acked += 1

    def stop_discovery(self) -> None:
        self._timer.cancel()

    def close(self) -> dict | None:
        """Finish the bag (messages held for the clock first); None if the disk failed."""
        if self.early and self.error is None:
            t_ns = self._clock_ns()
            if t_ns is None:
                t_ns = time.time_ns()
                print(f"recorder: no /clock came; {len(self.early)} messages stamped with the "
                      f"system time", flush=True)
            self.write_early(t_ns)
        if self.early_dropped:
            print(f"recorder: {self.early_dropped} messages before the first /clock were "
                  f"dropped (more than {MAX_EARLY} held)", flush=True)
        if self.error is not None:
            try:
                self.writer.close()
            except OSError:
                pass  # the file stays cut at its last complete chunk
            return None
        try:
            return self.writer.close()
        except OSError as exc:
            self._disk_error(exc)
            return None


def run(overrides: dict | None = None, ros_argv: list[str] | None = None) -> int:
    """Run a recorder until SIGINT/SIGTERM or its duration; return an exit code.

    Parameters
    ----------
    overrides : dict, optional
        Parameter values (``topics``, ``output``, ``duration``, ...) that win over ROS params.
    ros_argv : list of str, optional
        Command line for ``rclpy.init`` (``--ros-args`` ...).
    """
    with ros_process(ros_argv) as stop:
        node = None
        try:
            try:
                node = Recorder(overrides)
            except ValueError as exc:
                print(f"recorder: {exc}", file=sys.stderr)
                return 2
            except OSError as exc:  # e.g. no space for even the file's header
                print(f"recorder: cannot write the bag {overrides and overrides.get('output')}"
                      f" ({exc.strerror or exc}, errno {exc.errno})", file=sys.stderr)
                return 1
            for f in node.repaired:
                print(f"recorder: {node.output}/{f['path']} was left unfinished (its recorder "
                      f"was stopped hard): finished it with its {f['messages']} readable "
                      f"messages", flush=True)
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            t0 = time.monotonic()
            while stop["signal"] is None and node.error is None and rclpy.ok():
                if node.duration > 0 and time.monotonic() - t0 >= node.duration:
                    break
                executor.spin_once(timeout_sec=0.05)
                node.acknowledge(executor)
            # take what has already arrived, then finish the bag
            node.stop_discovery()
            deadline = time.monotonic() + 2.0
            while node.error is None and rclpy.ok() and time.monotonic() < deadline:
                before = node.total
                executor.spin_once(timeout_sec=0.05)
                if node.total == before:
                    break
            meta = node.close()
            why = ("duration" if stop["signal"] is None
                   else signal.Signals(stop["signal"]).name)
            counts = ", ".join(f"{t}: {n}" for t, n in node.counts.items())
            if meta is not None:
                print(
                    f"recorded {meta['message_count']} messages to {node.output} ({counts}); "
                    f"stopped by {why}",
                    flush=True,
                )
            for name in node.pending:
                print(f"never saw a publisher on {name}", flush=True)
            if node.error is not None:
                print(f"recorder: {node.error}", file=sys.stderr, flush=True)
                return 1
            return 0
        finally:
            if node is not None:
                if not node.writer.closed:
                    try:
                        node.writer.close()
                    except OSError:
                        pass
                node.destroy_node()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="recorder",
        description="Record topics to a rosbag2-compatible MCAP bag directory.",
    )
    add_record_options(p, required=False)
    return p


def main(args: list[str] | None = None) -> int:
    return node_main("recorder", build_parser, run, RECORD_OPTIONS, args)


if __name__ == "__main__":
    sys.exit(main())
