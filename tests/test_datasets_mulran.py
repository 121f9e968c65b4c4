"""MulRan reader and writer: sweep timing, frames, legacy IMU files, round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdrio.datasets.base import DatasetError, ImuSeries, PoseSeries, RadarScan
from fdrio.datasets.constants import GRAVITY, MULRAN
from fdrio.datasets.csvrows import write_rows
from fdrio.datasets.png import write_gray_png
from fdrio.datasets.mulran import MulranReader, MulranWriter, azimuth_grid, sweep_times

from scan_helpers import assert_same_scans

END_NS = 1_566_535_000_123_456_789
#: an end stamp whose scan time is exact in float seconds: a float time keeps
#: only ~240 ns at this epoch, so the writer can recover such stamps only
EXACT_END_NS = 1_566_535_000_000_000_000 + 125_000_000


def make_scan(end_ns: int, seed: int) -> RadarScan:
    timestamp, times = sweep_times(end_ns)
    power = np.random.default_rng(seed).integers(0, 256, (400, MULRAN.n_bins), dtype=np.uint8)
    return RadarScan(timestamp, times, azimuth_grid(), power, MULRAN.range_resolution, MULRAN.range_offset)


def test_scan_time_is_the_middle_azimuth_before_the_end_stamp(tmp_path: Path) -> None:
    image = np.random.default_rng(0).integers(0, 256, (3360, 400), dtype=np.uint8)
    write_gray_png(tmp_path / "sensor_data" / "radar" / "polar" / f"{END_NS}.png", image)
    (scan,) = MulranReader(tmp_path, strict=True).scans()
    assert scan.power.shape == (400, 3360) and np.array_equal(scan.power, image.T)
    assert scan.azimuth_times[-1] == END_NS / 1e9
    assert scan.timestamp == scan.azimuth_times[199]
    assert scan.azimuth_times[-1] - scan.timestamp == pytest.approx(0.125, abs=1e-6)
    assert np.allclose(np.diff(scan.azimuth_times), 0.25 / 400, atol=1e-6)
    assert scan.azimuths[0] == 0.0 and scan.azimuths[100] == pytest.approx(np.pi / 2)
    assert scan.range_resolution == pytest.approx(0.0595238)
    assert scan.doppler_beta == 0.049


def test_round_trip(tmp_path: Path) -> None:
    scans = [make_scan(EXACT_END_NS + k * 250_000_000, k) for k in range(3)]
    rng = np.random.default_rng(1)
    n = 40
    imu_t = np.array([(EXACT_END_NS + k * 10_000_000) / 10**9 for k in range(n)])
    imu = ImuSeries(imu_t, rng.normal(0, 0.2, n), rng.normal(0, 1, n), rng.normal(0, 1, n))
    pose_ns = [EXACT_END_NS + k * 250_000_000 for k in range(3)]
    gt = PoseSeries(
        t=np.array([v / 10**9 for v in pose_ns]),
        x=np.array([350000.0, 350002.5, 350005.1]),
        y=np.array([4020000.0, 4020000.2, 4020000.7]),
        yaw=np.array([1.0, 1.02, 1.05]),
        stamps=np.array(pose_ns, np.int64),
    )
    writer = MulranWriter(tmp_path)
    writer.write_all(scans, imu, gt)

    reader = MulranReader(tmp_path, strict=True)
    assert [int(p.stem) for p in reader.scan_paths()] == [EXACT_END_NS + k * 250_000_000 for k in range(3)]
    assert_same_scans(scans, reader.scans())
    got_imu = reader.imu()
    assert got_imu is not None
    assert np.array_equal(got_imu.t, imu.t) and np.array_equal(got_imu.wz, imu.wz)
    # ax, ay pass through the radar's 0.9 degree mounting yaw and back: round-off only
    np.testing.assert_allclose(np.c_[got_imu.ax, got_imu.ay], np.c_[imu.ax, imu.ay], rtol=0, atol=1e-14)
    got = reader.ground_truth()
    assert got is not None
    assert np.array_equal(got.stamps, gt.stamps) and np.array_equal(got.t, gt.t)
    np.testing.assert_allclose(np.c_[got.x, got.y, got.yaw], np.c_[gt.x, gt.y, gt.yaw], rtol=0, atol=1e-9)


def test_ground_truth_is_the_radar_pose_not_the_base(tmp_path: Path) -> None:
    # base at the origin heading north (+90 deg): the radar is 1.50 m ahead, 0.04 m right
    row = (END_NS, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    write_rows(tmp_path / "global_pose.csv", [row])
    gt = MulranReader(tmp_path, strict=True).ground_truth()
    assert gt is not None
    assert gt.x[0] == pytest.approx(0.04) and gt.y[0] == pytest.approx(1.50)
    assert gt.yaw[0] == pytest.approx(np.pi / 2 + np.deg2rad(0.9))


def test_imu_removes_gravity_with_the_orientation(tmp_path: Path) -> None:
    # pitched nose-up by 0.1 rad, standing still: the accelerometer sees gravity only
    pitch = 0.1
    q = (0.0, np.sin(pitch / 2), 0.0, np.cos(pitch / 2))  # about y
    f_imu = GRAVITY * np.array([-np.sin(pitch), 0.0, np.cos(pitch)])  # R^T (0, 0, g)
    row = (END_NS, *q, 0.0, pitch, 0.0, 0.0, 0.0, 0.3, *f_imu, 0.0, 0.0, 0.0)
    write_rows(tmp_path / "sensor_data" / "xsens_imu.csv", [row])
    imu = MulranReader(tmp_path, strict=True).imu()
    assert imu is not None
    assert imu.wz[0] == 0.3
    assert abs(imu.ax[0]) < 1e-12 and abs(imu.ay[0]) < 1e-12


def test_legacy_eight_column_imu_has_no_imu(tmp_path: Path) -> None:
    write_rows(tmp_path / "sensor_data" / "xsens_imu.csv", [(END_NS, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)])
    reader = MulranReader(tmp_path)
    assert reader.imu() is None
    assert reader.report.skipped == 1 and "legacy 8-column" in reader.report.problems[0]
    with pytest.raises(DatasetError, match="no raw gyro"):
        MulranReader(tmp_path, strict=True).imu()


def test_writer_refuses_times_it_cannot_store(tmp_path: Path) -> None:
    scan = make_scan(END_NS, 0)
    skewed = RadarScan(scan.timestamp, scan.azimuth_times * 1.0 + np.linspace(0, 0.01, 400), scan.azimuths, scan.power, MULRAN.range_resolution, 0.0)
    with pytest.raises(ValueError, match="evenly spaced"):
        MulranWriter(tmp_path).write_scan(skewed)


def test_scan_time_comes_from_the_file_name_without_a_decode(tmp_path: Path) -> None:
    """The event order is built from every scan's time before any is decoded:
    the name gives exactly the decoded scan's time, and a broken file its
    time still (its decode fails later, in the workers, and is reported)."""
    image = np.random.default_rng(0).integers(0, 256, (3360, 400), dtype=np.uint8)
    good = tmp_path / "sensor_data" / "radar" / "polar" / f"{END_NS}.png"
    write_gray_png(good, image)
    reader = MulranReader(tmp_path, strict=True)
    assert reader.scan_time(good) == reader.read_scan(good).timestamp
    broken = good.with_name(f"{END_NS + 250_000_000}.png")
    broken.write_bytes(good.read_bytes()[:300])
    assert reader.scan_time(broken) == pytest.approx(reader.scan_time(good) + 0.25, abs=1e-6)
