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

    Each event first lets the filter use its measurement, then integrates
    the pose from the previous event to this one with the filter's velocity:
    with ``kalman.integration = "hold"`` the velocity after the previous event
    over the whole interval (zero-order hold), with ``"trapezoid"`` the mean
    of the velocities after the previous and after this event. Both runners
    (``fdrio run`` and the fusion service) call these methods in the same
    order, so they integrate the same poses.

    An interval with no IMU sample in it (radar-only input, or the IMU
    dropped out) is integrated with the velocity after the radar update that
    ends it, whatever the integration mode: the radar measured exactly that
    interval, and holding the previous velocity would lag a whole scan.

    With ``kalman.enabled = False`` the IMU is ignored and the raw radar
    registrations are chained (the paper's "Radar Only" ablation).
    """

    def __init__(self, config: FdrioConfig, t0: float, pose0: Pose, *, history: bool = True) -> None:
        self._config = config.kalman
        self._filter = FusionFilter(config.kalman, t0) if config.kalman.enabled else None
        self._integrator = TrajectoryIntegrator(t0, pose0)
        #: keep every pose (``fdrio run``); False: only the last one, so a
        #: service that runs for hours keeps its memory flat
        self._history = history
        self._velocity = np.zeros(3)
        self._imu_since_radar = False
        self._scan_t: list[float] = []
        self._scan_poses: list[Pose] = []

    def resume(self, t: float, pose: Pose, state: NDArray[np.float64], covariance: NDArray[np.float64] | None = None,
               gyro_bias: float | None = None, gyro_bias_variance: float | None = None, bias_learned: bool = False,
               after_imu: bool = False) -> None:
        """Go on from an estimate published earlier (a restarted fusion
        service): the pose and the five filter states at time ``t``, their
        covariance, the gyro-bias estimate and its variance when given,
        whether a stop had taught the bias, and whether that event was an
        IMU sample (``after_imu``: the interval up to the next scan then
        holds the velocity after it, as the uninterrupted fusion's does;
        forgotten, a restart whose gap had lost the IMU up to the next scan
        integrated that gap with the scan's velocity: 2.8 and 3.2 m off in
        two kill test runs); whatever else the filter holds starts afresh."""
        self._integrator = TrajectoryIntegrator(t, pose)
        self._imu_since_radar = after_imu
        if self._filter is not None:
            self._filter.resume(t, state, covariance, gyro_bias, gyro_bias_variance, bias_learned)
        else:
            self._velocity = np.array(state[:3], dtype=np.float64)

    def _forget(self) -> None:
        """Without history, restart the integrator at its last pose."""
        if not self._history:
            self._integrator = TrajectoryIntegrator(self._integrator.time, self._integrator.pose)

    @property
    def filter(self) -> FusionFilter | None:
        """The Kalman filter (None for the radar-only chain)."""
        return self._filter

    def _state(self) -> NDArray[np.float64]:
        if self._filter is not None:
            return self._filter.state
        return np.concatenate([self._velocity, np.zeros(2)])

    def _advance(self, t: float, before: Pose, after: Pose) -> Pose:
        """Integrate from the last event to ``t`` with the velocities after the
        previous event (``before``) and after this one (``after``)."""
        if self._config.integration == "trapezoid":
            return self._integrator.advance(
                t, 0.5 * (before[0] + after[0]), 0.5 * (before[1] + after[1]), 0.5 * (before[2] + after[2])
            )
        return self._integrator.advance(t, *before)

    def on_imu(self, event: ImuEvent) -> FusedState | None:
        """Apply one IMU sample; ``None`` when the IMU is not fused."""
        if self._filter is None or not self._config.use_imu:
            return None
        before = self._filter.velocity
        self._filter.process_imu(event.t, event.wz, event.ax, event.ay)
        pose = self._advance(event.t, before, self._filter.velocity)
        self._imu_since_radar = True
        self._forget()
        return FusedState(event.t, self._state(), pose, "imu")

    def on_radar(self, t: float, measurement: RadarMeasurement | None) -> FusedState:
        """Apply the radar output of the scan stamped ``t`` (``None`` for the
        first scan, or one that could not be decoded or registered)."""
        usable = measurement is not None and measurement.accepted
        if self._filter is None:
            if usable:
                self._velocity = np.array([measurement.vx, measurement.vy, measurement.wz])
            pose = self._integrator.advance(t, *map(float, self._velocity))
        else:
            before = self._filter.velocity
            if usable and self._config.use_radar:
                self._filter.process_radar(
                    t, measurement.vx, measurement.vy, measurement.wz, measurement.quality,
                    yaw_measured=measurement.yaw_measured, pair_dt=measurement.t - measurement.t_prev, own_wz=measurement.own_wz,
                )
            after = self._filter.velocity
            # no IMU sample since the last scan: the interval is the one the
            # radar just measured, so its posterior velocity covers it
            pose = self._advance(t, after if usable and not self._imu_since_radar else before, after)
        self._imu_since_radar = False
        if self._history:
            self._scan_t.append(t)
            self._scan_poses.append(pose)
        self._forget()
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
