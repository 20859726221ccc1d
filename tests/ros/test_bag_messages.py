"""Messages of every type the stack uses, shared by the bag tests and their publisher process.

No tests here: a test module name so that the bag tests and the publisher subprocess they start
import the same message factory (cheaply: only numpy and the message packages).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState, RegionOfInterest
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

T0 = 1_700_000_000_000_000_000
JOINTS = [f"{arm}_wam_j{k}" for arm in ("left", "right") for k in range(1, 8)]

# topic -> type of every message type the stack uses
STACK_TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/camera/color/image_raw": "sensor_msgs/msg/Image",
    "/camera/depth/image_raw": "sensor_msgs/msg/Image",
    "/camera/depth_mm/image_raw": "sensor_msgs/msg/Image",
    "/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
    "/left_wam/joint_trajectory_controller/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
    "/drdmp/status": "std_msgs/msg/String",
    "/drdmp/rewards": "std_msgs/msg/Float64MultiArray",
    "/drdmp/stamp": "builtin_interfaces/msg/Time",
    "/drdmp/elapsed": "builtin_interfaces/msg/Duration",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def stack_message(topic: str, i: int, width: int = 320, height: int = 240):
    """Message number ``i`` on ``topic``: deterministic, different for every i (seeded)."""
    rng = np.random.default_rng([i, len(topic)])
    stamp = Time(sec=1_700_000_000 + i, nanosec=(i * 7919) % 10**9)
    if topic == "/joint_states":
        # effort left empty on purpose: rclpy pads that message's buffer (the exact-size trap)
        return JointState(
            header=Header(stamp=stamp, frame_id=""),
            name=JOINTS,
            position=rng.uniform(-2, 2, 14).tolist(),
            velocity=rng.normal(0, 0.5, 14).tolist(),
            effort=[],
        )
    if topic == "/camera/color/image_raw":
        data = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
        return Image(
            header=Header(stamp=stamp, frame_id="camera_color_optical_frame"),
            height=height,
            width=width,
            encoding="rgb8",
            is_bigendian=0,
            step=width * 3,
            data=data.tobytes(),
        )
    if topic == "/camera/depth/image_raw":
        data = rng.uniform(0.3, 2.5, (height, width)).astype(np.float32)
        data[0, : min(width, 5)] = np.nan  # invalid depth pixels, as RGB-D drivers publish
        return Image(
            header=Header(stamp=stamp, frame_id="camera_depth_optical_frame"),
            height=height,
            width=width,
            encoding="32FC1",
            is_bigendian=0,
            step=width * 4,
            data=data.tobytes(),
        )
    if topic == "/camera/depth_mm/image_raw":
        data = rng.integers(300, 2500, (height, width), dtype=np.uint16)
        return Image(
            header=Header(stamp=stamp, frame_id="camera_depth_optical_frame"),
            height=height,
            width=width,
            encoding="16UC1",
            is_bigendian=0,
            step=width * 2,
            data=data.tobytes(),
        )
    if topic == "/camera/color/camera_info":
        f = 300.0 + i
        return CameraInfo(
            header=Header(stamp=stamp, frame_id="camera_color_optical_frame"),
            height=height,
            width=width,
            distortion_model="plumb_bob",
            d=rng.normal(0, 0.01, 5).tolist(),
            k=[f, 0.0, width / 2, 0.0, f, height / 2, 0.0, 0.0, 1.0],
            r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            p=[f, 0.0, width / 2, 0.0, 0.0, f, height / 2, 0.0, 0.0, 0.0, 1.0, 0.0],
            binning_x=1,
            binning_y=1,
            roi=RegionOfInterest(x_offset=1, y_offset=2, height=3, width=4, do_rectify=True),
        )
    if topic.endswith("joint_trajectory"):
        points = [
            JointTrajectoryPoint(
                positions=rng.uniform(-1, 1, 7).tolist(),
                velocities=rng.normal(0, 1, 7).tolist(),
                accelerations=[],
                time_from_start=Duration(sec=k, nanosec=5_000_000 * k),
            )
            for k in range(1 + i % 4)
        ]
        return JointTrajectory(
            header=Header(stamp=stamp, frame_id="wam_base"), joint_names=JOINTS[:7], points=points
        )
    if topic == "/drdmp/status":
        return String(data=f"rollout {i}: plié ✓" + "x" * (i % 5))
    if topic == "/drdmp/rewards":
        return Float64MultiArray(
            layout=MultiArrayLayout(
                dim=[MultiArrayDimension(label="rollout", size=3, stride=3)],
                data_offset=i % 2,
            ),
            data=rng.normal(-1, 0.2, 3).tolist(),
        )
    if topic == "/drdmp/stamp":
        return stamp
    if topic == "/drdmp/elapsed":
        return Duration(sec=i, nanosec=i * 1000)
    if topic == "/clock":
        return Clock(clock=stamp)
    if topic == "/diagnostics":
        return DiagnosticArray(
            header=Header(stamp=stamp),
            status=[
                DiagnosticStatus(
                    level=bytes([i % 3]),
                    name=f"wam{k}",
                    message="ok",
                    hardware_id="sim",
                    values=[KeyValue(key="rollout", value=str(i))],
                )
                for k in range(2)
            ],
        )
    raise KeyError(topic)


def same_fields(rc, rb, where: str = "msg") -> None:
    """Assert that an rclpy message and a rosbags message object hold the same values."""
    for name, kind in type(rc).get_fields_and_field_types().items():
        a, b = getattr(rc, name), getattr(rb, name)
        path = f"{where}.{name}"
        if hasattr(a, "get_fields_and_field_types"):
            same_fields(a, b, path)
        elif isinstance(a, list | tuple) and a and hasattr(a[0], "get_fields_and_field_types"):
            assert len(a) == len(b), path
            for k, (x, y) in enumerate(zip(a, b, strict=True)):
                same_fields(x, y, f"{path}[{k}]")
        elif kind in ("byte", "octet"):
            assert a == bytes([b]), path
        elif isinstance(a, str) or (isinstance(a, list) and a and isinstance(a[0], str)):
            assert a == b, path
        elif "sequence" in kind or "[" in kind:
            x = np.frombuffer(bytes(a), np.uint8) if kind.startswith("sequence<uint8") else a
            np.testing.assert_array_equal(np.asarray(x), np.asarray(b), err_msg=path)
        else:
            assert a == b, path

