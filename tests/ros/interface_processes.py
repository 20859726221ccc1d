"""Helper processes of the drdmp_interfaces tests: typed publishers and echoes.

``python tests/ros/interface_processes.py ROLE [options]``; every role prints one JSON object per
line (``{"event": ...}``) that the tests parse. Message contents are made from a seed by
:func:`fill`, which walks the generated classes' rosidl field types, so every field of every
type travels; :func:`plain` turns a message into JSON with floats as ``float.hex`` (exact).

The ExecuteRollout action is served by the executor itself and tested against it and the
simulator (tests/ros/test_execute_action.py); the ScoreRollout service by vision_reward
(tests/ros/test_score_service.py).
"""

from __future__ import annotations

import argparse
import json
import random
import struct
import sys
import time

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosidl_parser.definition import (  # noqa: E402
    AbstractNestedType,
    AbstractSequence,
    AbstractString,
    Array,
    BasicType,
    NamespacedType,
)

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
_INTS = {"int8": (-128, 127), "uint8": (0, 255), "int16": (-2**15, 2**15 - 1),
         "uint16": (0, 2**16 - 1), "int32": (-2**31, 2**31 - 1), "uint32": (0, 2**32 - 1),
         "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1), "octet": (0, 255),
         "char": (0, 255)}


def emit(**obj) -> None:
    print(json.dumps(obj), flush=True)


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the generated class."""
    pkg, kind, name = type_name.split("/")
    module = __import__(f"{pkg}.{kind}", fromlist=[name])
    return getattr(module, name)


def _class_of(t: NamespacedType):
    return message_class("/".join([*t.namespaces, t.name]))


def _value(t, rng: random.Random):
    if isinstance(t, BasicType):
        if t.typename in ("double", "float"):
            v = rng.uniform(-1e3, 1e3) * 10.0 ** rng.randint(-5, 5)
            return v if t.typename == "double" else struct.unpack("f", struct.pack("f", v))[0]
        if t.typename == "boolean":
            return rng.random() < 0.5
        lo, hi = _INTS[t.typename]
        v = rng.randint(lo, hi)
        return bytes([v]) if t.typename == "octet" else v
    if isinstance(t, AbstractString):
        return "".join(rng.choice("abcXYZ019_-/ é") for _ in range(rng.randint(1, 12)))
    if isinstance(t, NamespacedType):
        return fill(_class_of(t), rng)
    if isinstance(t, AbstractNestedType):
        n = t.size if isinstance(t, Array) else rng.randint(1, 5)
        if isinstance(t, AbstractSequence) and t.has_maximum_size():
            n = min(n, t.maximum_size)
        return [_value(t.value_type, rng) for _ in range(n)]
    raise TypeError(f"no filler for {t!r}")


def fill(cls, rng: random.Random):
    """An instance of message class ``cls`` with every field set from ``rng``."""
    msg = cls()
    for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES, strict=True):
        setattr(msg, name, _value(t, rng))
    return msg


def plain(value):
    """JSON-able copy of a message (floats as hex strings, NaN included)."""
    if hasattr(value, "get_fields_and_field_types"):
        return {k: plain(getattr(value, k)) for k in value.get_fields_and_field_types()}
    if isinstance(value, float):
        return value.hex()
    if isinstance(value, bytes):
        return list(value)
    if hasattr(value, "tolist"):  # numpy arrays of the generated classes
        return plain(value.tolist())
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


# ---------------------------------------------------------------------------- topics
def publish(args) -> None:
    """``--count`` messages of each of ``--types`` (and a JSON std_msgs/String with ``--json``),
    latched with a history of ``--count``: a late subscriber (a recorder) gets them all."""
    from std_msgs.msg import String

    node = Node("drdmp_test_typed_publisher")
    rng = random.Random(args.seed)
    qos = QoSProfile(depth=args.count, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pubs = []
    for type_name in args.types:
        cls = message_class(type_name)
        topic = "/drdmp_test/" + type_name.split("/")[-1]
        pub = node.create_publisher(cls, topic, qos)
        for _ in range(args.count):
            msg = fill(cls, rng)
            pub.publish(msg)
            emit(event="published", type=type_name, topic=topic, msg=plain(msg))
        pubs.append(pub)
    if args.json:
        pub = node.create_publisher(String, "/drdmp_test/json", qos)
        for k in range(args.count):
            msg = String(data=json.dumps({"rollout_id": f"e0000-k{k:02d}", "R_color": 0.1 * k}))
            pub.publish(msg)
            emit(event="published", type="std_msgs/msg/String", topic="/drdmp_test/json",
                 msg=plain(msg))
        pubs.append(pub)
    emit(event="all_published")
    try:
        rclpy.spin(node)  # until SIGTERM (latched: late subscribers get the messages)
    except (KeyboardInterrupt, ExternalShutdownException):  # SIGINT / SIGTERM
        pass


def echo(args) -> None:
    node = Node("drdmp_test_typed_echo")
    got: dict[str, object] = {}
    for type_name in args.types:
        cls = message_class(type_name)
        topic = "/drdmp_test/" + type_name.split("/")[-1]

        def on_msg(msg, type_name=type_name, topic=topic):
            if type_name not in got:
                got[type_name] = msg
                emit(event="received", type=type_name, topic=topic, msg=plain(msg))

        node.create_subscription(cls, topic, on_msg, LATCHED)
    deadline = time.monotonic() + args.timeout
    while len(got) < len(args.types) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    sys.exit(0 if len(got) == len(args.types) else 1)


ROLES = {"publish": publish, "echo": echo}


def main(argv=None) -> None:
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=sorted(ROLES))
    p.add_argument("--types", nargs="*", default=[])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args(argv)
    rclpy.init()
    try:
        ROLES[args.role](args)
    finally:
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
