"""Motion-distortion compensation ("de-skew") of cartesian radar images.

Why: a spinning radar takes a quarter of a second per sweep, and the vehicle
moves meanwhile (2.5 m at 10 m/s). Each azimuth is seen from the pose of its
own time, so the image is not a snapshot. For registration the translation
error mostly cancels between consecutive scans, but the rotation does not:
objects on the right (seen early in the clockwise sweep) and on the left (seen
late) are displaced in opposite senses along the direction of travel, which
looks like a turn, and the refined angle search measures it as a yaw bias
that grows with speed.

How: every pixel of the image was observed at the time ``tau`` (relative to
the mid-sweep timestamp) of the azimuth it lies on. With a constant body
velocity ``(vx, vy, wz)`` the sensor pose at ``tau`` relative to the
mid-sweep pose is the SE(2) exponential of ``tau * (vx, vy, wz)``. A point
seen at ``q`` (sensor frame at ``tau``) is at ``p = R(wz tau) q + t(tau)`` in
the mid-sweep frame; the de-skewed image at ``p`` takes the raw image at
``q = R(-wz tau) (p - t(tau))``, one ``cv2.remap``. ``tau`` is taken at ``p``
instead of ``q``: the two differ by the azimuth change of the displacement
(centimetres outside the near-range mask), not worth a second pass.

The pixel time map depends only on the scan's azimuths and azimuth times, so
it is cached for scans that share the previous one's (the simulator's and
Navtech's nominal sweeps do).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ..datasets.base import RadarScan
from .polar import pixel_coordinates
from .translation import INTERPOLATION

Velocity = tuple[float, float, float]  # vx, vy (m/s, FLU), wz (rad/s, CCW)


@dataclass(frozen=True)
class SweepTiming:
    """When each azimuth of a sweep was seen, relative to the scan timestamp.

    Kept small (two vectors of the azimuth count) so that a prepared scan can
    carry it from a worker to the registration at no real cost."""

    azimuths: NDArray[np.float64]  # sensor angle, rad, clockwise from forward
    offsets: NDArray[np.float64]  # azimuth time - scan timestamp, seconds

    @staticmethod
    def of_scan(scan: RadarScan) -> "SweepTiming":
        """The timing of ``scan``; errors name the scan's file."""
        azimuths = np.asarray(scan.azimuths, dtype=np.float64)
        times = np.asarray(scan.azimuth_times, dtype=np.float64)
        if azimuths.shape != times.shape or azimuths.ndim != 1 or azimuths.size < 2:
            raise ValueError(f"{scan.source}: {azimuths.shape} azimuths but {times.shape} azimuth times")
        if not np.all(np.diff(times) >= 0):
            raise ValueError(f"{scan.source}: azimuth times go backwards")
        return SweepTiming(azimuths, times - scan.timestamp)

    def key(self) -> bytes:
        """Identity of the timing, for caching the pixel time map."""
        return self.azimuths.tobytes() + self.offsets.tobytes()


def pixel_time_offsets(timing: SweepTiming, angles: NDArray[np.float64]) -> NDArray[np.float32]:
    """Observation time (relative to the scan timestamp) of each pixel angle
    (clockwise from forward), interpolated between the azimuths' times.

    The gap between the last and the first azimuth (the seam) takes the
    nearest end's time: the sweep really does jump there by a whole period."""
    az = np.unwrap(timing.azimuths)
    rel = np.mod(angles - az[0], 2.0 * np.pi) + az[0]
    return np.interp(rel, az, timing.offsets).astype(np.float32)


def se2_exp(tau: NDArray[np.float32], velocity: Velocity) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Pose (x, y, yaw) after ``tau`` seconds at a constant body velocity,
    element-wise (the arc, not the chord: exact for constant velocity)."""
    vx, vy, wz = velocity
    theta = tau * np.float32(wz)
    if abs(wz) < 1e-9:
        return tau * np.float32(vx), tau * np.float32(vy), theta
    s, c = np.sin(theta), np.cos(theta)
    a = s / np.float32(wz)  # sin(theta) / wz
    b = (1.0 - c) / np.float32(wz)  # (1 - cos(theta)) / wz
    return a * np.float32(vx) - b * np.float32(vy), b * np.float32(vx) + a * np.float32(vy), theta


class Deskewer:
    """Re-renders cartesian images as seen from the mid-sweep pose."""

    def __init__(self, size: int, resolution: float, interpolation: str = "linear") -> None:
        if interpolation not in INTERPOLATION:
            raise ValueError(f"unknown interpolation {interpolation!r} (known: {', '.join(INTERPOLATION)})")
        self.size = size
        self._flags = INTERPOLATION[interpolation]
        self.resolution = resolution
        x, y_right = pixel_coordinates(size, resolution)
        self._x = x.astype(np.float32)
        self._y = (-y_right).astype(np.float32)  # FLU: y left
        self._angle = np.mod(np.arctan2(y_right, x), 2.0 * np.pi)
        self._tau_key: bytes | None = None
        self._tau: NDArray[np.float32] | None = None

    def _pixel_times(self, timing: SweepTiming) -> NDArray[np.float32]:
        key = timing.key()
        if self._tau_key != key:
            self._tau = pixel_time_offsets(timing, self._angle)
            self._tau_key = key
        assert self._tau is not None
        return self._tau

    def __call__(self, image: NDArray[np.float32], timing: SweepTiming, velocity: Velocity) -> NDArray[np.float32]:
        """``image`` de-skewed to the mid-sweep pose for a constant ``velocity``."""
        if image.shape != (self.size, self.size):
            raise ValueError(f"image of shape {image.shape}, expected {self.size} square")
        tau = self._pixel_times(timing)
        tx, ty, theta = se2_exp(tau, velocity)
        c, s = np.cos(theta), np.sin(theta)
        px, py = self._x - tx, self._y - ty
        qx, qy = c * px + s * py, -s * px + c * py  # R(-theta) (p - t)
        centre = np.float32((self.size - 1) / 2.0)
        rows = centre - qx / np.float32(self.resolution)
        cols = centre - qy / np.float32(self.resolution)
        return cv2.remap(image, cols, rows, self._flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
