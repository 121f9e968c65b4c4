"""The radar's own turn over a pair, de-skewed and searched around the gyro's: a yaw the gyro bias does not touch.

Why: the default takes each pair's turn from the gyro and learns the gyro's
bias where the vehicle stands still. A drive that starts moving has no stop
to learn from, and until its first one every turn carries the whole unknown
bias (0.004 rad/s on the simulated gyro: 0.23 degrees a minute). The radar's
own rotation is free of that bias, but as scanned it carries another: the
sweep takes a quarter second, and objects seen early and late in it are
displaced in opposite senses along the direction of travel, which reads as
a turn of +0.03 to +0.05 degrees a pair on straight road (README, "Presets
and configuration"). Both scans de-skewed at the pair's velocity first, the
mean error falls to about 0.01 degrees a pair: a few 1e-4 rad/s, ten times
below the bias it must teach.

How: both scans are rendered unturned straight from their sweeps,
de-skewed at one velocity (the gyro-turned registration's translation and
the gyro's turn over the pair: see :class:`~fdrio.radar.odometry.RadarOdometry`
for why both at the same one), and the angle whose turned-back later image
correlates best is found around the gyro's turn: three trials
:data:`TRIAL_SPACING_DEG` apart and their parabola
(:meth:`~fdrio.radar.odometry.RadarFrontEnd.fine_vertex`). The gyro's turn is
off by its bias times a quarter second (0.06 degrees for 0.004 rad/s), inside
the trials, so neither the Fourier-Mellin step nor the coarse grid is needed;
where the top lies outside them, the whole angle search runs around the
gyro's turn (:meth:`~fdrio.radar.odometry.RadarFrontEnd.refine_angle`).

Why twice (``radar.own_yaw_centrings``): the correlation's top is not a parabola, and a parabola through
three trials centred off it places the vertex too near the centre trial. The
centre is the gyro's turn, so part of the very bias this yaw must teach
came back in it. Three more trials centred on the first vertex are nearly
symmetric about the top: on four simulated drives
(``benchmarks/own_yaw_error.py``, every pair) the mean error moved from
+0.32 to +0.17 and from +0.53 to +0.34e-3 rad/s under a +0.004 rad/s gyro
bias, from -0.07 to +0.03 under -0.0025, and not on the fourth (-0.77,
-0.78); a third parabola moved none by more than 0.03e-3 (README, "Presets").
Only the last parabola needs the full-size images: the first only has to
land near the top, so its trials run on the half-size search images
(``radar.rotation_search_downsample``) at a quarter of the cost, and the
full-size one centred there ends within a thousandth of a degree of where
it would from the true turn (``tests/test_radar_motion.py``).

Why over a span (``radar.own_yaw_span``): what leans a measured turn is
mostly fixed per registration, not per second (what the de-skew leaves of
the distortion, and the beam's arcs, whose bearings turn between the two
scans: README, "Presets"). Measured from the scan eight back, two seconds
at 4 Hz, the same lean is spread over eight times the time, and the pair
takes the gyro's rate corrected by what the radar and the gyro disagree by
over the span, which is the bias alone. The span's search starts from the
gyro's turn over it, off by eight times the pair's share of the bias, so
its first parabola often lands outside and the angle search runs around
the gyro's turn instead (:meth:`~fdrio.radar.odometry.RadarFrontEnd.refine_angle`).

Why each scan of a span at its own velocity (``radar.own_yaw_scan_velocities``):
a scan de-skewed at another velocity than it was swept at keeps a shear
that reads as a turn, and over two seconds a car speeding up at 2 m/s^2
changes its speed by 4 m/s. Both at the pair's velocity, the own yaw of a
simulated drive read 2.1e-3 rad/s too little over its pairs speeding up
and 1.7e-3 too much over those slowing down (0.04 between), while the bias
it must teach is 4e-3. The earlier scan is therefore de-skewed again at
the velocity a constant acceleration gives it (:func:`velocity_at_span_start`,
from the pair's velocity and the span's translation), and the bins read
+0.12, -0.11 and +0.06e-3 (README, "Presets").

Doppler: both scans carry their sensor's Doppler constant, which the
de-skew undoes with the motion (:mod:`fdrio.radar.motion`).

It costs several times a gyro-turned pair, so the pipeline asks for it only
where the filter can use it: before the first stop has taught the bias
(``KalmanConfig.radar_yaw_until_stop``); and it is measured only on every
``radar.own_yaw_every``-th pair and on straight road (``radar.own_yaw_max_rate``:
on a curve the radar trades turn for a shift along it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from ..config import RadarConfig
from ..datasets.base import RadarScan
from ..fusion.gyro import GyroIntegral
from ..geometry import turned
from .motion import Deskewer, SweepTiming, Velocity
from .odometry import PreparedScan, RadarFrontEnd, RadarMeasurement, unturned_shift


#: spacing of the three trials around the gyro's turn, degrees: the
#: correlation's top is about a degree wide, so a parabola through points a
#: quarter degree apart places it, and a gyro bias up to 0.017 rad/s (a
#: quarter degree in a 4 Hz pair) still falls between the outer two
TRIAL_SPACING_DEG = 0.25


#: a pair's own yaw with its span: (the span's first scan time, the gyro's
#: turn over the span, the pair's measurement with ``own_wz``)
OwnYawSpan = tuple[float, float, RadarMeasurement]


def own_yaw_wanted(config: RadarConfig, measurement: RadarMeasurement, index: int) -> bool:
    """Whether the pair of ``measurement`` (ending at scan ``index``) is one
    that measures the radar's own yaw: accepted, turned by the gyro, at every
    ``config.own_yaw_every``-th scan, and turning slower than
    ``config.own_yaw_max_rate`` (straight road)."""
    if not measurement.accepted or measurement.yaw_measured or index % config.own_yaw_every:
        return False
    return abs(measurement.registration.dyaw) < config.own_yaw_max_rate * (measurement.t - measurement.t_prev)


class DeskewedYaw:
    """Measures a pair's turn on de-skewed images, around a given turn."""

    def __init__(self, front_end: RadarFrontEnd) -> None:
        self.front_end = front_end
        config = front_end.config
        self._deskewer = Deskewer(config.image_size, front_end.resolution, config.turn_interpolation, config.doppler_beta)

    def _deskewed(self, scan: RadarScan, image: NDArray[np.float32], velocity: Velocity, spectrum: bool) -> PreparedScan:
        """``scan``'s cartesian ``image`` de-skewed at ``velocity``, without
        the search images; ``spectrum`` False for the later scan, which is
        only correlated turned."""
        deskewed = self._deskewer(image, SweepTiming.of_scan(scan), velocity)
        return self.front_end.prepare_image(
            deskewed, scan.timestamp, float(scan.azimuth_times[-1]), scan.source, rotation=False, spectrum=spectrum
        )

    def turn(self, earlier: RadarScan, later: RadarScan, velocity: Velocity, around: float, pair_dt: float | None = None) -> float:
        """The turn (rad, counter-clockwise) from ``earlier`` to ``later``,
        both de-skewed at the body ``velocity`` (vx, vy m/s, wz rad/s),
        searched around ``around`` (rad). Raises ValueError for a sweep
        without usable timing (the error names the scan).

        ``pair_dt``: ``velocity`` is the mean over the pair of that many
        seconds ending at ``later``, and ``earlier`` starts a longer span:
        ``earlier`` is then de-skewed at its own velocity instead
        (:func:`velocity_at_span_start`, from the span's translation at
        ``around`` on the images de-skewed at ``velocity``)."""
        image = self.front_end.cartesian(earlier)
        first = self._deskewed(earlier, image, velocity, spectrum=True)
        second = self.front_end.with_search_images(self._deskewed(later, self.front_end.cartesian(later), velocity, spectrum=False))
        span_dt = later.timestamp - earlier.timestamp
        if pair_dt is not None and span_dt > pair_dt > 0.0:  # the first rendering only gives the span's translation
            chord = unturned_shift(self.front_end.translation(first, second, around).shift, first.heading)
            resolution = self.front_end.resolution
            start = velocity_at_span_start(velocity, (chord[0] * resolution, chord[1] * resolution), around, span_dt, pair_dt)
            first = self._deskewed(earlier, image, start, spectrum=True)
        first = self.front_end.with_search_images(first)
        spacing, angle, inside = np.radians(TRIAL_SPACING_DEG), around, True
        centrings = self.front_end.config.own_yaw_centrings
        for k in range(centrings):  # each around the last vertex, all but the last at half size: the module's "Why twice"
            angle, inside = self.front_end.fine_vertex(first, second, angle, spacing, downsampled=k < centrings - 1)
            if not inside:
                break
        if not inside:
            angle, _ = self.front_end.refine_angle(first, second, around)
        return float(angle)

    def measure(
        self, measurement: RadarMeasurement, earlier: RadarScan, later: RadarScan, index: int, gyro: GyroIntegral | None = None
    ) -> RadarMeasurement:
        """``measurement``, a gyro-turned pair ending at ``later`` (the scan
        numbered ``index``; its turn is the gyro's), with the radar's own yaw
        rate beside it (``own_wz``) where the configuration asks for it
        (``radar.own_yaw_every``, ``radar.own_yaw_max_rate``); a rejected
        pair, one the radar rotated itself, or one not asked for, is returned
        as it is.

        ``earlier``: the pair's first scan, or with ``radar.own_yaw_span``
        above 1 the scan that many back (:func:`span_start`), with the
        ``gyro`` that turns from it to ``later``. The turn is
        measured over that span, de-skewed at the pair's velocity (both scans
        at one velocity: what leans a pair is the difference between the two
        scans' de-skew errors, see :class:`~fdrio.radar.odometry.RadarOdometry`),
        and the pair's rate is its gyro rate corrected by what the radar and
        the gyro disagree by over the span: the gyro's bias is all they
        disagree by, and the span's own turn, which the pair's need not share
        on a curving road, drops out. A span the gyro does not cover, or
        that turns faster than ``radar.own_yaw_max_rate``, is not measured."""
        config = self.front_end.config
        if not own_yaw_wanted(config, measurement, index):
            return measurement
        turn = measurement.registration.dyaw
        around: float | None = turn
        span_dt = measurement.t - measurement.t_prev
        if config.own_yaw_span > 1:
            around, span_dt = span_turn(config, measurement, earlier.timestamp, gyro), measurement.t - earlier.timestamp
        if around is None:
            return measurement
        pair_dt = measurement.t - measurement.t_prev if config.own_yaw_scan_velocities else None
        angle = self.turn(earlier, later, (measurement.vx, measurement.vy, around / span_dt), around, pair_dt)
        own_wz = turn / (measurement.t - measurement.t_prev) + (angle - around) / span_dt
        return dataclasses.replace(measurement, own_wz=own_wz)


