"""Polar Navtech sweep -> square cartesian grayscale image.

Why this module follows pyboreas' ``radar_polar_to_cartesian`` to the letter:
the paper feeds the Boreas devkit's 640 px image (0.2384 m/px) into the phase
correlation, and every sign downstream (which way the scene moves when the car
drives forward, which way it turns) depends on this convention:

* image row 0 is the far +x (forward) edge, image column 0 the far -y (left)
  edge: up = forward, right = the radar's right;
* pixel centres sit at ``(k - (size - 1) / 2) * resolution`` (no pixel on the
  sensor itself for an even size);
* the azimuth runs clockwise from "up", as the sensor's encoder does;
* the range of bin ``i`` is ``i * range_resolution + range_offset`` (the
  dataset's offset; the devkit samples below the first bin at the first bin);
* each scan's own azimuths are used (they are not exactly uniform), with the
  crossover between the last and the first azimuth interpolated.

The geometry that does not change between scans (range and angle of every
pixel) is computed once; only the azimuth -> row lookup follows the scan, and
it is cached for scans that share the previous one's azimuths.

A sweep of uniform azimuths can also be rendered turned (see
:meth:`PolarToCartesian.__call__`): the turn is then a shift of the azimuth
rows, so the turned image costs what the plain one does and is read straight
from the sweep, with no second interpolation.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from ..datasets.base import RadarScan

FloatImage = NDArray[np.float32]
SourceImage = NDArray[np.float32] | NDArray[np.uint8]


def pixel_coordinates(size: int, resolution: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Metric (x forward, y right) of every pixel centre of the cartesian image,
    as pyboreas lays them out; two ``(size, size)`` arrays."""
    half = (size - 1) / 2.0 * resolution
    coords = np.linspace(-half, half, size)
    y_right, x_forward = np.meshgrid(coords, -coords)
    return x_forward, y_right


def azimuth_row_lookup(azimuths: NDArray[np.float64], angles: NDArray[np.float64], source: str = "") -> NDArray[np.float32]:
    """Fractional row of a crossover-padded polar array for every query angle.

    The padded array is ``[last row, rows 0..M-1, first row]``, so that angles
    between the last and the first azimuth interpolate across the crossover.
    ``azimuths`` may start anywhere and wrap through 2 pi once; they must
    increase (after unwrapping) and span less than a turn.
    """
    az = np.unwrap(np.asarray(azimuths, dtype=np.float64))
    if az.ndim != 1 or az.size < 2:
        raise ValueError(f"{source}: need at least two azimuths, got shape {np.shape(azimuths)}")
    if not np.all(np.diff(az) > 0) or az[-1] - az[0] >= 2.0 * np.pi:
        raise ValueError(f"{source}: azimuths must increase and span less than one turn")
    padded_az = np.concatenate(([az[-1] - 2.0 * np.pi], az, [az[0] + 2.0 * np.pi]))
    rel = np.mod(angles - az[0], 2.0 * np.pi) + az[0]
    # query angles below az[0] were moved up a turn; the ones between
    # az[-1] and az[0] + 2 pi fall in the crossover interval at the end
    return np.interp(rel, padded_az, np.arange(padded_az.size, dtype=np.float64)).astype(np.float32)


#: how far (rad) an azimuth step may be from a whole turn's ``2 pi / M`` for
#: the sweep to count as uniform: float rounding only (the real Oxford
#: azimuths, whole encoder counts, are within 1e-15)
UNIFORM_TOLERANCE = 1e-9


def uniform_sweep(azimuths: NDArray[np.float64]) -> bool:
    """Whether the azimuths step by exactly ``2 pi / M`` (``M`` of them) over
    a whole turn, up to :data:`UNIFORM_TOLERANCE`."""
    az = np.unwrap(np.asarray(azimuths, dtype=np.float64))
    if az.ndim != 1 or az.size < 2:
        return False
    return bool(np.all(np.abs(np.diff(az) - 2.0 * np.pi / az.size) <= UNIFORM_TOLERANCE))


#: the interpolation of the levels: (dtype of the warp's source, float levels per source unit)
LEVELS = {"float": (np.float32, 1.0 / 255.0), "8bit": (np.uint8, 1.0)}


