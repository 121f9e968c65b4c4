"""The one time-ordered merge of both sensors' streams.

Why one merge: the offline runner and the streaming replay service must feed
the filter in exactly the same order for a streamed run to reproduce an offline
run. Radar scans are ordered by their timestamp (the middle azimuth, the
library's scan-time convention) against IMU samples by their own time; every
IMU event carries how many scan events precede it, which is what lets the
fusion service restore this order after the radar branch's latency.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..config import FdrioConfig
from ..datasets.base import ImuSeries, SequenceReader


@dataclass(frozen=True)
class ImuEvent:
    """One IMU sample in the body frame."""

    seq: int
    t: float
    wz: float
    ax: float
    ay: float
    #: number of scan events that come before this sample in the merged stream
    radar_before: int


@dataclass(frozen=True)
class ScanEvent:
    """One radar scan, not yet decoded."""

    seq: int
    time: float
    path: Path


def selected_scans(reader: SequenceReader, config: FdrioConfig) -> list[tuple[float, Path]]:
    """(timestamp, path) of the scans the method uses: every ``radar.skip``-th,
    in time order, with unreadable stamps reported and skipped."""
    stamped: list[tuple[float, Path]] = []
    for path in reader.scan_paths()[:: config.radar.skip]:
        try:
            stamped.append((reader.scan_time(path), path))
        except ValueError as err:
            reader.report.problem(str(err))
    stamped.sort(key=lambda item: item[0])
    return stamped


def clipped_imu(reader: SequenceReader, config: FdrioConfig, t0: float, t1: float) -> ImuSeries | None:
    """The IMU samples within the radar span (the paper clips the rest), or
    ``None`` when the IMU is not fused or the dataset has none."""
    if not config.kalman.use_imu:
        return None
    imu = reader.imu()
    return None if imu is None else imu.slice(t0, t1)


def sensor_events(reader: SequenceReader, config: FdrioConfig) -> Iterator[ImuEvent | ScanEvent]:
    """Scans and IMU samples merged in time order (a scan before an IMU sample
    of the same time)."""
    scans = selected_scans(reader, config)
    if not scans:
        return
    imu = clipped_imu(reader, config, scans[0][0], scans[-1][0])
    imu_t = imu.t if imu is not None else np.zeros(0)
    # for each IMU sample: how many scans have a timestamp <= its time
    scans_before = np.searchsorted([t for t, _ in scans], imu_t, side="right")
    next_scan = 0
    for i in range(len(imu_t)):
        while next_scan < scans_before[i]:
            t, path = scans[next_scan]
            yield ScanEvent(next_scan, t, path)
            next_scan += 1
        yield ImuEvent(i, float(imu_t[i]), float(imu.wz[i]), float(imu.ax[i]), float(imu.ay[i]), next_scan)
    for k in range(next_scan, len(scans)):
        t, path = scans[k]
        yield ScanEvent(k, t, path)