def velocity_at_span_start(pair: Velocity, chord: tuple[float, float], turn: float, span_dt: float, pair_dt: float) -> Velocity:
    """The body velocity to de-skew a span's first scan at, when ``pair``
    (vx, vy m/s, wz rad/s) is the mean velocity over the last ``pair_dt``
    seconds of the span and ``chord`` (dx, dy m, in the first scan's frame)
    its translation over all ``span_dt`` seconds, turning by ``turn`` (rad).

    Under a constant acceleration a mean velocity is the velocity at the
    middle of its interval: the chord turned to the mid-span heading,
    divided by ``span_dt``, is the velocity ``span_dt / 2`` before the
    span's end, and ``pair`` the one ``pair_dt / 2`` before it. The
    velocity returned is the line through both, ``pair_dt / 2`` before the
    span's start: the later scan is de-skewed at ``pair``, and both then lag
    their scans by the same half pair, so what the acceleration makes of
    each scan's de-skew is the same in both and cancels in their correlation.
    The yaw rate stays the pair's."""
    mid_x, mid_y = turned(chord[0], chord[1], -0.5 * turn)
    mean = (mid_x / span_dt, mid_y / span_dt)
    lever = span_dt / (0.5 * (span_dt - pair_dt))
    return (pair[0] - lever * (pair[0] - mean[0]), pair[1] - lever * (pair[1] - mean[1]), pair[2])


def span_turn(config: RadarConfig, measurement: RadarMeasurement, start: float, gyro: GyroIntegral | None) -> float | None:
    """The gyro's turn (rad) from ``start`` (s, the span's first scan) to
    the end of the pair of ``measurement``, where the span may measure the
    radar's own yaw: None where the gyro does not cover it, or it turns
    faster than ``radar.own_yaw_max_rate`` (a curve: see ``own_yaw_wanted``)."""
    turn = gyro.turn(start, measurement.t) if gyro is not None else None
    if turn is None or abs(turn) >= config.own_yaw_max_rate * (measurement.t - start):
        return None
    return turn


def span_start(config: RadarConfig, index: int, partner: int) -> int | None:
    """The scan (by index, or sequence number in a stream) that the pair
    ending at scan ``index``, whose partner is ``partner``, measures the
    radar's own yaw from (``radar.own_yaw_span``): the partner for a span of
    one, else the scan that many back (None before the first)."""
    if config.own_yaw_span == 1:
        return partner
    start = index - config.own_yaw_span
    return start if start >= 0 else None
