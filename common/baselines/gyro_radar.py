"""The loosely coupled baseline: gyro heading plus radar translation, no filter.

What a user with a gyro and a radar would write first (the project's issue
7 measured it at about 60 lines): the heading is the integrated gyro, minus a
bias calibrated at the initial standstill; each scan pair's translation is
the phase correlation of Hann-windowed 640 x 640 cartesian images, at the
dataset's cartesian resolution, after the later image is turned back by the
gyro's turn over the pair, with a parabolic sub-pixel peak. The pair motions
are chained, one pose per scan; nothing is filtered.

The standstill is found without ground truth, from the radar itself: it is
the run of leading pairs whose translation is slower than
:data:`STANDSTILL_SPEED` (the vehicle stands while the radar sees no
motion), and the bias is the mean gyro from the first scan to the earlier
scan of the last still pair: by the later one the car may be starting off,
which matters little to the gyro but much to the accelerometer mean that
dead reckoning takes from the same window. While that run lasts the turns
use the mean so far (a few hundredths of a degree at a standstill); from the
first moving pair on, the bias is fixed. A drive that moves from its first pair gets no
standstill and a zero bias, which the result's notes say.

Every piece is the library's: :class:`~fdrio.radar.polar.PolarToCartesian`,
:class:`~fdrio.radar.translation.TranslationEstimator` with
:func:`~fdrio.radar.phasecorr.hann_window`,
:func:`~fdrio.radar.translation.turn_image`, the scan selection and IMU
clipping of :mod:`fdrio.pipeline.events`.
"""

from __future__ import annotations

import functools
import time

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from ..config import FdrioConfig
from ..datasets.base import DatasetError, PoseSeries, RadarScan, SequenceReader
from ..geometry import wrap_angle
from ..pipeline.offline import cart_resolution, initial_pose
from ..radar.phasecorr import hann_window
from ..radar.polar import PolarToCartesian
from ..radar.translation import TranslationEstimator, turn_image
from .gyro import GyroHeading, Standstill, mean_over, scans_and_imu
from .method import MethodResult
from .scan_pool import load_scans

NAME = "gyro heading + radar translation, no filter"
#: the cartesian image side, px (the paper's and the devkit's)
IMAGE_SIZE = 640
#: a pair slower than this counts as standing still, m/s: about a fifth of a
#: pixel per 4 Hz scan at 0.2384 m/px. Two scans of a standing car read
#: 0.001 to 0.019 m/s on the simulated drives (seeds 31 and 32, both
#: layouts); the standstill then ends within a scan of the car reaching
#: 0.2-0.3 m/s
STANDSTILL_SPEED = 0.2

#: (cartesian image, rfft2 of the Hann-windowed image)
CartesianScan = tuple[NDArray[np.float32], NDArray[np.complex64]]


class CartesianSpectrum:
    """Per-scan work of the baseline (run in the loading workers): the
    cartesian image and its windowed spectrum."""

    def __init__(self, size: int, resolution: float) -> None:
        self.to_cartesian = PolarToCartesian(size, resolution)
        self.estimator = TranslationEstimator(size, hann_window(size), peak_refinement="parabolic")

    def __call__(self, scan: RadarScan) -> CartesianScan:
        image = self.to_cartesian(scan)
        return image, self.estimator.spectrum(image)


def chain_poses(start: tuple[float, float, float], yaw: NDArray[np.float64], steps: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Positions of a chain of translations ``steps`` (N-1, 2), each in the
    frame of the earlier pose, whose headings are ``yaw`` (N) with ``yaw[0]``
    the start's; returns x, y (N)."""
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    dx = c * steps[:, 0] - s * steps[:, 1]
    dy = s * steps[:, 0] + c * steps[:, 1]
    return start[0] + np.concatenate(([0.0], np.cumsum(dx))), start[1] + np.concatenate(([0.0], np.cumsum(dy)))


def run_gyro_radar(reader: SequenceReader, *, workers: int | None = None, progress: bool = False) -> MethodResult:
    """The baseline on one sequence; raises :class:`NotApplicable` without an IMU."""
    started = time.perf_counter()
    scans, imu = scans_and_imu(reader)
    resolution = cart_resolution(FdrioConfig(), reader.format_name)
    t_all = np.array([t for t, _ in scans])
    heading = GyroHeading(imu, t_all)
    used: list[int] = []  # indexes of the scans read
    steps: list[tuple[float, float]] = []
    register_s = 0.0
    estimator: TranslationEstimator | None = None
    previous: CartesianScan | None = None
    standstill = Standstill(t_all[0], t_all[0], "none")
    bias, standstill_open = 0.0, True
    factory = functools.partial(CartesianSpectrum, IMAGE_SIZE, resolution)
    bar = tqdm(total=len(scans), unit="scan", desc=f"{reader.name} baseline", disable=not progress, leave=False)
    for k, loaded in enumerate(load_scans(reader, [path for _, path in scans], factory, workers)):
        bar.update(1)
        if loaded.value is None:
            reader.report.problem(loaded.error)
            continue
        current = loaded.value
        if previous is not None:
            if estimator is None:  # made after the workers started: no FFT plan crosses a fork
                estimator = TranslationEstimator(IMAGE_SIZE, hann_window(IMAGE_SIZE), peak_refinement="parabolic")
            j = used[-1]
            tick = time.perf_counter()
            peak = estimator.correlate(previous[1], turn_image(current[0], heading.turn(j, k, bias)))
            register_s += time.perf_counter() - tick
            dx, dy = peak.shift[0] * resolution, peak.shift[1] * resolution
            if standstill_open and np.hypot(dx, dy) < STANDSTILL_SPEED * (t_all[k] - t_all[j]):
                # up to the pair's earlier scan: by the later one the car may be starting off
                standstill = Standstill(t_all[0], t_all[j], "radar")
                bias = mean_over(imu, standstill)[0]
            else:
                standstill_open = False
            steps.append((dx, dy))
        used.append(k)
        previous = current
    bar.close()
    if len(used) < 2:
        raise DatasetError(f"{reader.root}: fewer than two radar scans could be read ({reader.report.summary()})")
    t = t_all[used]
    start = initial_pose(reader.ground_truth(), t[0])
    turned = heading.yaw(bias)[used]
    yaw = start[2] + turned - turned[0]
    x, y = chain_poses(start, yaw, np.asarray(steps))
    poses = PoseSeries(t, x, y, wrap_angle(yaw))
    notes: dict[str, float | str] = {
        "gyro_bias_rad_s": bias,
        "standstill_t0": float(standstill.t0),
        "standstill_s": float(standstill.seconds),
        "standstill_source": standstill.source,
    }
    return MethodResult(NAME, poses, len(used), time.perf_counter() - started, register_s, notes)
