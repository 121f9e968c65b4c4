"""KISS-ICP on radar points: the peer a user would pick instead of FD-RIO.

KISS-ICP (Vizzo et al. 2023; ``kiss-icp`` on PyPI, pinned to the version
tested here in the ``peers`` extra) is a point-cloud odometry that keeps a
local voxel map and registers each frame to it. It takes a spinning radar's
scan as a 2-D cloud:

* per azimuth, the ``k`` strongest range bins whose power (0..1, the 8-bit
  level / 255) is above ``threshold`` (:func:`strongest_returns`);
* each at ``range = bin * range_resolution + range_offset`` along the
  azimuth, which runs clockwise from forward (the convention of
  :mod:`fdrio.radar.polar`): ``x = r cos(a)``, ``y = -r sin(a)`` in the body
  frame (x forward, y left), ``z = 0``;
* each stamped with its azimuth's time, normalised to 0..1 over the sweep,
  so that KISS-ICP's ``deskew`` can undo the motion during the sweep.

What KISS-ICP 1.3.0 returns, checked on its ``Preprocessor``: it normalises
the stamps by their min and max and de-skews every point to the pose at the
**latest** stamp; ``KissICP.last_pose`` after ``register_frame`` is that pose
in the first frame's. So each pose is dated with the latest point's azimuth
time, and the planar part of the SE(3) pose (x, y, yaw) is kept.

The settings (:data:`DEFAULT`) were chosen once, on two simulated drives
(Boreas layout seed 31, MulRan layout seed 32, 2 km each), with
``benchmarks/kiss_icp_settings.py``: the issue's starting point (k 12 above
0.25, voxel 0.8 m) and each knob moved alone, then again around threshold
0.35. Mean KITTI drift over the two drives (t % / deg/100m):

============================  ==============  ====================
setting                       mean            note
============================  ==============  ====================
k 12, > 0.25, voxel 0.8 m     8.47 / 3.615    the issue's start
**k 6, > 0.25, voxel 0.8 m**  **1.88 / 0.748** kept: best mean
k 12, > 0.25, voxel 1.2 m     2.51 / 0.987    second
k 12, > 0.15, voxel 0.8 m     3.13 / 1.177
k 12, > 0.35, voxel 1.2 m     4.60 / 1.770    0.83 % on Boreas, 8.4 % on MulRan
k 12, > 0.45, voxel 0.8 m     117.5 / 28.5    too few points: lost
============================  ==============  ====================

KISS-ICP on radar points is fragile here: the same setting differed by a
factor of four on one drive when only the choice among tied 8-bit levels
changed (hence :func:`strongest_bins`' tie rule), and thresholds that suit
one layout lose track on the other. The README ("Peers and baselines")
holds the whole table; the settings are not tuned per sequence.
"""

from __future__ import annotations

import functools
import time
from dataclasses import asdict, dataclass, field
from typing import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from ..config import FdrioConfig
from ..datasets.base import PoseSeries, RadarScan, SequenceReader
from ..geometry import se2_from_matrix, wrap_angle
from ..pipeline.events import selected_scans
from ..pipeline.offline import initial_pose
from .method import MethodResult, NotApplicable
from .scan_pool import load_scans

NAME = "KISS-ICP (radar points)"
#: what to run when it is missing
INSTALL_HINT = "pip install '.[peers]' (or: pip install kiss-icp==1.3.0)"
#: a frame with fewer points than this is not registered (it cannot constrain a pose)
MIN_POINTS = 10


@dataclass(frozen=True)
class KissRadarConfig:
    """How a radar scan becomes KISS-ICP's input, and KISS-ICP's own settings."""

    #: strongest returns kept per azimuth
    k: int = 6
    #: power threshold (0..1) a return must exceed
    threshold: float = 0.25
    #: KISS-ICP's map voxel, metres
    voxel_size: float = 0.8
    #: points closer than this are dropped (the antenna-feed leakage), metres
    min_range: float = 2.5
    #: points farther than this are dropped, metres
    max_range: float = 200.0
    deskew: bool = True


#: the settings ``fdrio compare`` uses
DEFAULT = KissRadarConfig()

#: (points (N, 3), stamps (N,) in 0..1, time of the latest stamp)
RadarCloud = tuple[NDArray[np.float64], NDArray[np.float64], float]


def strongest_bins(power: NDArray[np.uint8], k: int) -> NDArray[np.intp]:
    """Per row (azimuth), the columns (range bins) of the ``k`` highest
    levels, in range order.

    Why a tie rule and an order: 8-bit levels tie often (saturated near
    returns), and KISS-ICP's voxel filter keeps the first point of each voxel,
    so which tied bin is kept, and in what order, moved its drift by a third
    on a short drive. Among equal levels the nearer bin wins, and the bins are
    sorted, so the cloud is the same however it is computed (the k strongest
    are the first k of any larger set of strongest).
    """
    n = power.shape[1]
    key = power.astype(np.int32) * n + (n - 1 - np.arange(n, dtype=np.int32))
    return np.sort(np.argpartition(key, n - k, axis=1)[:, -k:], axis=1)


