"""The fusion step shared by ``fdrio run`` and the fusion service.

Why a class of its own: both callers must apply the same objects in the same
order (integrate the held velocity up to the event, then let the filter use
the measurement), or a streamed run would not reproduce an offline one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..config import FdrioConfig
from ..datasets.base import PoseSeries
from ..fusion.integrate import TrajectoryIntegrator
from ..fusion.kf import FusionFilter
from ..radar.odometry import RadarMeasurement
from .events import ImuEvent

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class FusedState:
    """The filter's estimate right after one event."""

    t: float
    state: NDArray[np.float64]
    pose: Pose
    source: str


class Fusion:
    """Kalman filter + SE(2) integrator, driven one event at a time.

    Between events the pose is integrated with the velocity the filter held
    after the previous event (zero-order hold), then the new measurement is
    applied. With ``kalman.enabled = False`` the IMU is ignored and the raw
    radar registrations are chained (the paper's "Radar Only" ablation).
    """

    def __init__(self, config: FdrioConfig, t0: float, pose0: Pose) -> None:
        self._config = config.kalman
        self._filter = FusionFilter(config.kalman, t0) if config.kalman.enabled else None
        self._integrator = TrajectoryIntegrator(t0, pose0)
        self._velocity = np.zeros(3)
        self._scan_t: list[float] = []
        self._scan_poses: list[Pose] = []

    def _state(self) -> NDArray[np.float64]:
        if self._filter is not None:
            return np.array(self._filter.state, dtype=np.float64)
        return np.concatenate([self._velocity, np.zeros(2)])

    def on_imu(self, event: ImuEvent) -> FusedState | None:
        """Apply one IMU sample; ``None`` when the IMU is not fused."""
        if self._filter is None or not self._config.use_imu:
            return None
        vx, vy, wz = self._filter.state[:3]
        pose = self._integrator.advance(event.t, float(vx), float(vy), float(wz))
        self._filter.process_imu(event.t, event.wz, event.ax, event.ay)
        return FusedState(event.t, self._state(), pose, "imu")

    def on_radar(self, t: float, measurement: RadarMeasurement | None) -> FusedState:
        """Apply the radar output of the scan stamped ``t`` (``None`` for the
        first scan, or one that could not be decoded or registered)."""
        if self._filter is None:
            if measurement is not None and measurement.accepted:
                self._velocity = np.array([measurement.vx, measurement.vy, measurement.wz])
            pose = self._integrator.advance(t, *map(float, self._velocity))
        else:
            vx, vy, wz = self._filter.state[:3]
            pose = self._integrator.advance(t, float(vx), float(vy), float(wz))
            if measurement is not None and measurement.accepted and self._config.use_radar:
                self._filter.process_radar(t, measurement.vx, measurement.vy, measurement.wz, measurement.quality)
        self._scan_t.append(t)
        self._scan_poses.append(pose)
        return FusedState(t, self._state(), pose, "radar")

    def trajectory(self) -> PoseSeries:
        """A pose at every event."""
        return self._integrator.poses()

    def scan_poses(self) -> PoseSeries:
        """Poses at the radar scan timestamps."""
        if not self._scan_poses:
            empty = np.zeros(0)
            return PoseSeries(empty, empty, empty, empty)
        x, y, yaw = (np.array(v) for v in zip(*self._scan_poses))
        return PoseSeries(np.array(self._scan_t), x, y, yaw)
