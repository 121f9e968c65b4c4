"""IMU dead reckoning: the "sensor alone" yardstick.

What it is for: it shows what the IMU can do without the radar, so that the
gain of every radar method is measured against it (the paper's ablation row
"IMU + KF" answers the same question through the filter). No filter, no
radar: the heading is the integrated gyro minus its standstill bias, the
accelerometer (minus its standstill mean) is turned into the world frame by
that heading and integrated twice, from rest. That is the body-frame
velocity integrated with the frame's rotation accounted for, in the form
that needs no small-step assumption. Without ground truth for the start of
motion the drive must start at rest; a drive that does not will drift from
the first sample, which is what dead reckoning does.

The standstill is given by the caller (``fdrio compare`` passes the one the
radar baseline found) or else the first 1.5 s of IMU data
(:func:`fdrio.baselines.gyro.first_seconds`). Poses are reported at the scan
times, so that its scans-per-second figure reads like the radar methods'.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike

from ..datasets.base import ImuSeries, PoseSeries, SequenceReader
from ..geometry import interpolate_poses
from ..pipeline.offline import initial_pose
from .gyro import Standstill, cumulative_yaw, first_seconds, mean_over, running_integral, scans_and_imu
from .method import MethodResult

NAME = "IMU dead reckoning"


def dead_reckon(imu: ImuSeries, standstill: Standstill, start: tuple[float, float, float], t_out: ArrayLike) -> PoseSeries:
    """Poses at ``t_out`` from integrating ``imu`` from rest at ``start``
    (the pose at the first sample), with the biases of the standstill removed."""
    wz_bias, ax_bias, ay_bias = mean_over(imu, standstill)
    yaw = start[2] + cumulative_yaw(imu, wz_bias, imu.t)
    c, s = np.cos(yaw), np.sin(yaw)
    ax, ay = imu.ax - ax_bias, imu.ay - ay_bias
    vx, vy = running_integral(imu.t, c * ax - s * ay), running_integral(imu.t, s * ax + c * ay)
    x, y = start[0] + running_integral(imu.t, vx), start[1] + running_integral(imu.t, vy)
    t = np.asarray(t_out, dtype=np.float64)
    return PoseSeries(t, *interpolate_poses(imu.t, x, y, yaw, t))


def run_dead_reckoning(reader: SequenceReader, *, standstill: Standstill | None = None) -> MethodResult:
    """Dead reckoning over the radar span of one sequence, poses at the scan
    times; raises :class:`~fdrio.baselines.method.NotApplicable` without an IMU."""
    started = time.perf_counter()
    scans, imu = scans_and_imu(reader)
    start = initial_pose(reader.ground_truth(), float(imu.t[0]))
    tick = time.perf_counter()
    standstill = standstill or first_seconds(imu)
    poses = dead_reckon(imu, standstill, start, [t for t, _ in scans])
    integrate_s = time.perf_counter() - tick
    wz_bias, ax_bias, ay_bias = mean_over(imu, standstill)
    notes: dict[str, float | str] = {
        "gyro_bias_rad_s": wz_bias,
        "accel_bias_m_s2": f"{ax_bias:.4f}, {ay_bias:.4f}",
        "standstill_s": standstill.seconds,
        "standstill_source": standstill.source,
    }
    return MethodResult(NAME, poses, len(scans), time.perf_counter() - started, integrate_s, notes)
