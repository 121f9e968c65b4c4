"""The filter's noise figures, measured on sequences with ground truth (``fdrio noise``).

Why measured: a Kalman filter weighs its sensors by the noise it is told, and
a hand-picked number (the radar yaw at 0.2 rad/s, 25 times its measured error)
silently decides who wins. Every noise default of the ``refined`` preset comes
from these measurements, made by a command anyone can rerun on their own data:

* radar: the error of each pair's velocity (registration / dt) against the
  ground truth's motion over the same pair, as a robust standard deviation
  (1.4826 x the median absolute deviation: a few failed pairs must not decide
  the noise of the good ones);
* IMU: the spread of the readings while the ground truth stands still, each
  stop's mean removed (that mean is the bias, not noise);
* the radar's own yaw (``KalmanConfig.radar_yaw_noise``): its rate over each
  span (:mod:`fdrio.radar.deskewed_yaw`) against the ground truth's over the
  same span, as a robust standard deviation, on every pair that measures it
  by the configuration's rules (:func:`fdrio.pipeline.own_yaw_throughout`);
* motion (process noise): the random-walk densities of the yaw rate and of
  the body accelerations along the ground truth, ``mean(dx^2) / dt`` of their
  increments at the ground truth's own rate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from ..datasets.base import ImuSeries, PoseSeries
from ..geometry import interpolate_poses, relative, wrap_angle
from ..radar.deskewed_yaw import OwnYawSpan
from ..radar.odometry import RadarMeasurement

#: ground-truth speed below which the vehicle counts as standing still, m/s
STILL_SPEED = 0.02
#: a stop must last this long to measure the IMU noise on it, s
MIN_STILL_S = 1.0
#: MAD -> standard deviation of a normal distribution
_MAD_TO_STD = 1.4826


@dataclass(frozen=True)
class NoiseFigures:
    """What one sequence says about the filter's noise settings (NaN: not measurable there)."""

    sequence: str
    #: radar velocity error, robust std of (vx, vy) in m/s and of wz in rad/s
    #: (wz only over the pairs whose rotation the radar measured)
    radar_std: tuple[float, float, float]
    radar_pairs: int
    #: IMU white noise at standstill: wz rad/s, ax and ay m/s^2
    imu_std: tuple[float, float, float]
    imu_samples: int
    #: random-walk densities along the ground truth: yaw rate (rad^2/s^3),
    #: body accelerations ax, ay (m^2/s^5)
    motion_density: tuple[float, float, float]
    #: the radar's own yaw rate over its spans, robust std (rad/s), and how many spans
    radar_yaw_std: float = float("nan")
    radar_yaw_spans: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def robust_std(values: NDArray[np.float64]) -> float:
    """1.4826 x the median absolute deviation (NaN for no values)."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan")
    return float(_MAD_TO_STD * np.median(np.abs(values - np.median(values))))


def radar_velocity_errors(measurements: list[RadarMeasurement], gt: PoseSeries) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Per accepted pair: (measured - true) of (vx, vy, wz), an (n, 3) array,
    and whether the radar measured the pair's rotation itself."""
    rows, measured = [], []
    for m in measurements:
        if not m.accepted or m.t <= m.t_prev:
            continue
        x, y, yaw = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, [m.t_prev, m.t])
        dx, dy, dyaw = relative((x[0], y[0], yaw[0]), (x[1], y[1], yaw[1]))
        dt = m.t - m.t_prev
        rows.append((m.vx - dx / dt, m.vy - dy / dt, m.wz - dyaw / dt))
        measured.append(m.yaw_measured)
    return np.array(rows).reshape(-1, 3), np.array(measured, dtype=bool)


def radar_yaw_errors(spans: list[OwnYawSpan], gt: PoseSeries) -> NDArray[np.float64]:
    """Per span (its first scan's time, the gyro's turn over it, the pair's
    measurement with ``own_wz``): the radar's own turn rate over the span
    less the ground truth's. The radar's turn is recovered from what the pair
    carries (``own_wz`` is the pair's gyro rate ``wz`` plus the radar's turn
    over the span less the gyro's, per second of it), so this is exactly what
    the filter's bias measurement ``wz - own_wz`` is off by, but for the
    gyro's own noise averaged over the span."""
    errors = []
    for start, gyro_turn, m in spans:
        span_dt = m.t - start
        _, _, yaw = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, [start, m.t])
        errors.append(float(m.own_wz) - m.wz + gyro_turn / span_dt - float(wrap_angle(yaw[1] - yaw[0])) / span_dt)
    return np.array(errors)


