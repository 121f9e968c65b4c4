"""Radar odometry front end: prepared scans, pair registration, velocities.

Why split ``prepare`` from ``register``: everything that depends on one scan
only (polar -> cartesian, the windowed FFT, the rotation signature) is done
once per scan, statelessly, so worker processes can do it in parallel and the
result is reused for both pairs the scan belongs to. ``register`` does what
needs both scans: the rotation, turning the later image back, and the
translation correlation(s).

The paper's configuration (the :class:`~fdrio.config.RadarConfig` defaults) is
reproduced exactly; :func:`refined_radar_config` switches on the fixes for the
small-angle trap and the sub-pixel refinements measured in the tests.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ..config import RadarConfig
from ..datasets.base import RadarScan
from .phasecorr import Peak, disc_window, hann_window, parabola_vertex
from .polar import PolarToCartesian
from .rotation import RotationEstimator
from .motion import Deskewer, SweepTiming, Velocity
from .translation import TranslationEstimator, turn_image

#: width (px) of the raised-cosine edges of the "disc" window and near mask
WINDOW_TAPER_PX = 16.0
#: a pair's turn left after the two images' headings (rad) below which the
#: later image is not turned: float rounding of the headings' sum
TURN_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PreparedScan:
    """One scan's reusable work; picklable (made in workers, used elsewhere)."""

    timestamp: float  # RadarScan.timestamp (middle azimuth)
    end_time: float  # time of the last azimuth: when the sweep is complete
    source: str
    image: NDArray[np.float32]  # cartesian power image (no window)
    #: rfft2 of the windowed image; None for an image that is only ever
    #: turned before it is correlated (:meth:`RadarFrontEnd.prepare_image`)
    spectrum: NDArray[np.complex64] | None
    #: rotation signature (see RotationEstimator); None when the scan was
    #: prepared for gyro-prior pairs only (made on demand if a pair needs it)
    signature: NDArray[np.complex64] | None
    #: downsampled image and its windowed spectrum for the coarse angle
    #: search (None when that search runs on the full images)
    search_image: NDArray[np.float32] | None = None
    search_spectrum: NDArray[np.complex64] | None = None
    #: when each azimuth was seen (only kept when motion compensation is on)
    timing: SweepTiming | None = None
    #: how far (rad) the image is turned counter-clockwise on screen from the
    #: scan as the sensor saw it (see :meth:`RadarFrontEnd.prepare`)
    heading: float = 0.0

    def windowed_spectrum(self) -> NDArray[np.complex64]:
        """:attr:`spectrum`; a ValueError naming the scan where it was prepared without one."""
        if self.spectrum is None:
            raise ValueError(f"{self.source}: prepared without its spectrum, as the later image of a pair only")
        return self.spectrum


@dataclass(frozen=True)
class Registration:
    """Motion of the sensor from the earlier scan A to the later B, in A's frame.

    ``quality`` is the height of the translation phase-correlation peak,
    normalised so that two images equal up to a shift give 1 and unrelated
    images give about 0 (higher = better); ``rotation_quality`` the same for
    the Fourier-Mellin angle peak.
    """

    dx: float  # metres, forward
    dy: float  # metres, left
    dyaw: float  # radians, counter-clockwise positive
    quality: float
    rotation_quality: float = 0.0
    #: where ``dyaw`` came from: "radar" (measured from the images) or
    #: "gyro" (the IMU's turn, the rotation prior; the radar did not measure it)
    rotation_source: str = "radar"


@dataclass(frozen=True)
class RadarMeasurement:
    """What the Kalman filter consumes: body-frame (FLU) velocities."""

    t: float  # later scan's timestamp
    t_prev: float  # earlier scan's timestamp
    vx: float
    vy: float
    wz: float
    quality: float
    registration: Registration
    accepted: bool  # False when min_quality rejects it: the filter skips it
    #: the radar's own yaw rate (rad/s), de-skewed, measured beside a
    #: gyro-turned pair where the filter wants it (:mod:`fdrio.radar.deskewed_yaw`);
    #: None where it was not measured
    own_wz: float | None = None

    @property
    def yaw_measured(self) -> bool:
        """Whether ``wz`` is the radar's own measurement (False: it is the
        gyro's turn, which the filter must not count twice)."""
        return self.registration.rotation_source == "radar"