def strongest_returns(scan: RadarScan, k: int, threshold: float) -> RadarCloud:
    """The ``k`` strongest bins of every azimuth above ``threshold`` as a
    body-frame 2-D cloud, with the sweep-normalised stamp of each point and
    the time of the latest one (see the module docstring)."""
    if k < 1 or k > scan.n_bins:
        raise ValueError(f"{scan.source}: k must be in 1..{scan.n_bins}, got {k}")
    power = scan.power
    bins = strongest_bins(power, k)
    level = np.take_along_axis(power, bins, axis=1).astype(np.float64) / 255.0
    rows, cols = np.nonzero(level > threshold)
    ranges = bins[rows, cols] * scan.range_resolution + scan.range_offset
    azimuth = scan.azimuths[rows]
    points = np.column_stack((ranges * np.cos(azimuth), -ranges * np.sin(azimuth), np.zeros(len(rows))))
    t = scan.azimuth_times
    sweep = float(t[-1] - t[0])
    stamps = (t[rows] - t[0]) / sweep if sweep > 0 else np.zeros(len(rows))
    latest = float(t[rows].max()) if len(rows) else float(t[-1])
    return points, stamps, latest


class _CloudOfScan:
    """Worker-side transform: a decoded scan to its cloud."""

    def __init__(self, k: int, threshold: float) -> None:
        self.k, self.threshold = k, threshold

    def __call__(self, scan: RadarScan) -> RadarCloud:
        return strongest_returns(scan, self.k, self.threshold)


def _kiss_icp_classes():
    """KISS-ICP's (KISSConfig, KissICP), imported on first use: it is an
    optional extra; NotApplicable, saying how to install it, when missing."""
    try:
        from kiss_icp.config import KISSConfig
        from kiss_icp.kiss_icp import KissICP
    except ImportError as err:
        raise NotApplicable(f"KISS-ICP is not installed: {INSTALL_HINT}") from err
    return KISSConfig, KissICP


def _kiss_icp(settings: KissRadarConfig):
    """A KissICP instance with ``settings``."""
    KISSConfig, KissICP = _kiss_icp_classes()
    config = KISSConfig()
    config.data.deskew = settings.deskew
    config.data.min_range = settings.min_range
    config.data.max_range = settings.max_range
    config.mapping.voxel_size = settings.voxel_size
    return KissICP(config)


@dataclass
class Registered:
    """KISS-ICP's poses (in its first frame's) and what registering them took."""

    times: list[float] = field(default_factory=list)
    local: list[tuple[float, float, float]] = field(default_factory=list)
    register_s: float = 0.0
    #: frames skipped for having fewer than MIN_POINTS returns
    sparse: int = 0


def register_clouds(clouds: Iterable[RadarCloud], settings: KissRadarConfig) -> Registered:
    """Feed the clouds to one KissICP in order; the planar part of each pose."""
    odometry = _kiss_icp(settings)
    out = Registered()
    for points, stamps, latest in clouds:
        if len(points) < MIN_POINTS:
            out.sparse += 1
            continue
        tick = time.perf_counter()
        odometry.register_frame(points, stamps)
        out.register_s += time.perf_counter() - tick
        out.times.append(latest)
        out.local.append(se2_from_matrix(odometry.last_pose))
    if len(out.times) < 2:
        raise NotApplicable(f"fewer than two scans with {MIN_POINTS} or more returns above {settings.threshold}")
    return out


def in_world(registered: Registered, gt: PoseSeries | None) -> PoseSeries:
    """KISS-ICP's poses moved into the ground truth's world (its first pose
    from the ground truth, as ``fdrio run`` starts)."""
    t = np.asarray(registered.times)
    sx, sy, syaw = initial_pose(gt, float(t[0]))
    lx, ly, lyaw = (np.asarray(v) for v in zip(*registered.local))
    c, s = np.cos(syaw), np.sin(syaw)
    return PoseSeries(t, sx + c * lx - s * ly, sy + s * lx + c * ly, wrap_angle(syaw + lyaw))


def radar_clouds(reader: SequenceReader, settings: KissRadarConfig, *, workers: int | None = None, progress: bool = False) -> Iterator[RadarCloud]:
    """Every scan's cloud, in order, extracted in the loading workers; bad
    scans are reported to the reader and skipped."""
    scans = selected_scans(reader, FdrioConfig())
    factory = functools.partial(_CloudOfScan, settings.k, settings.threshold)
    with tqdm(total=len(scans), unit="scan", desc=f"{reader.name} KISS-ICP", disable=not progress, leave=False) as bar:
        for loaded in load_scans(reader, [path for _, path in scans], factory, workers):
            bar.update(1)
            if loaded.value is None:
                reader.report.problem(loaded.error)
                continue
            yield loaded.value


def run_kiss_icp(reader: SequenceReader, settings: KissRadarConfig = DEFAULT, *, workers: int | None = None, progress: bool = False) -> MethodResult:
    """KISS-ICP over every scan of one sequence, poses in the ground-truth world."""
    started = time.perf_counter()
    _kiss_icp_classes()  # fails before any scan is read when it is not installed
    registered = register_clouds(radar_clouds(reader, settings, workers=workers, progress=progress), settings)
    poses = in_world(registered, reader.ground_truth())
    notes: dict[str, float | str] = {**asdict(settings), "frames_too_sparse": registered.sparse}
    n_scans = len(registered.times) + registered.sparse
    return MethodResult(NAME, poses, n_scans, time.perf_counter() - started, registered.register_s, notes)
