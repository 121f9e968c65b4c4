"""fdrio's poses, filter states and IMU samples as ROS 2 messages, and a ROS 2 IMU sample back.

Why one module: the MCAP logger and the ROS 2 bridge both publish these
messages; building them in one place means a log and a live ROS 2 graph show
exactly the same fields.

Conventions (documented in README "Using it with ROS 2, Foxglove and evo"):

* ``nav_msgs/msg/Odometry``: pose of ``base_link`` in ``odom``; twist in
  ``base_link`` (ROS's convention for Odometry), linear (vx, vy, 0) and angular
  (0, 0, wz). ``twist.covariance`` holds the filter's covariance of
  (vx, vy, wz) at rows/columns (0, 1, 5); the other rows and columns (vz, wx,
  wy: not estimated by a planar filter) are zero. ``pose.covariance`` is all
  zeros: the filter does not propagate a pose covariance, and zeros are what
  ROS tools read as "not given".
* ``sensor_msgs/msg/Imu``: the body-frame sample fdrio fuses (yaw rate,
  forward and lateral acceleration, gravity removed). Orientation is not
  given (``orientation_covariance[0] = -1``, the message's own convention);
  the components fdrio does not carry (wx, wy, az) are 0; the covariances
  are all zeros ("unknown", per the message definition).
"""

from __future__ import annotations

import math
import struct

import numpy as np
from numpy.typing import NDArray

from .frames import BASE_LINK, ODOM, Pose2, Transform, yaw_quaternion
from .typesupport import IMU, ODOMETRY, TF_MESSAGE, message_class

_Time = message_class("builtin_interfaces/msg/Time")
_Header = message_class("std_msgs/msg/Header")
_Vector3 = message_class("geometry_msgs/msg/Vector3")
_Point = message_class("geometry_msgs/msg/Point")
_Quaternion = message_class("geometry_msgs/msg/Quaternion")
_Pose = message_class("geometry_msgs/msg/Pose")
_PoseWithCovariance = message_class("geometry_msgs/msg/PoseWithCovariance")
_Twist = message_class("geometry_msgs/msg/Twist")
_TwistWithCovariance = message_class("geometry_msgs/msg/TwistWithCovariance")
_TransformMsg = message_class("geometry_msgs/msg/Transform")
_TransformStamped = message_class("geometry_msgs/msg/TransformStamped")
_TFMessage = message_class(TF_MESSAGE)
_Odometry = message_class(ODOMETRY)

#: rows/columns of (vx, vy, wz) in a 6x6 twist covariance (x, y, z, rot x, rot y, rot z)
TWIST_INDICES = (0, 1, 5)


def time_parts(t: float) -> tuple[int, int]:
    """Float seconds -> (seconds, nanoseconds); exact back to the float for epoch times.

    ``t - floor(t)`` is exact in floating point, and a nanosecond is far below
    the spacing of float seconds near 1.6e9, so ``sec + nsec * 1e-9`` gives the
    same float back (the MCAP log's Foxglove and ROS 2 channels both rely on it).
    """
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"timestamp must be a finite, non-negative number of seconds, got {t!r}")
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec == 1_000_000_000:
        sec, nsec = sec + 1, 0
    return int(sec), int(nsec)


def stamp(t: float) -> object:
    """``builtin_interfaces/msg/Time`` of float seconds."""
    sec, nanosec = time_parts(t)
    return _Time(sec=sec, nanosec=nanosec)


def seconds(time: object) -> float:
    """Float seconds of a ``builtin_interfaces/msg/Time``."""
    return time.sec + time.nanosec * 1e-9  # type: ignore[attr-defined]


def _header(t: float, frame: str) -> object:
    return _Header(stamp=stamp(t), frame_id=frame)


def _quaternion(q: tuple[float, float, float, float]) -> object:
    return _Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])


