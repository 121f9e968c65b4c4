"""The gyro as a user without a filter uses it: a bias from a standstill, then
the heading integrated.

Why the standstill comes from the data and never from ground truth: a user
starting the car calibrates the gyro while it stands; the ground truth is
what the result is scored against, so it cannot also tune it. Two sources
are offered: the span where the radar sees no motion at the start (the
baseline measures that itself, see :mod:`.gyro_radar`), and, for the IMU
alone, the first :data:`IMU_STANDSTILL_SECONDS` of data, which assumes that
the drive starts at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import FdrioConfig
from ..datasets.base import DatasetError, ImuSeries, SequenceReader
from ..pipeline.events import selected_scans
from .method import NotApplicable

FloatArray = NDArray[np.float64]

#: length of the assumed standstill when no radar tells where it ends, s
#: (the project's issue 7 calibrates the baseline over the first 1.5 s)
IMU_STANDSTILL_SECONDS = 1.5


@dataclass(frozen=True)
class Standstill:
    """A span [t0, t1] (s) during which the vehicle is taken to stand still,
    and how it was found ("radar", "first 1.5 s of IMU", "none")."""

    t0: float
    t1: float
    source: str

    @property
    def seconds(self) -> float:
        return self.t1 - self.t0


def first_seconds(imu: ImuSeries, seconds: float = IMU_STANDSTILL_SECONDS) -> Standstill:
    """The first ``seconds`` of IMU data, taken as a standstill."""
    if len(imu) == 0:
        raise ValueError("no IMU samples to calibrate the gyro on")
    t0 = float(imu.t[0])
    return Standstill(t0, t0 + seconds, f"first {seconds:g} s of IMU")


def mean_over(imu: ImuSeries, standstill: Standstill) -> tuple[float, float, float]:
    """Mean (wz, ax, ay) over the standstill: the gyro bias and the
    accelerometer biases; zeros when the span holds no sample (no standstill)."""
    window = imu.slice(standstill.t0, standstill.t1)
    if len(window) == 0:
        return (0.0, 0.0, 0.0)
    return (float(np.mean(window.wz)), float(np.mean(window.ax)), float(np.mean(window.ay)))


def running_integral(t: FloatArray, values: FloatArray) -> FloatArray:
    """Trapezoid integral of ``values`` over ``t`` from the first sample to each."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(t))))


def scans_and_imu(reader: SequenceReader) -> tuple[list[tuple[float, Path]], ImuSeries]:
    """The scans every method uses (all of them, in time order) and the IMU
    clipped to their span, as ``fdrio run`` clips it
    (:func:`fdrio.pipeline.events.clipped_imu`); raises
    :class:`~fdrio.baselines.method.NotApplicable` when there is no IMU,
    before any scan is opened."""
    imu = reader.imu()
    if imu is None or len(imu) < 2:
        raise NotApplicable(f"needs an IMU; {reader.format_name} sequence {reader.name} has none")
    scans = selected_scans(reader, FdrioConfig())
    if len(scans) < 2:
        raise DatasetError(f"{reader.root}: needs at least two readable radar scans, found {len(scans)}")
    imu = imu.slice(scans[0][0], scans[-1][0])
    if len(imu) < 2:
        raise NotApplicable(f"needs an IMU over the radar's span; {reader.name} has {len(imu)} sample(s) in it")
    return scans, imu


def cumulative_yaw(imu: ImuSeries, bias: float, t_query: ArrayLike) -> FloatArray:
    """The integral of ``wz - bias`` from the first IMU sample to each query
    time (trapezoid between samples, linear within one); queries outside the
    IMU span are clamped to its ends."""
    if len(imu) < 2:
        raise ValueError(f"the IMU has {len(imu)} sample(s); integrating the gyro needs at least 2")
    rate = imu.wz - bias
    yaw = running_integral(imu.t, rate)
    tq = np.clip(np.asarray(t_query, dtype=np.float64), imu.t[0], imu.t[-1])
    i = np.clip(np.searchsorted(imu.t, tq, side="right") - 1, 0, len(imu) - 2)
    dt = tq - imu.t[i]
    step = imu.t[i + 1] - imu.t[i]
    rate_at = rate[i] + (rate[i + 1] - rate[i]) * dt / step
    return yaw[i] + 0.5 * (rate[i] + rate_at) * dt


class GyroHeading:
    """The integrated gyro at fixed times (the scans'), for any bias.

    Why precomputed: the integral is linear in the bias, so one pass over the
    IMU serves every bias the caller tries (the baseline refines its bias
    while the standstill lasts) and every pair's turn costs two lookups.
    """

    def __init__(self, imu: ImuSeries, times: ArrayLike) -> None:
        t = np.asarray(times, dtype=np.float64)
        self._raw = cumulative_yaw(imu, 0.0, t)
        self._elapsed = np.clip(t, imu.t[0], imu.t[-1]) - imu.t[0]

    def yaw(self, bias: float) -> FloatArray:
        """Heading change from the first time to each time, with ``bias`` removed."""
        yaw = self._raw - bias * self._elapsed
        return yaw - yaw[0]

    def turn(self, earlier: int, later: int, bias: float) -> float:
        """Heading change between two of the times, by index, ``bias`` removed."""
        return float(self._raw[later] - self._raw[earlier] - bias * (self._elapsed[later] - self._elapsed[earlier]))
