"""Recording camera images to MCAP: the recorder node over DDS against in-process BagWriter.

A publisher process publishes a colour image (640 x 480 rgb8, 0.92 MB) and a depth image
(640 x 480 32FC1, 1.23 MB) at 30 Hz for ``--seconds`` (default 60) seconds, reliable, keep last
30; a recorder node in another process records both topics (``python -m
drdmp_ros.nodes.recorder``, raw subscriptions, default settings). The script then checks that
every published frame is in the bag exactly once (frame numbers are in the header stamps) and
reports the recorded data rate, the recorder's CPU time, and messages published vs recorded.

Baseline in the same run: in-process :class:`drdmp_ros.bag.BagWriter` writing the same frames
as fast as it can (from messages, i.e. with serialization, and from serialized bytes), which is
the upper bound of what the recorder could sustain on this disk. The ratios printed are the
baseline's throughput over the stream's data rate (head-room) and recorded over published.

Run: ``.venv/bin/python benchmarks/bench_bag_images.py [--seconds 60] [--keep DIR]``.
The bag (about 2.15 MB per frame pair, 3.9 GB for 60 s) is deleted unless ``--keep`` is given.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drdmp_ros._env import ensure_ros_environment, ros_environment

ensure_ros_environment()

import numpy as np  # noqa: E402

COLOR, DEPTH = "/camera/color/image_raw", "/camera/depth/image_raw"


def make_images(width: int, height: int):
    """Two sensor_msgs/Image: rgb8 colour, shape (H, W, 3) uint8; 32FC1 depth, (H, W) float32."""
    from sensor_msgs.msg import Image

    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 2.5, (height, width)).astype(np.float32)
    c = Image(height=height, width=width, encoding="rgb8", step=width * 3, data=color.tobytes())
    d = Image(height=height, width=width, encoding="32FC1", step=width * 4, data=depth.tobytes())
    c.header.frame_id = "camera_color_optical_frame"
    d.header.frame_id = "camera_depth_optical_frame"
    return c, d


# -- publisher process -------------------------------------------------------------------------
def run_publisher(seconds: float, rate: float, width: int, height: int) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Image

    rclpy.init()
    node = Node("bench_camera")
    qos = QoSProfile(depth=30)
    pubs = [node.create_publisher(Image, COLOR, qos), node.create_publisher(Image, DEPTH, qos)]
    images = make_images(width, height)
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() < 1 for p in pubs):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no recorder subscribed within 60 s"}), flush=True)
            return 1
        rclpy.spin_once(node, timeout_sec=0.05)
    n = round(seconds * rate)
    print(json.dumps({"start": True}), flush=True)
    late = 0
    t0 = time.monotonic()
    for k in range(n):
        due = t0 + k / rate
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        elif now - due > 0.5 / rate:
            late += 1
        for img, pub in zip(images, pubs, strict=True):
            img.header.stamp.sec, img.header.stamp.nanosec = k, 0  # the frame number
            pub.publish(img)
    elapsed = time.monotonic() - t0
    acked = all(p.wait_for_all_acked(Duration(seconds=30)) for p in pubs)
    print(
        json.dumps(
            {
                "published": {COLOR: n, DEPTH: n},
                "elapsed_s": elapsed,
                "late_frames": late,
                "acked": acked,
            }
        ),
        flush=True,
    )
    node.destroy_node()
    rclpy.shutdown()
    return 0


# -- in-process baseline -----------------------------------------------------------------------
def bench_writer(
    tmp: Path, frames: int, width: int, height: int, serialized: bool, fsync: bool = False
) -> dict:
    from drdmp_ros.bag import BagWriter
    from drdmp_ros.bag._cdr import serialize_exact

    color, depth = make_images(width, height)
    data = {COLOR: serialize_exact(color), DEPTH: serialize_exact(depth)}
    path = tmp / ("writer_bytes" if serialized else "writer_msgs")
    t_start = time.perf_counter()
    with BagWriter(path, fsync=fsync) as bag:
        bag.add_topic(COLOR, "sensor_msgs/msg/Image")
        bag.add_topic(DEPTH, "sensor_msgs/msg/Image")
        for k in range(frames):
            t_ns = 1_700_000_000_000_000_000 + k * 33_333_333
            for topic, img in ((COLOR, color), (DEPTH, depth)):
                if serialized:
                    bag.write(topic, data[topic], t_ns)
                else:
                    img.header.stamp.sec = k
                    bag.write(topic, img, t_ns)
    wall = time.perf_counter() - t_start
    size = sum(f.stat().st_size for f in path.glob("*.mcap"))
    shutil.rmtree(path)
    return {
        "frames": frames,
        "wall_s": wall,
        "mb": size / 1e6,
        "mb_per_s": size / 1e6 / wall,
        "messages_per_s": 2 * frames / wall,
    }


# -- recorder over DDS -------------------------------------------------------------------------
def _wait4(proc: subprocess.Popen, timeout: float):
    """Wait for proc and return its resource usage (CPU time of the recorder)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return usage
        time.sleep(0.05)
    proc.kill()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return usage


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds used so far by a running process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_recorder(bag: Path, seconds: float, rate: float, width: int, height: int) -> dict:
    from drdmp_ros.bag import BagReader

    env = ros_environment()
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "drdmp_ros.nodes.recorder",
            "--topics",
            COLOR,
            DEPTH,
            "--output",
            str(bag),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    publisher = subprocess.Popen(
        [
            sys.executable,
            __file__,
            "--role",
            "publisher",
            "--seconds",
            str(seconds),
            "--rate",
            str(rate),
            "--width",
            str(width),
            "--height",
            str(height),
        ],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    cpu_at_start = None
    pub = {}
    for line in publisher.stdout:  # {"start": true} when subscribed, then the result
        pub = json.loads(line)
        if pub.get("start"):
            cpu_at_start = _cpu_seconds(recorder.pid)
    publisher.wait(timeout=seconds + 180)
    if "error" in pub or "published" not in pub:
        recorder.kill()
        raise RuntimeError(pub.get("error", "publisher failed"))
    cpu_at_end = _cpu_seconds(recorder.pid)
    expected = sum(pub["published"].values())
    # wait until the recorder has written everything it received (or 30 s), then stop it
    deadline = time.monotonic() + 30
    seen = 0
    while time.monotonic() < deadline:
        seen = BagReader(bag).message_count
        if seen >= expected:
            break
        time.sleep(0.2)
    recorder.send_signal(signal.SIGINT)
    usage = _wait4(recorder, 120)
    log = recorder.stdout.read()
    reader = BagReader(bag)
    frames = {COLOR: [], DEPTH: []}
    size = 0
    for topic, _, _, data in reader.messages(raw=True):
        frames[topic].append(int.from_bytes(data[4:8], "little"))  # header.stamp.sec
        size += len(data)
    recorded = {t: len(v) for t, v in frames.items()}
    complete = {t: sorted(v) == list(range(pub["published"][t])) for t, v in frames.items()}
    span = (reader.end_ns - reader.start_ns) / 1e9
    file_mb = sum(f.stat().st_size for f in reader.files) / 1e6
    return {
        "published": pub["published"],
        "recorded": recorded,
        "every_frame_once": complete,
        "publisher_elapsed_s": pub["elapsed_s"],
        "publisher_late_frames": pub["late_frames"],
        "publisher_acked": pub["acked"],
        "recording_span_s": span,
        "payload_mb": size / 1e6,
        "file_mb": file_mb,
        "mb_per_s": file_mb / span if span > 0 else float("nan"),
        "recorder_cpu_s": usage.ru_utime + usage.ru_stime,
        "recorder_cpu_while_publishing_s": cpu_at_end - cpu_at_start,
        "recorder_cpu_fraction": (cpu_at_end - cpu_at_start) / pub["elapsed_s"],
        "recorder_max_rss_mb": usage.ru_maxrss / 1024,
        "recorder_exit": recorder.returncode,
        "recorder_log": log.strip().splitlines()[-3:],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0, help="recording length (60)")
    p.add_argument("--rate", type=float, default=30.0, help="frames per second (30)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument(
        "--baseline-frames",
        type=int,
        default=300,
        help="frame pairs written by the in-process baseline (300)",
    )
    p.add_argument("--keep", metavar="DIR", help="keep the recorded bag in DIR")
    p.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    p.add_argument(
        "--role", choices=["bench", "publisher"], default="bench", help=argparse.SUPPRESS
    )
    args = p.parse_args(argv)
    if args.role == "publisher":
        return run_publisher(args.seconds, args.rate, args.width, args.height)

    tmp = Path(tempfile.mkdtemp(prefix="bench_bag_"))
    try:
        bag = Path(args.keep) if args.keep else tmp / "images"
        frame_mb = args.width * args.height * (3 + 4) / 1e6
        print(
            f"stream: {args.width}x{args.height} rgb8 + 32FC1 at {args.rate:g} Hz = "
            f"{frame_mb * args.rate:.1f} MB/s for {args.seconds:g} s",
            flush=True,
        )
        rec = bench_recorder(bag, args.seconds, args.rate, args.width, args.height)
        base_msgs = bench_writer(tmp, args.baseline_frames, args.width, args.height, False)
        base_bytes = bench_writer(tmp, args.baseline_frames, args.width, args.height, True)
        base_sync = bench_writer(tmp, args.baseline_frames, args.width, args.height, True, True)
        stream_mb_s = frame_mb * args.rate
        print(
            f"recorder node (separate process, over DDS): recorded {rec['recorded']} of "
            f"published {rec['published']}; every frame exactly once: "
            f"{all(rec['every_frame_once'].values())}"
        )
        print(
            f"  {rec['file_mb']:.0f} MB in {rec['recording_span_s']:.2f} s = "
            f"{rec['mb_per_s']:.1f} MB/s written; recorder CPU while publishing "
            f"{rec['recorder_cpu_while_publishing_s']:.1f} s "
            f"({100 * rec['recorder_cpu_fraction']:.0f} % of one core; "
            f"{rec['recorder_cpu_s']:.1f} s with start-up), max RSS "
            f"{rec['recorder_max_rss_mb']:.0f} MB; publisher late frames "
            f"{rec['publisher_late_frames']}"
        )
        for name, b in (
            ("messages (serialize + write)", base_msgs),
            ("serialized bytes (write only)", base_bytes),
            ("serialized bytes, fsync after every chunk", base_sync),
        ):
            print(
                f"BagWriter in-process, {name}: {b['frames']} frame pairs, "
                f"{b['mb']:.0f} MB in {b['wall_s']:.2f} s = {b['mb_per_s']:.0f} MB/s "
                f"({b['messages_per_s']:.0f} msg/s)"
            )
        print("ratios:")
        rows = [
            (
                "recorded / published messages",
                sum(rec["recorded"].values()) / sum(rec["published"].values()),
            ),
            ("recorder MB/s / stream data rate", rec["mb_per_s"] / stream_mb_s),
            ("BagWriter msgs MB/s / stream data rate", base_msgs["mb_per_s"] / stream_mb_s),
            ("BagWriter bytes MB/s / stream data rate", base_bytes["mb_per_s"] / stream_mb_s),
            ("BagWriter fsync MB/s / stream data rate", base_sync["mb_per_s"] / stream_mb_s),
        ]
        for label, value in rows:
            print(f"  {label:<42} {value:.3f}")
        if args.json:
            Path(args.json).write_text(
                json.dumps(
                    {
                        "args": vars(args),
                        "recorder": rec,
                        "writer_msgs": base_msgs,
                        "writer_bytes": base_bytes,
                        "stream_mb_per_s": stream_mb_s,
                    },
                    indent=2,
                )
            )
        ok = rec["recorder_exit"] == 0 and all(rec["every_frame_once"].values())
        return 0 if ok else 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