class PolarToCartesian:
    """Resamples polar scans onto one fixed cartesian grid (bilinear, cv2.remap).

    ``levels``: "float" interpolates the levels / 255 in float, as the Boreas
    devkit does; "8bit" interpolates the 8-bit levels themselves and rounds
    to a level (cv2's fixed-point bilinear), then scales to 0..1. The source
    of the warp is then a quarter the size, which is what makes it faster:
    the warp reads it in no cache-friendly order.
    """

    def __init__(self, size: int, resolution: float, levels: str = "float") -> None:
        if size < 2 or resolution <= 0:
            raise ValueError(f"cartesian image needs size >= 2 and a positive resolution, got {size}, {resolution}")
        if levels not in LEVELS:
            raise ValueError(f"unknown cartesian levels {levels!r} (known: {', '.join(LEVELS)})")
        self._source_type, self._source_scale = LEVELS[levels]
        self.size = size
        self.resolution = resolution
        x, y = pixel_coordinates(size, resolution)
        self._range = np.hypot(x, y)
        self._angle = np.mod(np.arctan2(y, x), 2.0 * np.pi)  # clockwise from forward
        self._u_key: tuple[float, float] | None = None
        self._u: FloatImage | None = None
        self._v_key: bytes | None = None
        self._v: FloatImage | None = None
        #: whether the cached azimuths are uniform over a whole turn (see :meth:`turns`)
        self._v_uniform = False
        #: range bins any pixel reads (with the range map)
        self._bins_used = 0
        self._buffer: SourceImage | None = None
        self._v_turned: FloatImage | None = None

    @property
    def reach(self) -> float:
        """The range (m) of the farthest pixel centre: no bin beyond the first
        past it is read (a reader may leave the rest undecoded)."""
        return float(self._range.max())

    def _range_map(self, range_resolution: float, range_offset: float) -> FloatImage:
        key = (range_resolution, range_offset)
        if self._u_key != key:
            u = (self._range - range_offset) / range_resolution
            self._u = np.maximum(u, 0.0).astype(np.float32)
            self._bins_used = int(np.floor(self._u.max())) + 2
            self._u_key = key
        assert self._u is not None
        return self._u

    def _azimuth_map(self, azimuths: NDArray[np.float64], source: str) -> FloatImage:
        key = np.ascontiguousarray(azimuths, dtype=np.float64).tobytes()
        if self._v_key != key:
            self._v = azimuth_row_lookup(azimuths, self._angle, source)
            self._v_uniform = uniform_sweep(azimuths)
            self._v_key = key
        assert self._v is not None
        return self._v

    def turns(self, scan: RadarScan) -> bool:
        """Whether ``scan`` can be rendered turned (its azimuths are uniform
        over a whole turn, as a Navtech encoder gives them)."""
        self._azimuth_map(scan.azimuths, scan.source)
        return self._v_uniform

    def __call__(self, scan: RadarScan, heading: float = 0.0) -> FloatImage:
        """The scan's power (0..1) on the cartesian grid; zero beyond the last bin.

        ``heading`` (rad): the image turned counter-clockwise on screen by it
        about the sensor, as :func:`fdrio.radar.translation.turn_image` turns
        it, but read straight from the sweep: the pixel at clockwise angle
        ``a`` shows the azimuth ``a + heading``. With uniform azimuths that is
        the plain lookup shifted by ``heading / step`` rows: a whole number of
        rows taken by the order in which the rows are copied, and the
        fraction added to the lookup. Only for scans that :meth:`turns`.
        """
        if scan.power.ndim != 2 or scan.power.shape[0] != scan.azimuths.shape[0]:
            raise ValueError(f"{scan.source}: power of shape {scan.power.shape} does not match {scan.azimuths.shape[0]} azimuths")
        u = self._range_map(scan.range_resolution, scan.range_offset)
        v = self._azimuth_map(scan.azimuths, scan.source)
        rows = 0
        if heading != 0.0:
            if not self._v_uniform:
                raise ValueError(f"{scan.source}: a turned image needs azimuths uniform over a whole turn")
            shift = heading * scan.azimuths.shape[0] / (2.0 * np.pi)
            rows = int(np.floor(shift))
            if self._v_turned is None or self._v_turned.shape != v.shape:
                self._v_turned = np.empty_like(v)
            v = np.add(v, np.float32(shift - rows), out=self._v_turned)
        padded = self._padded(scan.power, self._bins_used, rows)
        image = cv2.remap(padded, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        if image.dtype == np.float32:
            return image
        return np.multiply(image, np.float32(1.0 / 255.0), dtype=np.float32)

    def _padded(self, power: NDArray[np.uint8], bins: int, rows: int = 0) -> SourceImage:
        """The power (0..1, or the 8-bit levels) of the bins the grid reaches, crossover-padded
        (``[last row, rows, first row, second row]``, the rows taken from
        ``rows`` on, circularly: a turn by whole rows), in a buffer kept
        between scans. The second row after the crossover is read only by a
        turned lookup, which adds up to one row to the plain one.

        Why: the image's corner lies at about half the sensor's range, so
        the bins beyond it (read by no pixel: bilinear reads bins floor(u)
        and floor(u) + 1) are not converted, and a fresh 5 MB float array
        per scan costs page faults; measured 1.8 -> 1.2 ms per Boreas scan,
        the same image to the bit."""
        n, used = power.shape[0], min(bins, power.shape[1])
        if self._buffer is None or self._buffer.shape != (n + 3, used):
            self._buffer = np.empty((n + 3, used), self._source_type)
        first = rows % n
        scale = self._source_type(self._source_scale)
        np.multiply(power[first:, :used], scale, out=self._buffer[1 : n + 1 - first], casting="unsafe")
        np.multiply(power[:first, :used], scale, out=self._buffer[n + 1 - first : n + 1], casting="unsafe")
        self._buffer[0] = self._buffer[n]
        self._buffer[n + 1 : n + 3] = self._buffer[1:3]
        return self._buffer
