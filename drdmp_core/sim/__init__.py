"""Simulation of the dual-arm folding set-up: WAM model, scene, IK, tracking, cloth, camera.

- ``_wam_urdf.py``, ``_robot.py``: the Barrett WAM 7-DoF for Pinocchio (docs/wam_model.md);
- ``_scene.py``: two arms facing the table, from config/dual_arm.yaml (docs/dual_arm.md);
- ``_ik.py``: damped-least-squares IK along trajectories; ``_tracking.py``: computed-torque
  control on the arms' dynamics;
- ``_cloth.py``: the garment (docs/cloth.md); ``_camera.py``: the rooftop RGB-D camera
  (docs/vision_reward.md).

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
_SCENE = ("ArmInfo", "DualArmScene", "IKParams", "TableParams", "TrackingParams",
          "default_scene_config", "pose_matrix")
_IK = ("IKResult", "cartesian_vector_from_poses", "ik_trajectory", "pose_error",
       "pose_from_xyz_rotvec", "poses_from_cartesian_vector", "solve_ik", "xyz_rotvec_from_pose")
_TRACKING = ("TrackingResult", "interpolate_reference", "perturbed_model", "track")
_CAMERA = ("CameraParams", "KinectNoiseParams", "PinholeCamera", "SceneParams",
           "default_camera_config_path", "load_camera_params", "look_at_rotation",
           "rpy_to_rotation")
_CLOTH = ("Cloth", "ClothParams", "ClothRollout", "load_cloth_params")
_WHERE = {**dict.fromkeys(_ROBOT, "_robot"), **dict.fromkeys(_URDF, "_wam_urdf"),
          **dict.fromkeys(_SCENE, "_scene"), **dict.fromkeys(_IK, "_ik"),
          **dict.fromkeys(_TRACKING, "_tracking"), **dict.fromkeys(_CAMERA, "_camera"),
          **dict.fromkeys(_CLOTH, "_cloth")}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
