"""Oxford reader on the real sample, and the writer's round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdrio.datasets.base import DatasetError, PoseSeries, RadarScan
from fdrio.datasets.constants import NAVTECH_ENCODER_SIZE, OXFORD
from fdrio.datasets.oxford import OxfordReader, OxfordWriter

from scan_helpers import assert_same_scans, make_scan


def test_real_scans_decode_with_the_oxford_geometry(oxford_tiny: Path) -> None:
    reader = OxfordReader(oxford_tiny, strict=True)
    scans = list(reader.scans())
    listed = [int(line.split()[0]) for line in (oxford_tiny / "radar.timestamps").read_text().split("\n") if line]
    names = sorted(int(p.stem) for p in (oxford_tiny / "radar").glob("*.png"))
    assert len(scans) == 6 and names == listed
    for scan, stamp in zip(scans, names):
        assert scan.power.shape == (400, 3768) and scan.power.dtype == np.uint8
        assert scan.range_resolution == 0.0432 and scan.range_offset == 0.0
        assert scan.doppler_beta == 0.0  # none published for the CTS350-X
        # file name = first azimuth; scan time = middle azimuth (row 199), a quarter sweep later
        assert round(scan.azimuth_times[0] * 1e6) == stamp
        assert scan.timestamp == scan.azimuth_times[199]
        assert 0.10 < scan.timestamp - stamp / 1e6 < 0.15
        assert np.all(np.diff(scan.azimuth_times) >= 0)
        # azimuths: encoder counts, clockwise over one turn, about 0.9 degrees apart
        steps = np.diff(scan.azimuths)
        assert np.allclose(steps, 2 * np.pi / 400, atol=2 * np.pi / NAVTECH_ENCODER_SIZE)
        assert 0.0 <= scan.azimuths[0] < 0.02 and scan.azimuths[-1] < 2 * np.pi
    assert reader.report.skipped == 0


def test_real_ground_truth_becomes_flu_poses(oxford_tiny: Path) -> None:
    reader = OxfordReader(oxford_tiny, strict=True)
    gt = reader.ground_truth()
    assert gt is not None and len(gt) == 6
    scans = sorted(int(p.stem) for p in (oxford_tiny / "radar").glob("*.png"))
    assert gt.stamps.tolist() == scans
    assert (gt.x[0], gt.y[0], gt.yaw[0]) == (0.0, 0.0, 0.0)
    # the csv's yaw is negative in the radar frame (z down): the car turns left,
    # so in FLU yaw grows and the car drifts to +y
    assert np.all(np.diff(gt.yaw) > 0) and gt.y[-1] > 0
    assert gt.yaw[1] == pytest.approx(0.011546)
    assert gt.x[1] == pytest.approx(2.402550) and gt.y[1] == pytest.approx(0.022744)
    speeds = np.hypot(np.diff(gt.x), np.diff(gt.y)) / np.diff(gt.t)
    assert np.all((speeds > 5) & (speeds < 12))


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    scans = [make_scan(1_600_000_000_000_000 + 199 * 625 + k * 250_000, OXFORD, k) for k in range(3)]
    gt = PoseSeries(
        t=np.array([s.timestamp for s in scans]),
        x=np.array([0.0, 2.0, 3.9]),
        y=np.array([0.0, 0.1, 0.3]),
        yaw=np.array([0.0, 0.02, 0.05]),
        stamps=np.array([round(s.azimuth_times[0] * 1e6) for s in scans], np.int64),
    )
    writer = OxfordWriter(tmp_path)
    writer.write_all(scans, None, gt)
    reader = OxfordReader(tmp_path, strict=True)
    assert_same_scans(scans, reader.scans())
    got = reader.ground_truth()
    assert got is not None
    assert np.array_equal(got.t, gt.t) and np.array_equal(got.stamps, gt.stamps)
    # relative motions are stored, so chaining them back is exact to round-off only
    np.testing.assert_allclose(np.c_[got.x, got.y, got.yaw], np.c_[gt.x, gt.y, gt.yaw], atol=1e-12)


def test_writer_refuses_a_scan_of_the_wrong_geometry(tmp_path: Path) -> None:
    scan = make_scan(1_600_000_000_000_000, OXFORD, 0)
    wrong = RadarScan(scan.timestamp, scan.azimuth_times, scan.azimuths, scan.power[:, :100], 0.0432, 0.0)
    with pytest.raises(ValueError, match="3768 bins"):
        OxfordWriter(tmp_path).write_scan(wrong)


def test_broken_odometry_chain_ends_the_series(tmp_path: Path, oxford_tiny: Path) -> None:
    lines = (oxford_tiny / "radar_odometry.csv").read_text().splitlines()
    del lines[3]  # the third motion: poses after it cannot be placed
    (tmp_path / "radar_odometry.csv").write_text("\n".join(lines) + "\n")
    reader = OxfordReader(tmp_path)
    gt = reader.ground_truth()
    assert gt is not None and len(gt) == 3
    assert reader.report.skipped == 1 and "line 4" in reader.report.problems[0]
    with pytest.raises(DatasetError, match="chain"):
        OxfordReader(tmp_path, strict=True).ground_truth()
