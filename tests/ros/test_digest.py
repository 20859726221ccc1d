"""drdmp_ros.bag.message_sha256: the digest the recorder acknowledges and the learner computes
(issue 15). It must be equal for the message published and the message received whatever
the serialization's padding, and differ for any change of a field value, for any message type.
Real generated message classes through rclpy's own serialization."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from drdmp_interfaces.msg import RewardTerms, RolloutRequest  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from drdmp_ros.bag import message_sha256  # noqa: E402

pytestmark = pytest.mark.ros


def _request() -> RolloutRequest:
    m = RolloutRequest(session_id="0123456789abcdef", rollout_id="e0001-k02", epoch=1, index=2)
    m.params = [0.5, -1.25, 3.0]
    m.dmp.n_dims, m.dmp.n_basis, m.dmp.n_steps, m.dmp.duration = 2, 3, 4, 4.0
    m.dmp.widths, m.dmp.centers = [0.1, 0.2, 0.3], [1.0, 0.5, 0.25]
    m.y0, m.g = [0.0, 1.0], [1.0, 2.0]
    m.f, m.f_shape = np.linspace(-1.0, 1.0, 8).tolist(), [4, 2]
    return m


def _messages():
    terms = RewardTerms(rollout_id="e0001-k02", status="timeout", r_color=math.nan,
                        r_depth=math.inf, a=-0.0, valid=False)
    image = Image(height=2, width=3, encoding="rgb8", step=9, data=bytes(range(18)))
    point = JointTrajectoryPoint(positions=[0.1, 0.2], velocities=[0.0, 0.0])
    traj = JointTrajectory(joint_names=["j1", "j2"], points=[point, point])
    return [_request(), terms, image, traj, Float64MultiArray(data=[1.0, 2.5]),
            String(data="é ü"), String(data="x" * 5)]


@pytest.mark.parametrize("msg", _messages(), ids=lambda m: type(m).__name__)
def test_a_message_and_its_serialization_round_trip_have_the_same_digest(msg):
    back = deserialize_message(serialize_message(msg), type(msg))
    assert message_sha256(back) == message_sha256(msg)
    # a received sample may carry trailing padding the header does not announce: the same
    # message, the same digest
    padded = deserialize_message(serialize_message(msg) + b"\x00" * 3, type(msg))
    assert message_sha256(padded) == message_sha256(msg)
    assert len(message_sha256(msg)) == 64


def _next_float(x: float) -> float:
    return struct.unpack("<d", struct.pack("<q", struct.unpack("<q", struct.pack("<d", x))[0]
                                           + 1))[0]


def test_every_change_of_a_field_changes_the_digest():
    base = message_sha256(_request())
    changes = {
        "the last bit of one excitation value": lambda m: setattr(
            m, "f", [*m.f[:-1], _next_float(m.f[-1])]),
        "the order of two parameters": lambda m: setattr(m, "params", [m.params[1],
                                                                       m.params[0],
                                                                       m.params[2]]),
        "the session": lambda m: setattr(m, "session_id", "fedcba9876543210"),
        "the attempt": lambda m: setattr(m, "attempt", 1),
        "a nested DMP field": lambda m: setattr(m.dmp, "alpha_z", m.dmp.alpha_z + 1.0),
        "a fixed-size array": lambda m: setattr(m, "f_shape", [2, 4]),
        "one value moved between two fields": lambda m: (setattr(m, "y0", [0.0]),
                                                         setattr(m, "g", [1.0, 1.0, 2.0])),
    }
    digests = {}
    for what, change in changes.items():
        m = _request()
        change(m)
        digests[what] = message_sha256(m)
        assert digests[what] != base, what
    assert len(set(digests.values())) == len(digests)
    # signed zero and NaN are values of their own
    assert message_sha256(Float64MultiArray(data=[0.0])) != \
        message_sha256(Float64MultiArray(data=[-0.0]))
    assert message_sha256(Float64MultiArray(data=[math.nan])) != \
        message_sha256(Float64MultiArray(data=[math.inf]))
    assert message_sha256(Image(data=b"\x00\x01")) != message_sha256(Image(data=b"\x01\x00"))


def test_a_value_that_is_not_a_message_is_refused_with_its_type():
    with pytest.raises(ValueError, match="msg: expected a ROS message, got str"):
        message_sha256("hello")
