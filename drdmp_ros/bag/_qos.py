"""QoS profiles as rosbag2 (Jazzy, bag format version 9) stores them.

A topic's ``offered_qos_profiles`` is the list of profiles its publishers offered, one mapping
per publisher::

    - history: unknown          # keep_last, keep_all, system_default, unknown
      depth: 0
      reliability: reliable     # best_effort, system_default, best_available, unknown
      durability: volatile      # transient_local, system_default, best_available, unknown
      deadline: {sec: 9223372036, nsec: 854775807}     # RMW_DURATION_INFINITE
      lifespan: {sec: 9223372036, nsec: 854775807}
      liveliness: automatic     # manual_by_topic, system_default, best_available, unknown
      liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
      avoid_ros_namespace_conventions: false

In metadata.yaml this is a YAML sequence; in the MCAP Channel metadata ``offered_qos_profiles``
it is the same sequence dumped to a string. Bags of format version <= 8 (Humble, Iron) used
integer enum values and always a string; :func:`parse_qos_profiles` reads every form.
(Fast DDS reports discovered publishers with ``history: unknown`` and ``depth: 0``: history is not
sent over discovery.)
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = [
    "DEFAULT_OFFER",
    "INFINITE_TIME",
    "dump_qos_profiles",
    "dump_yaml",
    "parse_qos_profiles",
    "publisher_qos_for_replay",
    "qos_to_dict",
    "subscription_qos_for_offers",
    "to_rclpy_qos",
]

INFINITE_NS = 2**63 - 1
INFINITE_TIME = {"sec": INFINITE_NS // 10**9, "nsec": INFINITE_NS % 10**9}

# enum value -> name, as rmw_qos_*_policy_to_str (and "unknown")
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
_DURABILITY = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
_LIVELINESS = {
    0: "system_default",
    1: "automatic",
    2: "manual_by_node",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}
_POLICIES = {
    "history": _HISTORY,
    "reliability": _RELIABILITY,
    "durability": _DURABILITY,
    "liveliness": _LIVELINESS,
}
_TIMES = ("deadline", "lifespan", "liveliness_lease_duration")
# Infinity as the RMW implementations of Foxy reported it (rosbag2 translates these too).
_FOXY_INFINITIES = {
    (0x7FFFFFFFFFFFFFFF // 10**9, 0x7FFFFFFFFFFFFFFF % 10**9),
    (0x7FFFFFFF, 0xFFFFFFFF),
    (0x7FFFFFFF, 0x7FFFFFFF),
}

# What a default rclpy/rclcpp publisher (depth 10, reliable, volatile) offers. Used for topics
# written in-process by BagWriter, which have no publisher to ask.
DEFAULT_OFFER: dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": dict(INFINITE_TIME),
    "lifespan": dict(INFINITE_TIME),
    "liveliness": "automatic",
    "liveliness_lease_duration": dict(INFINITE_TIME),
    "avoid_ros_namespace_conventions": False,
}


def _time_dict(value) -> dict[str, int]:
    if isinstance(value, dict):
        sec, nsec = int(value["sec"]), int(value["nsec"])
        if (sec, nsec) in _FOXY_INFINITIES:
            return dict(INFINITE_TIME)
        return {"sec": sec, "nsec": nsec}
    ns = int(getattr(value, "nanoseconds", value))
    if ns == 0:  # rclpy's "unspecified": rmw reports unspecified durations as infinite
        ns = INFINITE_NS
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def _policy_name(kind: str, value) -> str:
    table = _POLICIES[kind]
    if isinstance(value, str):
        name = value.strip().lower()
        if name not in table.values():
            raise ValueError(f"qos {kind}: expected one of {sorted(table.values())}, got {value!r}")
        return name
    return table.get(int(value), "unknown")


def qos_to_dict(qos) -> dict[str, Any]:
    """One profile (rclpy ``QoSProfile``, or a mapping in any rosbag2 form) as a v9 mapping."""
    if isinstance(qos, dict):
        get = qos.get
        src = {k: get(k, DEFAULT_OFFER[k]) for k in DEFAULT_OFFER}
    else:
        src = {k: getattr(qos, k) for k in DEFAULT_OFFER}
    out: dict[str, Any] = {}
    for key in DEFAULT_OFFER:
        value = src[key]
        if key in _POLICIES:
            out[key] = _policy_name(key, value)
        elif key in _TIMES:
            out[key] = _time_dict(value)
        elif key == "depth":
            out[key] = int(value)
        else:
            out[key] = bool(value)
    return out


def parse_qos_profiles(value) -> list[dict[str, Any]]:
    """Read ``offered_qos_profiles`` in any form rosbag2 wrote it.

    Parameters
    ----------
    value : str, list or None
        A YAML string (channel metadata, or metadata.yaml of format <= 8), a list of mappings
        (metadata.yaml of format 9), a list of rclpy ``QoSProfile``, or empty.

    Returns
    -------
    profiles : list of dict
        Normalized version-9 mappings.
    """
    if value is None or value == "":
        return []
    if isinstance(value, str):
        value = yaml.safe_load(value)
        if value is None:
            return []
    if isinstance(value, dict) or not isinstance(value, list | tuple):
        value = [value]
    return [qos_to_dict(v) for v in value]


class _Dumper(yaml.SafeDumper):
    """yaml-cpp's block style: sequences indented under their key, ``""`` and ``~``."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def _str_representer(dumper: yaml.SafeDumper, data: str):
    style = '"' if data == "" else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", data, style=style)


