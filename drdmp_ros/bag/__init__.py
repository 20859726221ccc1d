"""rosbag2-compatible MCAP bags: write, read, inspect and repair them, in-process.

A bag is a directory holding ``metadata.yaml`` and ``.mcap`` files laid out exactly as
``ros2 bag record -s mcap`` (ROS 2 Jazzy, bag format version 9) lays them out, so bags made here
open with ``ros2 bag``, rosbags, Foxglove and the mcap tools, and bags made by rosbag2 open here.
See docs/bags.md.

>>> from drdmp_ros.bag import BagWriter, BagReader, bag_info       # doctest: +SKIP
>>> with BagWriter("run_0001") as bag:                             # doctest: +SKIP
...     bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
...     bag.write("/joint_states", msg, t_ns)
>>> for topic, type_name, t_ns, msg in BagReader("run_0001").messages():   # doctest: +SKIP
...     ...
"""

from drdmp_ros.bag._digest import message_sha256
from drdmp_ros.bag._metadata import BAG_FORMAT_VERSION, read_metadata
from drdmp_ros.bag._msgdefs import MessageDefinition, message_definition, type_description_hash
from drdmp_ros.bag._reader import (
    BagMessage,
    BagReader,
    TopicInfo,
    bag_info,
    format_bag_info,
    message_class,
)
from drdmp_ros.bag._recover import reindex_bag
from drdmp_ros.bag._writer import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_MAX_CHUNK_INTERVAL,
    BagWriter,
    ros_type_name,
)

__all__ = [
    "BAG_FORMAT_VERSION",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_MAX_CHUNK_INTERVAL",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "MessageDefinition",
    "TopicInfo",
    "bag_info",
    "format_bag_info",
    "message_class",
    "message_definition",
    "message_sha256",
    "read_metadata",
    "reindex_bag",
    "ros_type_name",
    "type_description_hash",
]
