"""The IMU: the route's true yaw rate and body accelerations plus sensor errors.

Why these errors: the paper's filter takes the gyro's yaw rate through a
hand-tuned constant bias, so the simulator must have one (plus the slow random
walk that makes a constant bias imperfect); the accelerometer's bias and noise
are what make velocity from the IMU alone drift. Values are body frame (x
forward, y left), gravity removed from the horizontal axes, as
:class:`ImuSeries` defines; each dataset's writer puts gravity back where its
format keeps it (MulRan's raw z axis).
"""

from __future__ import annotations

import numpy as np

from ..datasets.base import ImuSeries
from .config import ImuConfig
from .route import Route


def imu_times(t0: float, t1: float, rate_hz: float) -> np.ndarray:
    """Sample times on the dataset's rate grid, rounded to whole microseconds
    (the resolution of the files) so that writing and reading loses nothing."""
    t = np.arange(np.ceil(t0 * rate_hz), np.floor(t1 * rate_hz) + 1) / rate_hz
    return np.round(t * 1e6) / 1e6


def simulate_imu(route: Route, rate_hz: float, cfg: ImuConfig, rng: np.random.Generator) -> ImuSeries:
    """IMU samples over the whole route at ``rate_hz``."""
    t = imu_times(route.t0, route.t1, rate_hz)
    wz = route.yaw_rate(t)
    ax, ay = route.body_acceleration(t)
    dt = 1.0 / rate_hz
    walk = np.cumsum(rng.normal(0.0, cfg.gyro_bias_walk * np.sqrt(dt), t.size))
    gyro = wz + cfg.gyro_bias + walk + rng.normal(0.0, cfg.gyro_noise, t.size)
    acc_x = ax + cfg.accel_bias[0] + rng.normal(0.0, cfg.accel_noise, t.size)
    acc_y = ay + cfg.accel_bias[1] + rng.normal(0.0, cfg.accel_noise, t.size)
    return ImuSeries(t, gyro, acc_x, acc_y)
