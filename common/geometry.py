"""SE(2) helpers: composition, exact velocity integration, pose interpolation.

Why SE(2): the method estimates planar motion (vx, vy, wz); every pose in the
library is (x, y, yaw) in a world frame, counter-clockwise yaw. 4x4 matrices
appear only at the file-format edge (KITTI, Boreas benchmark).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap radians to [-pi, pi)."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def turned(x: float, y: float, angle: float) -> tuple[float, float]:
    """The 2-vector (x, y) turned counter-clockwise by ``angle`` (rad): a
    chord measured in one frame, seen from a frame turned by ``-angle``."""
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * y, s * x + c * y


def se2_matrix(x: float, y: float, yaw: float) -> FloatArray:
    """Homogeneous 3x3 matrix of a planar pose."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_from_matrix(m: FloatArray) -> tuple[float, float, float]:
    """(x, y, yaw) of a homogeneous 3x3 (or the planar part of a 4x4) matrix."""
    if m.shape == (4, 4):
        return float(m[0, 3]), float(m[1, 3]), float(np.arctan2(m[1, 0], m[0, 0]))
    return float(m[0, 2]), float(m[1, 2]), float(np.arctan2(m[1, 0], m[0, 0]))


def se3_from_se2(x: float, y: float, yaw: float) -> FloatArray:
    """4x4 matrix of a planar pose (z = 0, no roll or pitch)."""
    m = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    m[:2, :2] = [[c, -s], [s, c]]
    m[0, 3], m[1, 3] = x, y
    return m


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose a followed by the relative motion b (both (x, y, yaw)): a * b.
    Scalar ``math`` on purpose: the integrator calls this at every IMU
    sample, where numpy's per-call overhead is most of the cost."""
    ax, ay, ayaw = a
    bx, by, byaw = b
    c, s = math.cos(ayaw), math.sin(ayaw)
    yaw = (ayaw + byaw + math.pi) % (2.0 * math.pi) - math.pi
    return (ax + c * bx - s * by, ay + s * bx + c * by, yaw)


def relative(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """The motion from pose a to pose b, expressed in a's frame: inv(a) * b."""
    ax, ay, ayaw = a
    bx, by, byaw = b
    c, s = np.cos(ayaw), np.sin(ayaw)
    dx, dy = bx - ax, by - ay
    return (c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(byaw - ayaw)))


def integrate_body_velocity(
    pose: tuple[float, float, float], vx: float, vy: float, wz: float, dt: float
) -> tuple[float, float, float]:
    """Advance a pose by constant body-frame velocities over ``dt`` exactly
    (the SE(2) exponential), so the result does not depend on the step size."""
    theta = wz * dt
    if abs(theta) < 1e-9:
        a, b = 1.0 - theta * theta / 6.0, theta / 2.0
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta
    dx = (a * vx - b * vy) * dt
    dy = (b * vx + a * vy) * dt
    return compose(pose, (dx, dy, theta))


def interpolate_poses(
    t: FloatArray, x: FloatArray, y: FloatArray, yaw: FloatArray, t_query: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Poses at ``t_query``: linear in position, shortest-arc in yaw (the planar
    SLERP). Queries outside ``t`` are clamped to the end poses."""
    tq = np.asarray(t_query, dtype=np.float64)
    xq = np.interp(tq, t, x)
    yq = np.interp(tq, t, y)
    unwrapped = np.unwrap(yaw)
    yawq = wrap_angle(np.interp(tq, t, unwrapped))
    return xq, yq, yawq