def transform_stamped(t: float, transform: Transform) -> object:
    """``geometry_msgs/msg/TransformStamped`` of a :class:`~fdrio.ros2.frames.Transform`."""
    x, y, z = transform.translation
    return _TransformStamped(
        header=_header(t, transform.parent),
        child_frame_id=transform.child,
        transform=_TransformMsg(translation=_Vector3(x=x, y=y, z=z), rotation=_quaternion(transform.rotation)),
    )


def tf_message(t: float, transforms: list[Transform]) -> object:
    """``tf2_msgs/msg/TFMessage`` holding these transforms, all stamped ``t``."""
    return _TFMessage(transforms=[transform_stamped(t, tr) for tr in transforms])


def base_link_transform(pose: Pose2) -> Transform:
    """``odom -> base_link`` for an odom pose."""
    x, y, yaw = pose
    return Transform(ODOM, BASE_LINK, (float(x), float(y), 0.0), yaw_quaternion(yaw))


def twist_covariance(velocity_covariance: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 36 values of a twist covariance holding the 3x3 (vx, vy, wz) block (module docstring)."""
    full = np.zeros((6, 6))
    if velocity_covariance.size:
        full[np.ix_(TWIST_INDICES, TWIST_INDICES)] = velocity_covariance
    return full.reshape(36)


def odometry(t: float, pose: Pose2, velocity: tuple[float, float, float], velocity_covariance: NDArray[np.float64]) -> object:
    """``nav_msgs/msg/Odometry``: odom pose of base_link, body-frame twist (module docstring)."""
    x, y, yaw = pose
    vx, vy, wz = (float(v) for v in velocity)
    return _Odometry(
        header=_header(t, ODOM),
        child_frame_id=BASE_LINK,
        pose=_PoseWithCovariance(
            pose=_Pose(position=_Point(x=float(x), y=float(y), z=0.0), orientation=_quaternion(yaw_quaternion(yaw))),
            covariance=np.zeros(36),
        ),
        twist=_TwistWithCovariance(
            twist=_Twist(linear=_Vector3(x=vx, y=vy, z=0.0), angular=_Vector3(x=0.0, y=0.0, z=wz)),
            covariance=twist_covariance(velocity_covariance),
        ),
    )


#: CDR (little endian, plain) encapsulation header, as rmw writes it before every message
_CDR_LE = b"\x00\x01\x00\x00"
#: the float64 fields of an ``Imu`` after its header: orientation (x, y, z, w) and
#: its covariance, angular velocity and its covariance, linear acceleration and its covariance
_IMU_BODY = struct.Struct("<4d9d3d9d3d9d")
_IMU_ZEROS = (0.0,) * 9
_IMU_NOT_GIVEN = (-1.0,) + (0.0,) * 8


def imu_cdr(t: float, wz: float, ax: float, ay: float, frame: str = BASE_LINK) -> bytes:
    """``sensor_msgs/msg/Imu`` of one body-frame sample (module docstring),
    serialized: the CDR bytes, written directly.

    Why not through the general serializer: the log's ``/imu`` holds every
    sample (200 a second), and building the message and serializing it took
    21 us a sample here; this takes 4. ``tests/test_mcap_ros2.py`` checks it
    against the general serializer byte for byte."""
    sec, nsec = time_parts(t)
    name = frame.encode() + b"\x00"
    header = struct.pack("<iII", sec, nsec, len(name)) + name
    padding = b"\x00" * (-len(header) % 8)  # the float64s align to 8 from the body's start
    body = _IMU_BODY.pack(
        0.0, 0.0, 0.0, 1.0, *_IMU_NOT_GIVEN,
        0.0, 0.0, float(wz), *_IMU_ZEROS,
        float(ax), float(ay), 0.0, *_IMU_ZEROS,
    )
    return _CDR_LE + header + padding + body


def imu_sample(message: object) -> tuple[float, float, float, float]:
    """(t, wz, ax, ay) of a ``sensor_msgs/msg/Imu`` in base_link axes (what fdrio fuses)."""
    m = message
    return (seconds(m.header.stamp), float(m.angular_velocity.z),  # type: ignore[attr-defined]
            float(m.linear_acceleration.x), float(m.linear_acceleration.y))  # type: ignore[attr-defined]
