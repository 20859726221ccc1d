"""The ROS 2 environment drdmp's processes run in, set by the project rather than by hand.

On a full ROS 2 Jazzy install, ``source /opt/ros/jazzy/setup.bash`` provides these variables.
With the PyPI wheels in a virtual environment nothing does, so :func:`ros_environment` fills in
sensible defaults without overriding anything the user set:

``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``
    Fast DDS is the only middleware available as a wheel.
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
    Keep discovery on this machine unless told otherwise (set ``SUBNET`` to talk to real robots).
``AMENT_PREFIX_PATH``
    Must contain the interpreter's prefix (the venv), where the message packages' share/
    directories live; otherwise ``ament_index_python`` cannot find them.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping
from pathlib import Path

DEFAULTS = {
    "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
}

_ACTIVATE_MARK = "# drdmp: ROS 2 environment"


def _prefixes(value: str | None) -> list[str]:
    return [p for p in (value or "").split(os.pathsep) if p]


def ros_environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return a copy of ``environ`` (default ``os.environ``) completed for ROS 2.

    Parameters
    ----------
    environ : mapping, optional
        The environment to complete. It is not modified.

    Returns
    -------
    env : dict
        ``environ`` plus the defaults above; ``sys.prefix`` is appended to ``AMENT_PREFIX_PATH``
        if it is missing.
    """
    env = dict(os.environ if environ is None else environ)
    for key, value in DEFAULTS.items():
        if not env.get(key):
            env[key] = value
    prefixes = _prefixes(env.get("AMENT_PREFIX_PATH"))
    if sys.prefix not in prefixes and Path(sys.prefix, "share", "ament_index").is_dir():
        prefixes.append(sys.prefix)
    if prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
    return env


def ensure_ros_environment() -> None:
    """Complete ``os.environ`` in place (call before ``rclpy.init``)."""
    os.environ.update(ros_environment())


def write_activate_hook(venv: str | Path) -> Path:
    """Make ``source .venv/bin/activate`` also set the ROS 2 variables.

    Writes ``bin/drdmp_ros_env.sh`` in the venv and sources it from ``bin/activate`` (once).

    Parameters
    ----------
    venv : path
        The virtual environment's directory.

    Returns
    -------
    script : Path
        The environment script written.
    """
    venv = Path(venv).resolve()
    repo = Path(__file__).resolve().parent.parent
    ws_install = repo / "ros2_ws" / "install"
    script = venv / "bin" / "drdmp_ros_env.sh"
    lines = [
        "# Written by `make setup`: the ROS 2 environment of drdmp (see drdmp_ros/_env.py).",
        f': "${{RMW_IMPLEMENTATION:={DEFAULTS["RMW_IMPLEMENTATION"]}}}"',
        f': "${{ROS_AUTOMATIC_DISCOVERY_RANGE:={DEFAULTS["ROS_AUTOMATIC_DISCOVERY_RANGE"]}}}"',
        "export RMW_IMPLEMENTATION ROS_AUTOMATIC_DISCOVERY_RANGE",
        f'for p in "{ws_install}/drdmp_ros" "{ws_install}/drdmp_core" "{venv}"; do',
        '  case ":${AMENT_PREFIX_PATH:-}:" in *":$p:"*) ;; '
        '*) AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$p" ;; esac',
        "done",
        "export AMENT_PREFIX_PATH",
        "",
    ]
    script.write_text("\n".join(lines))
    activate = venv / "bin" / "activate"
    text = activate.read_text()
    if _ACTIVATE_MARK not in text:
        activate.write_text(text + f'\n{_ACTIVATE_MARK}\n. "{script}"\n')
    return script


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-activate", metavar="VENV", help="install the activate hook")
    parser.add_argument("--print", action="store_true", help="print the completed environment")
    args = parser.parse_args(argv)
    if args.write_activate:
        print(f"wrote {write_activate_hook(args.write_activate)}")
    if args.print:
        env = ros_environment()
        for key in ("RMW_IMPLEMENTATION", "ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH",
                    "ROS_DOMAIN_ID"):
            print(f"{key}={env.get(key, '')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