def three_trial_vertex(left: float, middle: float, right: float) -> tuple[float, bool]:
    """The vertex of the parabola through three equally spaced trials'
    heights, in trial steps from the middle one, and whether it lies inside
    them (False: the best trial's offset instead; the top is farther out)."""
    if left - 2.0 * middle + right < 0.0:
        offset = parabola_vertex(left, middle, right, limit=1.0)
        return offset, abs(offset) < 1.0
    return float(np.argmax([left, middle, right]) - 1), False


def refined_radar_config(base: RadarConfig | None = None) -> RadarConfig:
    """The paper's configuration with the fixes that make small rotations and
    sub-pixel shifts measurable on real scans switched on (see the tests and
    the report for their figures)."""
    return dataclasses.replace(
        base or RadarConfig(),
        window="disc",
        near_range_mask=10.0,
        rotation_angular_cutoff=0.1,
        rotation_whitening=0.0,
        rotation_correlation="radial_sum",
        rotation_refinement="translation_peak",
        rotation_search_step=0.5,
        rotation_search_downsample=2,
        correlation_lowpass=0.15,
        peak_refinement="gaussian",
        turn_interpolation="cubic",
    )


def build_window(config: RadarConfig, size: int, resolution: float) -> NDArray[np.float32] | None:
    """The apodisation window times the near-range mask (None: neither)."""
    inner = config.near_range_mask / resolution
    if config.window == "disc":
        return disc_window(size, inner - WINDOW_TAPER_PX if inner > 0 else -WINDOW_TAPER_PX, size / 2.0 - 1.0, WINDOW_TAPER_PX)
    mask = disc_window(size, inner - 1.0, 2.0 * size, 1.0) if inner > 0 else None
    if config.window == "hann":
        return hann_window(size) if mask is None else hann_window(size) * mask
    return mask


