"""SE(2) integration of the fused body velocities into poses.

Hold between events: zero-order hold. ``advance(t, v)`` moves the pose from the
previous event time to ``t`` with the constant body velocity ``v`` through the
SE(2) exponential (:func:`fdrio.geometry.integrate_body_velocity`), so a
constant velocity gives the exact arc whatever the event spacing. The caller
passes the filter's state *after the previous event* (its posterior then),
which is what the filter believed over the interval; a trapezoid would need the
next posterior, which would make the pose at ``t`` depend on the measurement at
``t`` in a way the streamed and offline runs could not share. At 100-200 Hz IMU
spacing the difference is below the filter's own noise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..datasets.base import PoseSeries
from ..geometry import integrate_body_velocity

Pose = tuple[float, float, float]


class TrajectoryIntegrator:
    """Chains (vx, vy, wz) held over each inter-event interval into poses."""

    def __init__(self, t0: float, pose: Pose) -> None:
        self._t = [float(t0)]
        self._poses: list[Pose] = [tuple(float(v) for v in pose)]  # type: ignore[misc]
        #: velocity held over the interval that ends at the same index of ``_t``
        self._velocities: list[Pose] = [(0.0, 0.0, 0.0)]

    @property
    def time(self) -> float:
        return self._t[-1]

    @property
    def pose(self) -> Pose:
        return self._poses[-1]

    def advance(self, t: float, vx: float, vy: float, wz: float) -> Pose:
        """Integrate the held velocity from the last event to ``t``; the pose
        at ``t``. An event at the same time as the last one adds no pose."""
        dt = float(t) - self._t[-1]
        if dt < 0.0:
            raise ValueError(f"cannot integrate backwards: t={t:.6f} s is before {self._t[-1]:.6f} s")
        if dt == 0.0:
            return self._poses[-1]
        pose = integrate_body_velocity(self._poses[-1], vx, vy, wz, dt)
        self._t.append(float(t))
        self._poses.append(pose)
        self._velocities.append((float(vx), float(vy), float(wz)))
        return pose

    def poses(self) -> PoseSeries:
        """The pose at every event time (and the start)."""
        x, y, yaw = (np.array(v, dtype=np.float64) for v in zip(*self._poses))
        return PoseSeries(np.array(self._t), x, y, yaw)

    def poses_at(self, times: ArrayLike) -> PoseSeries:
        """Poses at arbitrary times within the integrated span, exact under the
        same zero-order hold (not a chord between event poses)."""
        tq = np.asarray(times, dtype=np.float64).reshape(-1)
        t = np.array(self._t)
        if tq.size and (tq.min() < t[0] or tq.max() > t[-1]):
            raise ValueError(
                f"poses requested over [{tq.min():.6f}, {tq.max():.6f}] s, "
                f"outside the integrated span [{t[0]:.6f}, {t[-1]:.6f}] s"
            )
        out = np.empty((tq.size, 3))
        for k, tk in enumerate(tq):
            i = max(int(np.searchsorted(t, tk, side="right")) - 1, 0)
            if i == len(t) - 1:
                out[k] = self._poses[i]
                continue
            out[k] = integrate_body_velocity(self._poses[i], *self._velocities[i + 1], tk - t[i])
        return PoseSeries(tq, out[:, 0], out[:, 1], out[:, 2])
