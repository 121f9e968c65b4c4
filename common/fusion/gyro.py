"""The gyro's integrated turn between two instants: the rotation prior of a scan pair.

Why a class of its own: the radar registration takes each pair's rotation
from the IMU (``RadarConfig.gyro_prior``), both in ``fdrio run`` (all the IMU
known up front) and in the radar odometry service (samples arriving one by
one), and both must compute the same number. The yaw rate is taken as linear
between samples (the trapezoid rule), integrated exactly between any two
instants; no bias is removed: a few thousandths of a degree per pair, far
below what turns a 640 px image by a visible amount, and the radar's
translation is insensitive to it.

Coverage: a turn is only returned where no gap between consecutive samples
exceeds ``max_gap`` and neither instant lies more than ``max_gap`` beyond the
first or the last sample (there the rate is held: the IMU is clipped to the
radar span, as the paper does, so the first and the last scan of every run
lie up to one IMU period outside it; their pairs used to fall back to the
radar's rotation, and at the start of a run that one pair taught the filter's
gyro bias the radar's error); otherwise ``None``, and the registration falls
back to the radar's own rotation (an IMU that drops out must not stop the
odometry).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: longest gap between two IMU samples (s) that still counts as covered
#: (Boreas 200 Hz, MulRan 100 Hz: a handful of lost samples is fine)
DEFAULT_MAX_GAP_S = 0.05


class GyroIntegral:
    """Cumulative trapezoid integral of the yaw rate; samples may be appended."""

    def __init__(self, max_gap: float = DEFAULT_MAX_GAP_S) -> None:
        self.max_gap = max_gap
        self._t = np.zeros(0)
        self._wz = np.zeros(0)
        self._cumulative = np.zeros(0)

    @classmethod
    def of(cls, t: ArrayLike, wz: ArrayLike, max_gap: float = DEFAULT_MAX_GAP_S) -> "GyroIntegral":
        integral = cls(max_gap)
        integral.extend(t, wz)
        return integral

    def __len__(self) -> int:
        return int(self._t.size)

    @property
    def last_time(self) -> float:
        """Time of the newest sample (``-inf`` when there is none)."""
        return float(self._t[-1]) if self._t.size else float("-inf")

    def extend(self, t: ArrayLike, wz: ArrayLike) -> None:
        """Append samples in time order; older or repeated times are dropped
        (the IMU readers and the bus already reject disorder, this keeps the
        integral monotonic whatever arrives)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        wz = np.asarray(wz, dtype=np.float64).reshape(-1)
        if t.shape != wz.shape:
            raise ValueError(f"{t.size} IMU times but {wz.size} yaw rates")
        keep = np.isfinite(t) & np.isfinite(wz)
        t, wz = t[keep], wz[keep]
        if t.size == 0:
            return
        newest_before = np.maximum.accumulate(np.concatenate(([self.last_time], t)))[:-1]
        keep = t > newest_before
        t, wz = t[keep], wz[keep]
        if t.size == 0:
            return
        if self._t.size:
            start = self._cumulative[-1]
            steps = np.diff(np.concatenate((self._t[-1:], t))) * 0.5 * (np.concatenate((self._wz[-1:], wz[:-1])) + wz)
        else:
            start = 0.0
            steps = np.concatenate(([0.0], np.diff(t) * 0.5 * (wz[:-1] + wz[1:])))
        self._t = np.concatenate((self._t, t))
        self._wz = np.concatenate((self._wz, wz))
        self._cumulative = np.concatenate((self._cumulative, start + np.cumsum(steps)))

    def forget_before(self, t: float) -> None:
        """Drop samples no longer needed (keeps one before ``t``): a
        long-running service must not grow."""
        i = max(int(np.searchsorted(self._t, t, side="right")) - 1, 0)
        if i > 0:
            self._t, self._wz, self._cumulative = self._t[i:], self._wz[i:], self._cumulative[i:]

    def samples(self, t0: float, t1: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(t, wz) of the samples over ``[t0, t1]`` and one beyond each end:
        enough for another integral to give the same turns inside it."""
        i0 = max(int(np.searchsorted(self._t, t0, side="right")) - 1, 0)
        i1 = int(np.searchsorted(self._t, t1, side="left")) + 1
        return self._t[i0:i1].copy(), self._wz[i0:i1].copy()

    def covers(self, t0: float, t1: float) -> bool:
        """Whether the samples cover ``[t0, t1]``: no gap over ``max_gap``,
        and neither end more than ``max_gap`` beyond the samples."""
        if self._t.size < 2 or t0 < self._t[0] - self.max_gap or t1 > self._t[-1] + self.max_gap:
            return False
        i0 = max(int(np.searchsorted(self._t, t0, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(self._t, t1, side="left")), self._t.size - 1)
        return bool(np.max(np.diff(self._t[i0 : i1 + 1]), initial=0.0) <= self.max_gap)

    def _at(self, t: float) -> float:
        """The integral from the first sample to ``t`` (the rate held before the first and after the last)."""
        if t <= self._t[0]:
            return float(self._wz[0] * (t - self._t[0]))
        if t >= self._t[-1]:
            return float(self._cumulative[-1] + self._wz[-1] * (t - self._t[-1]))
        i = int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, self._t.size - 2))
        h = self._t[i + 1] - self._t[i]
        tau = t - self._t[i]
        slope = (self._wz[i + 1] - self._wz[i]) / h
        return float(self._cumulative[i] + self._wz[i] * tau + 0.5 * slope * tau * tau)

    def turn(self, t0: float, t1: float) -> float | None:
        """The integrated yaw (rad, counter-clockwise) from ``t0`` to ``t1``,
        or ``None`` where the samples do not cover the interval."""
        if not self.covers(t0, t1):
            return None
        return self._at(t1) - self._at(t0)