class RadarFrontEnd:
    """Stateless scan preparation and pair registration for one image geometry."""

    def __init__(self, config: RadarConfig, resolution: float) -> None:
        if resolution <= 0:
            raise ValueError(f"cartesian resolution must be positive, got {resolution}")
        self.config = config
        self.resolution = resolution
        size = config.image_size
        self._to_cartesian = PolarToCartesian(size, resolution, config.cartesian_levels)
        self._translation = TranslationEstimator(
            size,
            build_window(config, size, resolution),
            lowpass=config.correlation_lowpass,
            peak_refinement=config.peak_refinement,
            fft_threads=config.fft_threads,
        )
        factor = config.rotation_search_downsample
        self._search: TranslationEstimator | None = None
        if config.rotation_refinement == "translation_peak" and factor > 1:
            small = size // factor
            self._search = TranslationEstimator(
                small, build_window(config, small, resolution * factor), lowpass=config.correlation_lowpass, fft_threads=config.fft_threads
            )
        self._rotation = RotationEstimator(
            size,
            high_pass=config.high_pass,
            angular_upsample=config.angular_upsample,
            angular_cutoff=config.rotation_angular_cutoff,
            whitening=config.rotation_whitening,
            correlation=config.rotation_correlation,
            peak_refinement=config.peak_refinement,
            fft_threads=config.fft_threads,
        )

    @property
    def reach(self) -> float:
        """The farthest range (m) the cartesian image reads (see
        :attr:`PolarToCartesian.reach`): decode scans out to it, no farther."""
        return self._to_cartesian.reach

    def cartesian(self, scan: RadarScan, heading: float = 0.0) -> NDArray[np.float32]:
        """The scan's cartesian image (no window), turned by ``heading`` (see
        :meth:`prepare`; only for a sweep of uniform azimuths)."""
        return self._to_cartesian(scan, heading)

    def prepare(self, scan: RadarScan, rotation: bool = True, heading: float = 0.0) -> PreparedScan:
        """Per-scan work: cartesian image, its windowed FFT, and (unless
        ``rotation`` is False: every pair of the scan has a gyro prior) what
        the radar's own rotation step needs; plus the sweep timing, which
        motion compensation needs.

        ``heading`` (rad): render the image turned counter-clockwise on
        screen by it, straight from the sweep (see
        :class:`~fdrio.radar.polar.PolarToCartesian`). Why: a scan rendered at
        its heading in a chain of gyro turns needs no turning when it is
        registered, as the later scan of one pair or the earlier of the next
        (:meth:`register`). A sweep whose azimuths are not uniform is rendered
        unturned; the prepared scan's ``heading`` says which it got.
        """
        timing = SweepTiming.of_scan(scan) if self.config.motion_compensation else None
        if heading != 0.0 and (timing is not None or not self._to_cartesian.turns(scan)):
            heading = 0.0  # de-skewing works on the unturned image
        image = self._to_cartesian(scan, heading)
        return self.prepare_image(image, scan.timestamp, float(scan.azimuth_times[-1]), scan.source, timing, rotation, heading)

    def prepare_image(
        self,
        image: NDArray[np.float32],
        timestamp: float,
        end_time: float,
        source: str = "",
        timing: SweepTiming | None = None,
        rotation: bool = True,
        heading: float = 0.0,
        spectrum: bool = True,
    ) -> PreparedScan:
        """As :meth:`prepare` for a ready cartesian image (synthetic tests,
        plots, de-skewed images), turned by ``heading`` already.
        ``spectrum`` False (only with ``rotation`` False): no spectrum, for
        the later image of a pair that is only ever correlated turned
        (:meth:`fine_vertex`): its own would go unused."""
        if image.shape != (self.config.image_size, self.config.image_size):
            raise ValueError(f"{source}: image of shape {image.shape}, expected {self.config.image_size} square")
        if rotation and not spectrum:
            raise ValueError("the rotation signature is made from the spectrum")
        image = np.ascontiguousarray(image, dtype=np.float32)
        windowed = self._translation.spectrum(image) if spectrum else None
        prepared = PreparedScan(timestamp, end_time, source, image, windowed, None, timing=timing, heading=heading)
        return self._with_rotation_parts(prepared) if rotation else prepared

    def _with_rotation_parts(self, prepared: PreparedScan) -> PreparedScan:
        """``prepared`` with the rotation signature and the downsampled search
        images (when configured) that the radar's rotation step needs."""
        if prepared.signature is not None:
            return prepared
        return dataclasses.replace(self.with_search_images(prepared), signature=self._rotation.signature(prepared.windowed_spectrum()))

    def with_search_images(self, prepared: PreparedScan) -> PreparedScan:
        """``prepared`` with the downsampled image and spectrum of the angle
        search (:meth:`refine_angle`), when one is configured; the
        Fourier-Mellin signature is not made (a search centred on a known
        turn does not need it)."""
        if self._search is None or prepared.search_image is not None:
            return prepared
        small = cv2.resize(prepared.image, (self._search.size, self._search.size), interpolation=cv2.INTER_AREA)
        # a scan prepared without its spectrum is only ever turned, at both sizes: its small one would go unused
        spectrum = self._search.spectrum(small) if prepared.spectrum is not None else None
        return dataclasses.replace(prepared, search_image=small, search_spectrum=spectrum)

    def _full_trial(self, earlier: PreparedScan, later: PreparedScan, angle: float, refinement: str = "none") -> Peak:
        if abs(angle) < TURN_TOLERANCE and later.spectrum is not None:  # rendered at the headings the pair needs: its spectrum is ready
            return self._translation.correlate_spectra(earlier.windowed_spectrum(), later.spectrum, refinement=refinement)
        turned = turn_image(later.image, angle, self.config.turn_interpolation)
        return self._translation.correlate(earlier.windowed_spectrum(), turned, refinement=refinement)

    def _search_height(self, earlier: PreparedScan, later: PreparedScan, angle: float) -> float:
        """The translation peak height with the later image turned back by
        ``angle``, on the downsampled search images when there are any."""
        if self._search is None or earlier.search_spectrum is None or later.search_image is None:
            return self._full_trial(earlier, later, angle).height
        turned = turn_image(later.search_image, angle, self.config.turn_interpolation)
        return self._search.correlate(earlier.search_spectrum, turned, refinement="none").height

    def refine_angle(self, earlier: PreparedScan, later: PreparedScan, coarse: float) -> tuple[float, Peak]:
        """The angle near ``coarse`` whose turned-back later image correlates
        best with the earlier one, and the translation peak at that angle.

        A grid over +-span at ``step`` (on the downsampled images when
        configured: the peak height is a broad, smooth function of the angle,
        about a degree wide on real scans, so a quarter of the pixels find its
        top to a fraction of a step) and a parabola through its best point and
        neighbours; then three full-size trials at step / 4 around that
        vertex and their parabola place the angle. The full-size stage is what
        keeps the accuracy: the downsampled grid alone is off by 0.1-0.2
        degrees on the real Oxford pairs.

        The translation peak at the final angle is interpolated (quadratic)
        from the three full-size trials' sub-pixel peaks, which move smoothly
        with the angle: measured within 0.002 px of a fresh correlation at that
        angle on the synthetic and real test pairs, for the cost of none. When
        the three peaks do not agree to a pixel the fresh correlation is made.
        """
        step = np.radians(self.config.rotation_search_step)
        k = int(round(self.config.rotation_search_span / self.config.rotation_search_step))
        angles = coarse + step * np.arange(-k, k + 1)
        heights = [self._search_height(earlier, later, a) for a in angles]
        j = int(np.clip(np.argmax(heights), 1, 2 * k - 1))
        centre = float(angles[j] + step * parabola_vertex(*heights[j - 1 : j + 2]))
        angle, peak, _ = self.fine_angle(earlier, later, centre, step / 4.0)
        return angle, peak

    def fine_angle(self, earlier: PreparedScan, later: PreparedScan, centre: float, fine: float) -> tuple[float, Peak, bool]:
        """Three full-size trials at ``centre`` and ``fine`` (rad) either side,
        and their parabola's vertex: (angle, translation peak there, whether
        the vertex lies inside the trials; False: the best of the three, the
        top is farther out). See :meth:`refine_angle` for the peak."""
        refinement = self.config.peak_refinement
        trials = [self._full_trial(earlier, later, centre + o, refinement) for o in (-fine, 0.0, fine)]
        offset, inside = three_trial_vertex(*(t.height for t in trials))
        angle = centre + fine * offset
        shifts = np.array([t.shift for t in trials])
        if np.ptp(shifts, axis=0).max() > 1.0:
            return angle, self._full_trial(earlier, later, angle, refinement), inside
        weights = np.array([offset * (offset - 1.0) / 2.0, 1.0 - offset * offset, offset * (offset + 1.0) / 2.0])
        height = float(weights @ [t.height for t in trials])
        return angle, Peak(tuple(float(v) for v in weights @ shifts), height), inside

    def fine_vertex(self, earlier: PreparedScan, later: PreparedScan, centre: float, fine: float, downsampled: bool = False) -> tuple[float, bool]:
        """The angle of :meth:`fine_angle` and whether it lies inside the
        trials, without the peak there (a caller that wants only the angle
        saves the fresh correlation :meth:`fine_angle` makes when the three
        peaks disagree). ``downsampled``: the trials run on the search images
        (:meth:`with_search_images`; the full ones when none are configured),
        a quarter of the cost, for a start that a full-size parabola then
        refines. ``later`` needs no spectrum (:meth:`prepare_image`)."""
        if downsampled:
            heights = [self._search_height(earlier, later, centre + o) for o in (-fine, 0.0, fine)]
        else:
            heights = [self._full_trial(earlier, later, centre + o).height for o in (-fine, 0.0, fine)]
        offset, inside = three_trial_vertex(*heights)
        return centre + fine * offset, inside

    def _rotation_and_peak(self, earlier: PreparedScan, later: PreparedScan) -> tuple[float, float, Peak | None]:
        """(angle, Fourier-Mellin peak height, the translation peak at the angle
        when the angle search already made it, else None)."""
        earlier, later = self._with_rotation_parts(earlier), self._with_rotation_parts(later)
        angle, quality = self._rotation.estimate(earlier.signature, later.signature)
        if self.config.rotation_refinement != "translation_peak":
            return angle, quality, None
        angle, peak = self.refine_angle(earlier, later, angle)
        return angle, quality, peak

    def rotation(self, earlier: PreparedScan, later: PreparedScan) -> tuple[float, float]:
        """The rotation step: (angle in radians, CCW positive; Fourier-Mellin
        peak height), refined by the angle search when configured."""
        angle, quality, _ = self._rotation_and_peak(earlier, later)
        return angle, quality

    def translation(self, earlier: PreparedScan, later: PreparedScan, angle: float) -> Peak:
        """The translation step: the later image turned back by ``angle`` and
        phase correlated; shift (rows, columns) in pixels and peak height.
        (:meth:`register` skips it when the angle search has made the peak.)"""
        return self._full_trial(earlier, later, angle, self.config.peak_refinement)

    def register(self, earlier: PreparedScan, later: PreparedScan, turn: float | None = None) -> Registration:
        """Sensor motion from ``earlier`` to ``later`` in the earlier frame (FLU).

        ``turn``: the gyro's integrated turn over the pair (rad), or None.
        With ``gyro_prior`` on and a turn given, the later image is turned back
        by it and only the translation is correlated; otherwise the radar's
        own rotation step runs.

        The images may be rendered turned (their ``heading``): the steps then
        work on the turn left between the two renderings (none, for a later
        scan rendered at the earlier's heading plus the gyro's turn), and the
        shift, measured in the earlier image as rendered, is turned back into
        the earlier scan's frame."""
        source = "radar"
        offset = later.heading - earlier.heading
        if turn is not None and self.config.gyro_prior:
            angle, rotation_quality, source = float(turn), 0.0, "gyro"
            peak = self.translation(earlier, later, angle - offset)
        else:
            residual, rotation_quality, found = self._rotation_and_peak(earlier, later)
            angle = residual + offset
            peak = found if found is not None else self.translation(earlier, later, residual)
        rows, cols = unturned_shift(peak.shift, earlier.heading)
        return Registration(rows * self.resolution, cols * self.resolution, angle, peak.height, rotation_quality, source)