def _none_representer(dumper: yaml.SafeDumper, data):
    return dumper.represent_scalar("tag:yaml.org,2002:null", "~")


_Dumper.add_representer(str, _str_representer)
_Dumper.add_representer(type(None), _none_representer)


def dump_yaml(data) -> str:
    """YAML text in the layout rosbag2 (yaml-cpp) writes, without a trailing newline."""
    text = yaml.dump(
        data,
        Dumper=_Dumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
        width=2**31 - 1,
        indent=2,
    )
    if text.endswith("\n...\n"):  # a bare scalar document
        text = text[:-5]
    return text.rstrip("\n")


def dump_qos_profiles(profiles) -> str:
    """The string rosbag2 puts in the MCAP Channel metadata ``offered_qos_profiles``."""
    return dump_yaml(parse_qos_profiles(profiles))


def subscription_qos_for_offers(offers: list[dict[str, Any]], depth: int) -> dict[str, Any]:
    """The profile a recorder requests so that it matches every publisher, as rosbag2 chooses it.

    Reliable only if every publisher is reliable, transient-local only if every publisher is;
    otherwise best effort / volatile (which match anything). History is keep-last ``depth``.
    """
    if offers and all(p["reliability"] == "reliable" for p in offers):
        reliability = "reliable"
    elif offers:
        reliability = "best_effort"
    else:
        reliability = "reliable"
    durable = bool(offers) and all(p["durability"] == "transient_local" for p in offers)
    return {
        **DEFAULT_OFFER,
        "depth": int(depth),
        "reliability": reliability,
        "durability": "transient_local" if durable else "volatile",
    }


def publisher_qos_for_replay(offers: list[dict[str, Any]], depth: int) -> dict[str, Any]:
    """The profile a replayer offers: the recorded one if all publishers agreed, else default.

    As rosbag2's player: when the recorded offers agree on every policy that affects matching
    (reliability, durability, deadline, liveliness and its lease), that profile is used with a
    keep-last history; otherwise the default publisher profile. ``depth`` sets the history.
    """
    keys = ("reliability", "durability", "deadline", "liveliness", "liveliness_lease_duration")
    if offers and all(all(p[k] == offers[0][k] for k in keys) for p in offers):
        chosen = dict(offers[0])
        for k in ("reliability", "durability", "liveliness"):
            if chosen[k] in ("unknown", "best_available"):
                chosen[k] = DEFAULT_OFFER[k]
    else:
        chosen = dict(DEFAULT_OFFER)
    chosen["history"] = "keep_last"
    chosen["depth"] = int(depth)
    return chosen


def to_rclpy_qos(profile: dict[str, Any]):
    """An rclpy ``QoSProfile`` from a v9 mapping (infinite durations become unspecified)."""
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    def enum(cls, table, name):
        for value, n in table.items():
            if n == name:
                return cls(value)
        raise ValueError(name)

    def duration(t):
        ns = t["sec"] * 10**9 + t["nsec"]
        return Duration(nanoseconds=0 if ns >= INFINITE_NS else ns)

    history = enum(HistoryPolicy, _HISTORY, profile["history"])
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history = HistoryPolicy.KEEP_LAST
    liveliness = profile["liveliness"]
    if liveliness in ("unknown", "manual_by_node"):
        liveliness = "system_default"
    return QoSProfile(
        history=history,
        depth=max(int(profile["depth"]), 1),
        reliability=enum(ReliabilityPolicy, _RELIABILITY, profile["reliability"]),
        durability=enum(DurabilityPolicy, _DURABILITY, profile["durability"]),
        deadline=duration(profile["deadline"]),
        lifespan=duration(profile["lifespan"]),
        liveliness=enum(LivelinessPolicy, _LIVELINESS, liveliness),
        liveliness_lease_duration=duration(profile["liveliness_lease_duration"]),
        avoid_ros_namespace_conventions=bool(profile["avoid_ros_namespace_conventions"]),
    )
