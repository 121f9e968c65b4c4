"""REP-105 frames for FD-RIO: ``map -> odom -> base_link -> radar``.

Why: a dataset's world frame is UTM or ENU (x = 620000, y = 4840000), which a
3D viewer renders badly and no ROS tool expects. As REP-105 has it, the
dataset's world is ``map``; ``odom`` is the map pose of the vehicle at the
start of the run (the initial pose, the first ground-truth pose), sent once
as the static transform ``map -> odom``; the fused trajectory lives in
``odom`` and starts at its origin with zero heading.

``base_link`` is fdrio's body frame: at the radar, x forward, y left, z up
(README "Dataset formats and conventions"). ``base_link -> radar`` turns it
into the sensor's own axes: Boreas and Oxford give radar data in x forward,
y right, z down (a half turn about x); MulRan's radar frame is already the
body frame (identity). File outputs (KITTI, TUM, Boreas) keep the dataset's
world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..datasets.constants import R_BODY_RADAR
from ..geometry import compose, relative, wrap_angle

MAP = "map"
ODOM = "odom"
BASE_LINK = "base_link"
RADAR = "radar"

Pose2 = tuple[float, float, float]


@dataclass(frozen=True)
class Transform:
    """A rigid transform ``parent -> child``: translation (m) and unit quaternion (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a counter-clockwise turn by ``yaw`` about z."""
    return (0.0, 0.0, float(np.sin(yaw / 2.0)), float(np.cos(yaw / 2.0)))


def quaternion_yaw(z: ArrayLike, w: ArrayLike) -> NDArray[np.float64]:
    """Yaw of z-axis quaternions, wrapped to [-pi, pi)."""
    return wrap_angle(2.0 * np.arctan2(np.asarray(z, np.float64), np.asarray(w, np.float64)))


def matrix_quaternion(rotation: ArrayLike) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix (Shepperd's method: the
    largest of the four squared components is taken first, so it is stable for
    half turns such as Boreas' radar axes)."""
    r = np.asarray(rotation, dtype=np.float64)
    squares = np.array([1 + r[0, 0] - r[1, 1] - r[2, 2], 1 - r[0, 0] + r[1, 1] - r[2, 2],
                        1 - r[0, 0] - r[1, 1] + r[2, 2], 1 + r[0, 0] + r[1, 1] + r[2, 2]])
    k = int(np.argmax(squares))
    q = np.empty(4)
    q[k] = np.sqrt(squares[k]) / 2.0
    off = {  # the other components from the off-diagonal sums and differences, each / (4 q[k])
        0: (r[1, 0] + r[0, 1], r[0, 2] + r[2, 0], r[2, 1] - r[1, 2]),
        1: (r[1, 0] + r[0, 1], r[2, 1] + r[1, 2], r[0, 2] - r[2, 0]),
        2: (r[0, 2] + r[2, 0], r[2, 1] + r[1, 2], r[1, 0] - r[0, 1]),
        3: (r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]),
    }[k]
    others = [i for i in range(4) if i != k]
    for index, value in zip(others, off):
        q[index] = value / (4.0 * q[k])
    if q[3] < 0:  # one sign for the same rotation
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


#: base_link -> radar (the sensor's own axes) per dataset format; see the module docstring
_RADAR_ROTATION = {"boreas": R_BODY_RADAR, "oxford": R_BODY_RADAR, "mulran": np.eye(3)}


def radar_mount(format_name: str) -> Transform | None:
    """``base_link -> radar`` for a dataset format, ``None`` for a format whose mount is unknown."""
    rotation = _RADAR_ROTATION.get(format_name)
    if rotation is None:
        return None
    return Transform(BASE_LINK, RADAR, (0.0, 0.0, 0.0), matrix_quaternion(rotation))


class OdomFrame:
    """The ``odom`` frame of one run: ``map -> odom`` is the vehicle's map pose at the start."""

    def __init__(self, origin: Pose2) -> None:
        self.origin = (float(origin[0]), float(origin[1]), float(origin[2]))

    @property
    def transform(self) -> Transform:
        """The static transform ``map -> odom``."""
        x, y, yaw = self.origin
        return Transform(MAP, ODOM, (x, y, 0.0), yaw_quaternion(yaw))

    def to_odom(self, pose: Pose2) -> Pose2:
        """A map pose of base_link as an odom pose."""
        return relative(self.origin, pose)

    def to_map(self, pose: Pose2) -> Pose2:
        """An odom pose of base_link as a map pose."""
        return compose(self.origin, pose)

    def to_map_arrays(
        self, x: ArrayLike, y: ArrayLike, yaw: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`to_map` for whole trajectories."""
        ox, oy, oyaw = self.origin
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        c, s = np.cos(oyaw), np.sin(oyaw)
        return ox + c * x - s * y, oy + s * x + c * y, wrap_angle(oyaw + np.asarray(yaw, np.float64))
