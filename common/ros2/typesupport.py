"""ROS 2 message types without a ROS install: CDR, definitions and type hashes (rosbags).

Why rosbags: its type store carries the Jazzy interface definitions, a CDR
serializer that matches rosidl's, the ``.msg`` text an MCAP ``ros2msg``
schema needs, and the RIHS01 type hash (REP-2011/2016, computed from the
type description as rosidl_generator_type_description does) that rmw_zenoh
puts in every key expression. The hashes are checked against published
values in ``tests/test_ros2_bridge.py``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from rosbags.typesys import Stores, get_typestore

#: the distribution whose interface definitions the messages follow
DISTRIBUTION = "jazzy"
_STORE = get_typestore(Stores.ROS2_JAZZY)

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
IMU = "sensor_msgs/msg/Imu"


def message_class(typename: str) -> Any:
    """The Python class of a ROS 2 message type (``pkg/msg/Name``)."""
    return _STORE.types[typename]


def serialize(message: Any) -> bytes:
    """CDR bytes (little endian, with the 4-byte encapsulation header) as rmw publishes them."""
    return bytes(_STORE.serialize_cdr(message, message.__msgtype__))


def deserialize(data: bytes, typename: str) -> Any:
    """The message in CDR ``data``; ``ValueError`` when the bytes are not that type."""
    try:
        return _STORE.deserialize_cdr(data, typename)
    except Exception as err:  # rosbags raises struct, index and its own errors on short or foreign data
        raise ValueError(f"not a CDR {typename}: {err!r}") from None


@lru_cache(maxsize=None)
def type_hash(typename: str) -> str:
    """The RIHS01 type hash, e.g. ``RIHS01_3cc9…`` for nav_msgs/msg/Odometry."""
    return _STORE.hash_rihs01(typename)


@lru_cache(maxsize=None)
def message_definition(typename: str) -> str:
    """The ``.msg`` text with its dependencies, as rosbag2 stores it in an MCAP ``ros2msg`` schema."""
    return _STORE.generate_msgdef(typename, ros_version=2)[0]


def dds_type_name(typename: str) -> str:
    """The type as DDS (and rmw_zenoh's key expressions) name it: ``nav_msgs::msg::dds_::Odometry_``."""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"
