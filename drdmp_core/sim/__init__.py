"""Robot models for simulation: the Barrett WAM 7-DoF in Pinocchio (DESIGN.md section 5).

See ``docs/wam_model.md`` for the frames, the DH-to-URDF construction and the parameter sources.
The names are imported lazily, so that ``python -m drdmp_core.sim._wam_urdf`` (which rewrites
``drdmp_core/data/wam7.urdf``) runs without importing Pinocchio.
"""

from __future__ import annotations

import importlib

_ROBOT = (
    "WAM_HOME",
    "WAM_JOINT_NAMES",
    "WAM_KD",
    "WAM_KP",
    "forward_kinematics",
    "frame_id",
    "load_dual_arm_model",
    "load_wam_model",
    "wam_frame_ids",
    "wam_joint_names",
    "wam_limits",
    "wam_q_indices",
)
_URDF = (
    "WAM_BASE_HEIGHT",
    "WAM_LINKS",
    "WAM_TOOLPLATE_ALPHA",
    "WamLinkParams",
    "default_urdf_path",
    "dual_arm_urdf",
    "prefix_urdf",
    "wam_urdf",
)
_WHERE = {**dict.fromkeys(_ROBOT, "_robot"), **dict.fromkeys(_URDF, "_wam_urdf")}

__all__ = [
    "WAM_BASE_HEIGHT",
    "WAM_HOME",
    "WAM_JOINT_NAMES",
    "WAM_KD",
    "WAM_KP",
    "WAM_LINKS",
    "WAM_TOOLPLATE_ALPHA",
    "WamLinkParams",
    "default_urdf_path",
    "dual_arm_urdf",
    "forward_kinematics",
    "frame_id",
    "load_dual_arm_model",
    "load_wam_model",
    "prefix_urdf",
    "wam_frame_ids",
    "wam_joint_names",
    "wam_limits",
    "wam_q_indices",
    "wam_urdf",
]


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
