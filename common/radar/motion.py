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

Doppler: an FMCW radar reads a reflector it closes on at speed ``v`` as
``beta * v`` nearer than it is (``RadarScan.doppler_beta``: 0.049 s for the
Navtech sensors of Boreas and MulRan, 0.5 m at 10 m/s straight ahead, none
abeam). Between two scans at one speed that warp is the same in both sensor
frames, but the scene moved through it: on straight road it reads as a
turn that depends on where the reflectors stand. The raw image holds ``q``
at ``q - beta (v . u) u`` (``u`` the unit vector to ``q``), so the same
remap undoes both. Measured on a simulated drive rendered with and without
Doppler (``benchmarks/own_yaw_error.py --doppler-pairs``; README, "Presets
and configuration"): left in, the de-skewed yaw read 3.3e-4 rad/s lower on
the mean (+-1.0e-4); undone, the two renderings differ by 0.9e-4 (+-0.8e-4).

The pixel time map depends only on the scan's azimuths and azimuth times, so
it is cached for scans that share the previous one's (the simulator's and
Navtech's nominal sweeps do).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from ..datasets.base import RadarScan
from ..compiled import compile_cached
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
    #: the sensor's Doppler range shift per m/s of closing speed, s
    #: (``RadarScan.doppler_beta``): the de-skew undoes it with the motion
    doppler_beta: float = 0.0

    @staticmethod
    def of_scan(scan: RadarScan) -> "SweepTiming":
        """The timing of ``scan``; errors name the scan's file."""
        azimuths = np.asarray(scan.azimuths, dtype=np.float64)
        times = np.asarray(scan.azimuth_times, dtype=np.float64)
        if azimuths.shape != times.shape or azimuths.ndim != 1 or azimuths.size < 2:
            raise ValueError(f"{scan.source}: {azimuths.shape} azimuths but {times.shape} azimuth times")
        if not np.all(np.diff(times) >= 0):
            raise ValueError(f"{scan.source}: azimuth times go backwards")
        return SweepTiming(azimuths, times - scan.timestamp, float(scan.doppler_beta))

    def key(self) -> bytes:
        """Identity of the azimuth times, for caching the pixel time map."""
        return self.azimuths.tobytes() + self.offsets.tobytes()


def pixel_time_offsets(timing: SweepTiming, angles: NDArray[np.float64]) -> NDArray[np.float32]:
    """Observation time (relative to the scan timestamp) of each pixel angle
    (clockwise from forward), interpolated between the azimuths' times.

    The gap between the last and the first azimuth (the seam) takes the
    nearest end's time: the sweep really does jump there by a whole period."""
    az = np.unwrap(timing.azimuths)
    rel = np.mod(angles - az[0], 2.0 * np.pi) + az[0]
    return np.interp(rel, az, timing.offsets).astype(np.float32)


#: largest turn (rad) over a sweep's half for which :func:`_source_maps` takes
#: the pose from its power series: the terms it drops are below 3e-11
SERIES_TURN = 0.05


def _source_maps(
    tau: NDArray[np.float32], longest: float, x: NDArray[np.float32], y: NDArray[np.float32], vx: float, vy: float, wz: float,
    doppler_beta: float, resolution: float, centre: float, rows: NDArray[np.float32], cols: NDArray[np.float32],
) -> None:
    """For every pixel ``p = (x, y)`` (FLU metres, seen at time ``tau``), the
    raw image's (row, column) it takes: ``q = R(-theta) (p - t)`` with
    ``(t, theta)`` the sensor pose after ``tau`` seconds at the constant body
    velocity ``(vx, vy, wz)``, the arc, not the chord (exact for a constant
    velocity); then ``q`` moved towards the sensor by ``doppler_beta`` times
    the speed at which the sensor closes on it, where the sensor put it.
    ``longest``: the largest ``|tau|`` (the caller keeps it with ``tau``). One
    compiled pass over the image: numpy's array expressions cost about 6 ms
    an image. Where the sweep turns by under :data:`SERIES_TURN` (every
    straight or gently curving pair: 0.4 rad/s over a quarter-second sweep)
    the pose's sines and cosines come from their power series, 1.0 ms an
    image against 6.5 with ``math.cos`` and ``math.sin`` per pixel (the
    2-core EPYC, 2026-12-25), the same maps to 3e-5 px."""
    inverse_resolution = 1.0 / resolution
    series = abs(wz) * longest < SERIES_TURN
    inverse_rate = 1.0 / wz if abs(wz) >= 1e-9 else 0.0
    for i in range(tau.shape[0]):
        for j in range(tau.shape[1]):
            t = tau[i, j]
            theta = t * wz
            if series:  # cos, sin, sin(theta) / wz and (1 - cos(theta)) / wz to the theta^5 terms
                th2 = theta * theta
                c = 1.0 - th2 * (0.5 - th2 / 24.0)
                sine_ratio = 1.0 - th2 * (1.0 / 6.0 - th2 / 120.0)
                s = theta * sine_ratio
                a, b = t * sine_ratio, t * theta * (0.5 - th2 * (1.0 / 24.0 - th2 / 720.0))
                tx, ty = a * vx - b * vy, b * vx + a * vy
            else:
                c, s = math.cos(theta), math.sin(theta)
                if inverse_rate == 0.0:
                    tx, ty = t * vx, t * vy
                else:
                    a, b = s * inverse_rate, (1.0 - c) * inverse_rate  # sin(theta) / wz, (1 - cos(theta)) / wz
                    tx, ty = a * vx - b * vy, b * vx + a * vy
            px, py = x[i, j] - tx, y[i, j] - ty
            qx, qy = c * px + s * py, -s * px + c * py
            squared = qx * qx + qy * qy
            if doppler_beta != 0.0 and squared > 1e-6:
                shrink = 1.0 - doppler_beta * (vx * qx + vy * qy) / squared  # measured range = range - beta * closing speed
                qx, qy = qx * shrink, qy * shrink
            rows[i, j] = centre - qx * inverse_resolution
            cols[i, j] = centre - qy * inverse_resolution


@functools.cache
def source_maps() -> Callable[..., None]:
    """:func:`_source_maps` compiled (:func:`fdrio.compiled.compile_cached`),
    at the first de-skew: a process that never de-skews does not pay numba's import."""
    one = np.zeros((1, 1), np.float32)
    return compile_cached(_source_maps, "de-skew maps", one, 0.0, one, one, 1.0, 0.0, 0.1, 0.049, 0.1, 0.5, one.copy(), one.copy())


class Deskewer:
    """Re-renders cartesian images as seen from the mid-sweep pose."""

    def __init__(self, size: int, resolution: float, interpolation: str = "linear", doppler_beta: float | None = None) -> None:
        """``doppler_beta`` (s): undo this Doppler constant instead of the
        one each scan's timing carries (None: the scan's)."""
        if interpolation not in INTERPOLATION:
            raise ValueError(f"unknown interpolation {interpolation!r} (known: {', '.join(INTERPOLATION)})")
        self.size = size
        self._flags = INTERPOLATION[interpolation]
        self.resolution = resolution
        self.doppler_beta = doppler_beta
        x, y_right = pixel_coordinates(size, resolution)
        self._x = x.astype(np.float32)
        self._y = (-y_right).astype(np.float32)  # FLU: y left
        self._angle = np.mod(np.arctan2(y_right, x), 2.0 * np.pi)
        self._tau_key: bytes | None = None
        self._tau: NDArray[np.float32] | None = None
        self._longest_tau = 0.0  # the largest |tau|, kept with it for the maps' series test
        #: the last source maps and what they were made for (timing, velocity):
        #: both scans of a pair are de-skewed at one velocity, and on a nominal
        #: sweep they share the timing, so the second reuses the first's maps
        self._maps_key: tuple[bytes, tuple[float, float, float], float] | None = None
        self._maps: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None

    def _pixel_times(self, timing: SweepTiming) -> NDArray[np.float32]:
        key = timing.key()
        if self._tau_key != key:
            self._tau = pixel_time_offsets(timing, self._angle)
            self._longest_tau = float(np.abs(self._tau).max())
            self._tau_key = key
        assert self._tau is not None
        return self._tau

    def __call__(self, image: NDArray[np.float32], timing: SweepTiming, velocity: Velocity) -> NDArray[np.float32]:
        """``image`` de-skewed to the mid-sweep pose for a constant ``velocity``."""
        if image.shape != (self.size, self.size):
            raise ValueError(f"image of shape {image.shape}, expected {self.size} square")
        rows, cols = self._maps_for(timing, (float(velocity[0]), float(velocity[1]), float(velocity[2])))
        return cv2.remap(image, cols, rows, self._flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)

    def _maps_for(self, timing: SweepTiming, velocity: tuple[float, float, float]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """The (rows, columns) each pixel takes from the raw image (see :func:`_source_maps`)."""
        tau = self._pixel_times(timing)
        beta = float(timing.doppler_beta if self.doppler_beta is None else self.doppler_beta)
        key = (self._tau_key or b"", velocity, beta)
        if self._maps_key != key or self._maps is None:
            rows = np.empty((self.size, self.size), np.float32)
            cols = np.empty((self.size, self.size), np.float32)
            source_maps()(tau, self._longest_tau, self._x, self._y, *velocity, beta, float(self.resolution), (self.size - 1) / 2.0, rows, cols)
            self._maps, self._maps_key = (rows, cols), key
        return self._maps
