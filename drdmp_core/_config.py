"""Where drdmp's default configuration files (config/*.yaml) are found.

Search order for ``config_path("camera.yaml")``:

1. the directory in the environment variable ``DRDMP_CONFIG_DIR``, if set;
2. ``config/`` of the source tree this package was imported from (a checkout or an editable
   install);
3. ``share/drdmp_core/config/`` under every prefix of ``AMENT_PREFIX_PATH`` and under
   ``sys.prefix`` (a colcon install, or the Docker image).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["config_dirs", "config_path"]


def config_dirs() -> list[Path]:
    """The candidate configuration directories, in search order."""
    dirs = []
    if os.environ.get("DRDMP_CONFIG_DIR"):
        dirs.append(Path(os.environ["DRDMP_CONFIG_DIR"]))
    dirs.append(Path(__file__).resolve().parent.parent / "config")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs += [Path(p) / "share" / "drdmp_core" / "config" for p in [*prefixes, sys.prefix]]
    return dirs


def config_path(name: str) -> Path:
    """The first existing ``name`` in :func:`config_dirs`.

    Raises
    ------
    FileNotFoundError
        Naming every directory searched.
    """
    for d in config_dirs():
        if (d / name).is_file():
            return d / name
    raise FileNotFoundError(
        f"{name}: not found in {', '.join(str(d) for d in config_dirs())} (set DRDMP_CONFIG_DIR)")
