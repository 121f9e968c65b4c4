"""The filter's state layout and process model, in plain numpy arithmetic.

Why a module of its own: the same two formulas run in Python (the predicts
to radar measurements, the tests) and compiled inside the IMU-rate step
(:mod:`fdrio.fusion.kalman_step`), so they are written once, in the subset
of numpy that numba compiles, and without importing numba here. numba's
cache does not see edits to this file; the step checks itself against it
when it loads (:func:`fdrio.fusion.kalman_step.compile_step`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: state indices: body-frame velocities, yaw rate, accelerations, gyro bias (6-state filter only)
VX, VY, WZ, AX, AY, BIAS = range(6)


def transition_matrix(n: int, dt: float, wz: float) -> NDArray[np.float64]:
    """State transition over ``dt``: constant acceleration (``v += a dt``); a
    non-zero ``wz`` adds the rotating frame's ``-w x v`` coupling of the
    velocities, linearised at that yaw rate (``rotating_frame``)."""
    f = np.eye(n)
    f[VX, AX] = dt
    f[VY, AY] = dt
    f[VX, VY] = wz * dt
    f[VY, VX] = -wz * dt
    return f


def process_noise(q1: NDArray[np.float64], q2: NDArray[np.float64], q3: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    """Exact discrete process noise over ``dt`` from its coefficient matrices:
    ``Q1 dt + Q2 dt^2 + Q3 dt^3``."""
    return q1 * dt + q2 * (dt * dt) + q3 * (dt * dt * dt)
