"""Replayer node as a separate process over real DDS: remap, rate, loop and /clock.

A bag written in this process is republished by the replayer process, remapped, at twice its
rate and in a loop, to a subscriber in a third process. Nothing sleeps a fixed time: the
subscriber waits for the messages, the replayer for its subscriber (discovery).
"""

from __future__ import annotations

import itertools
import json
import signal
import sys
import textwrap
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_processes import finish, start_module, start_python
from test_bag_messages import T0

from drdmp_ros.bag import BagWriter

pytestmark = pytest.mark.ros

SUBSCRIBER = textwrap.dedent(
    """
    import json, sys, time
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, String

    want_strings, want_arrays = int(sys.argv[1]), int(sys.argv[2])
    rclpy.init()
    node = Node("bag_test_listener")
    got = {"strings": [], "arrays": [], "clock": []}
    node.create_subscription(
        String, "/remapped", lambda m: got["strings"].append((time.monotonic(), m.data)), 50)
    node.create_subscription(
        Float64MultiArray, "/drdmp/rewards", lambda m: got["arrays"].append(list(m.data)), 50)
    node.create_subscription(
        Clock, "/clock", lambda m: got["clock"].append(m.clock.sec * 10**9 + m.clock.nanosec),
        50)
    deadline = time.monotonic() + 60
    while (len(got["strings"]) < want_strings or len(got["arrays"]) < want_arrays) \\
            and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    got["replayer_publishes"] = sorted(
        name for name, _ in node.get_publisher_names_and_types_by_node("drdmp_replayer", "/"))
    print(json.dumps(got), flush=True)
    """
)


def test_replayer_remaps_scales_rate_loops_and_publishes_clock(tmp_path):
    bag = tmp_path / "play"
    gaps = [0.05, 0.4, 0.05, 0.4, 0.05]  # seconds between consecutive /chatter messages
    times = [T0]
    for g in gaps:
        times.append(times[-1] + int(g * 1e9))
    from std_msgs.msg import Float64MultiArray, String

    with BagWriter(bag) as w:
        for k, t in enumerate(times):
            w.write("/chatter", String(data=f"msg {k}"), t)
        w.write("/drdmp/rewards", Float64MultiArray(data=[1.0, -2.5]), times[2] + 1)
    passes = 2
    listener = start_python(SUBSCRIBER, str(passes * len(times)), str(passes))
    replayer = start_module(
        "drdmp_ros.nodes.replayer",
        str(bag),
        "--rate",
        "2.0",
        "--loop",
        "--clock",
        "--remap",
        "/chatter:=/remapped",
        "--wait-for-subscribers",
        "1",
    )
    try:
        out = finish(listener, timeout=120)
    finally:
        rep_log = finish(replayer, signal.SIGINT)
    assert listener.returncode == 0, out
    got = json.loads(out.strip().splitlines()[-1])
    assert replayer.returncode == 0, rep_log
    assert "/chatter -> /remapped" in rep_log

    strings = got["strings"][: passes * len(times)]
    assert [s for _, s in strings] == [f"msg {k}" for k in range(len(times))] * passes
    assert got["arrays"][:passes] == [[1.0, -2.5]] * passes
    assert "/remapped" in got["replayer_publishes"]
    assert "/chatter" not in got["replayer_publishes"]
    # rate 2: the received gaps are half the recorded ones (within a pass), judged on the long
    # gaps relative to the bag's own timing, not against a wall-clock limit
    received = [b[0] - a[0] for a, b in itertools.pairwise(strings)]
    per_pass = [received[p * len(times) : p * len(times) + len(gaps)] for p in range(passes)]
    long = sorted(
        g for row in per_pass for g, bag_gap in zip(row, gaps, strict=True) if bag_gap == 0.4
    )
    ratio = long[len(long) // 2] / 0.4
    assert 0.25 < ratio < 0.75, (ratio, per_pass)
    # /clock carries bag time, within the bag
    clock = got["clock"]
    assert clock, "no /clock message received"
    assert all(times[0] <= c <= times[-1] for c in clock)
