"""The paper's benchmark tasks (Section IV), ROS-free."""

from drdmp_core.tasks._circle import CircleTask, point_circle_distance, wam_tool_positions
from drdmp_core.tasks._cloth import ClothFoldTask, ClothRolloutResult, ClothTaskConfig, FoldScript
from drdmp_core.tasks._planar import PlanarViaPointTask, minimum_jerk, planar_forward_kinematics

__all__ = [
    "CircleTask",
    "ClothFoldTask",
    "ClothRolloutResult",
    "ClothTaskConfig",
    "FoldScript",
    "PlanarViaPointTask",
    "minimum_jerk",
    "planar_forward_kinematics",
    "point_circle_distance",
    "wam_tool_positions",
]
