"""Typed, described ROS parameters whose values command-line options may override."""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor


def param_reader(node, overrides: dict | None = None):
    """A function ``param(name, default, description)`` declaring parameters on ``node``.

    The declared value (from ``--ros-args -p`` or the default) is returned unless ``overrides``
    (plain command-line options) holds a value other than None for that name.
    """
    given = {k: v for k, v in (overrides or {}).items() if v is not None}

    def param(name, default, description):
        value = node.declare_parameter(
            name, default, ParameterDescriptor(description=description)
        ).value
        return given.get(name, value)

    return param