def _speed(gt: PoseSeries) -> NDArray[np.float64]:
    dt = np.diff(gt.t)
    return np.hypot(np.diff(gt.x), np.diff(gt.y)) / np.where(dt > 0, dt, np.inf)


def imu_standstill_noise(imu: ImuSeries, gt: PoseSeries) -> tuple[tuple[float, float, float], int]:
    """Std of (wz, ax, ay) over the stops of the ground truth, each stop's mean removed."""
    still_interval = _speed(gt) < STILL_SPEED
    # an IMU sample is still when the ground-truth interval around it is
    index = np.clip(np.searchsorted(gt.t, imu.t, side="right") - 1, 0, still_interval.size - 1)
    still = still_interval[index] & (imu.t >= gt.t[0]) & (imu.t <= gt.t[-1])
    residuals = []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], still.astype(np.int8), [0]))))
    for start, stop in zip(edges[::2], edges[1::2]):
        if imu.t[stop - 1] - imu.t[start] < MIN_STILL_S:
            continue
        block = np.column_stack((imu.wz[start:stop], imu.ax[start:stop], imu.ay[start:stop]))
        residuals.append(block - block.mean(axis=0))
    if not residuals:
        return (float("nan"),) * 3, 0
    stacked = np.vstack(residuals)
    return tuple(float(v) for v in stacked.std(axis=0)), int(stacked.shape[0])


def motion_densities(gt: PoseSeries) -> tuple[float, float, float]:
    """Random-walk densities of the yaw rate and the body accelerations along
    the ground truth (``mean(increment^2) / dt``)."""
    dt = np.diff(gt.t)
    ok = dt > 0
    t_mid = 0.5 * (gt.t[1:] + gt.t[:-1])[ok]
    dt = dt[ok]
    yaw_rate = wrap_angle(np.diff(gt.yaw))[ok] / dt
    heading = np.unwrap(gt.yaw)
    mid_heading = 0.5 * (heading[1:] + heading[:-1])[ok]
    vx_world, vy_world = np.diff(gt.x)[ok] / dt, np.diff(gt.y)[ok] / dt
    c, s = np.cos(mid_heading), np.sin(mid_heading)
    v_forward, v_left = c * vx_world + s * vy_world, -s * vx_world + c * vy_world
    step = np.diff(t_mid)
    if step.size < 2:
        return (float("nan"),) * 3
    accel_x, accel_y = np.diff(v_forward) / step, np.diff(v_left) / step
    step_a = 0.5 * (step[1:] + step[:-1])

    def density(values: NDArray[np.float64], spacing: NDArray[np.float64]) -> float:
        return float(np.mean(np.diff(values) ** 2 / spacing))

    return density(yaw_rate, step), density(accel_x, step_a), density(accel_y, step_a)


def measure_noise(sequence: str, measurements: list[RadarMeasurement], imu: ImuSeries | None, gt: PoseSeries,
                  own_yaw_spans: list[OwnYawSpan] | None = None) -> NoiseFigures:
    """All the figures of one sequence (the radar's own yaw from ``own_yaw_spans``, see :func:`radar_yaw_errors`)."""
    errors, measured = radar_velocity_errors(measurements, gt)
    radar = (robust_std(errors[:, 0]), robust_std(errors[:, 1]), robust_std(errors[measured, 2]))
    imu_std, n_imu = imu_standstill_noise(imu, gt) if imu is not None else ((float("nan"),) * 3, 0)
    own = radar_yaw_errors(own_yaw_spans or [], gt)
    return NoiseFigures(sequence, radar, int(errors.shape[0]), imu_std, n_imu, motion_densities(gt), robust_std(own), int(own.size))
