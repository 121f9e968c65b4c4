"""The sensor merge that both the offline runner and the replay service use."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdrio.config import FdrioConfig
from fdrio.datasets.base import ImuSeries, PoseSeries, RadarScan, SequenceReader
from fdrio.pipeline import ImuEvent, ScanEvent, initial_pose, sensor_events


class StampOnlyReader(SequenceReader):
    """A reader whose scans exist only as stamps: enough for the merge."""

    format_name = "fake"

    def __init__(self, scan_times: list[float], imu_times: list[float]) -> None:
        super().__init__(Path("/nonexistent/fake-seq"))
        self._scans = {Path(f"/nonexistent/{t}.png"): t for t in scan_times}
        t = np.array(imu_times, dtype=float)
        self._imu = ImuSeries(t, t * 0 + 0.1, t * 0 + 1.0, t * 0)

    def scan_paths(self) -> list[Path]:
        return sorted(self._scans, key=self._scans.get)

    def scan_time(self, path: Path) -> float:
        return self._scans[path]

    @classmethod
    def decode_scan(cls, data: bytes, path: Path, max_range: float | None = None) -> RadarScan:
        raise AssertionError("the merge must not decode scans")

    def read_scan_file(self, path: Path) -> bytes:
        raise AssertionError("the merge must not read scan files")

    def imu(self) -> ImuSeries:
        return self._imu

    def ground_truth(self) -> PoseSeries | None:
        return None


def test_events_are_time_ordered_and_imu_is_clipped_to_the_radar_span() -> None:
    reader = StampOnlyReader([1.0, 1.25, 1.5], [0.9, 1.0, 1.1, 1.2, 1.3, 1.5, 1.6])
    events = list(sensor_events(reader, FdrioConfig()))
    kinds = [(type(e).__name__, e.time if isinstance(e, ScanEvent) else e.t) for e in events]
    assert kinds == [
        ("ScanEvent", 1.0),
        ("ImuEvent", 1.0),
        ("ImuEvent", 1.1),
        ("ImuEvent", 1.2),
        ("ScanEvent", 1.25),
        ("ImuEvent", 1.3),
        ("ScanEvent", 1.5),
        ("ImuEvent", 1.5),
    ]


def test_each_imu_event_counts_the_scans_before_it() -> None:
    reader = StampOnlyReader([1.0, 1.25, 1.5], [1.0, 1.1, 1.3, 1.5])
    imu = [e for e in sensor_events(reader, FdrioConfig()) if isinstance(e, ImuEvent)]
    assert [e.radar_before for e in imu] == [1, 1, 2, 3]
    assert [e.seq for e in imu] == [0, 1, 2, 3]


def test_skip_uses_every_nth_scan() -> None:
    config = FdrioConfig()
    config.radar.skip = 2
    reader = StampOnlyReader([1.0, 1.25, 1.5, 1.75, 2.0], [])
    scans = [e for e in sensor_events(reader, config) if isinstance(e, ScanEvent)]
    assert [s.time for s in scans] == [1.0, 1.5, 2.0]
    assert [s.seq for s in scans] == [0, 1, 2]


def test_imu_is_left_out_when_not_fused() -> None:
    config = FdrioConfig()
    config.kalman.use_imu = False
    reader = StampOnlyReader([1.0, 1.25], [1.0, 1.1, 1.2])
    assert all(isinstance(e, ScanEvent) for e in sensor_events(reader, config))


def test_initial_pose_comes_from_ground_truth_at_the_first_scan() -> None:
    gt = PoseSeries(np.array([0.0, 2.0]), np.array([0.0, 4.0]), np.array([1.0, 1.0]), np.array([0.0, 0.2]))
    x, y, yaw = initial_pose(gt, 1.0)
    assert (x, y) == (2.0, 1.0) and abs(yaw - 0.1) < 1e-12
    assert initial_pose(None, 1.0) == (0.0, 0.0, 0.0)