def unturned_shift(shift: tuple[float, ...], heading: float) -> tuple[float, float]:
    """A (rows, columns) shift measured between images turned counter-clockwise
    on screen by ``heading``, in the unturned images' pixels. Rows point
    down and columns right, so the screen's counter-clockwise turn of a
    (row, column) vector is the usual rotation matrix; this undoes it."""
    if heading == 0.0:
        return float(shift[0]), float(shift[1])
    c, s = np.cos(heading), np.sin(heading)
    rows, cols = shift
    return float(c * rows + s * cols), float(-s * rows + c * cols)


def measurement(earlier: PreparedScan, later: PreparedScan, registration: Registration, min_quality: float) -> RadarMeasurement:
    """Velocities of a registration over the time between the two scans."""
    dt = later.timestamp - earlier.timestamp
    if dt <= 0:
        raise ValueError(f"{later.source}: scan time {later.timestamp:.6f} s does not come after {earlier.source} ({earlier.timestamp:.6f} s)")
    r = registration
    return RadarMeasurement(later.timestamp, earlier.timestamp, r.dx / dt, r.dy / dt, r.dyaw / dt, r.quality, r, r.quality >= min_quality)


class RadarOdometry:
    """Keeps the previous prepared scan and turns each new one into a measurement.

    Every pair is registered from its two scans (and the gyro's turn) alone,
    with no memory of earlier pairs, so pairs can be registered in any order
    and in parallel (``fdrio.pipeline.registration``) with the same result.

    With ``motion_compensation`` a pair is registered twice: first as it is,
    then with both scans de-skewed at the velocity that first registration
    found. Why both at the same velocity: a scan de-skewed at another velocity
    than its partner differs from it by a shear that the angle search reads as
    a turn (a 20 m/s difference gave almost a degree in the synthetic test).
    Why the pair's own velocity rather than the previous pair's: it keeps the
    pair independent of the others.
    """

    def __init__(self, config: RadarConfig, resolution: float) -> None:
        self.config = config
        self.front_end = RadarFrontEnd(config, resolution)
        self._previous: PreparedScan | None = None
        self._deskewer = Deskewer(config.image_size, resolution, config.turn_interpolation, config.doppler_beta) if config.motion_compensation else None

    @property
    def previous(self) -> PreparedScan | None:
        """The scan the next one is registered against."""
        return self._previous

    def _deskewed(self, prepared: PreparedScan, velocity: Velocity) -> PreparedScan:
        """``prepared`` re-prepared from its image de-skewed at ``velocity``."""
        assert self._deskewer is not None
        if prepared.timing is None:
            raise ValueError(f"{prepared.source}: motion compensation needs the sweep timing (prepare with motion_compensation on)")
        if prepared.heading != 0.0:
            raise ValueError(f"{prepared.source}: motion compensation needs the unturned image (prepared at heading 0)")
        image = self._deskewer(prepared.image, prepared.timing, velocity)
        rotation = prepared.signature is not None
        return self.front_end.prepare_image(image, prepared.timestamp, prepared.end_time, prepared.source, prepared.timing, rotation)

    def register(self, earlier: PreparedScan, later: PreparedScan, turn: float | None = None) -> RadarMeasurement:
        """The measurement of one pair (``turn``: the gyro's, or None)."""
        registration = self.front_end.register(earlier, later, turn)
        result = measurement(earlier, later, registration, self.config.min_quality)
        if self._deskewer is None or not result.accepted:
            return result
        velocity = (result.vx, result.vy, result.wz)
        registration = self.front_end.register(self._deskewed(earlier, velocity), self._deskewed(later, velocity), turn)
        return measurement(earlier, later, registration, self.config.min_quality)

    def push(self, prepared: PreparedScan, turn: float | None = None) -> RadarMeasurement | None:
        """Register against the previous scan; ``None`` for the first one."""
        previous, self._previous = self._previous, prepared
        if previous is None:
            return None
        return self.register(previous, prepared, turn)
