"""Boreas reader on the real ground truth, the writer's round trip, frames,
and (where the devkit is installed) pyboreas' own decoder on our scans."""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from fdrio.datasets.base import ImuSeries, PoseSeries
from fdrio.datasets.boreas import IMU_COLUMNS, BoreasReader, BoreasWriter, body_from_applanix
from fdrio.datasets.constants import BOREAS_NEW, BOREAS_OLD, BOREAS_RESOLUTION_SWITCH_UNIX
from fdrio.datasets.csvrows import write_rows

from scan_helpers import assert_same_scans, make_scan

BEFORE_US = 1_628_184_886_551_599  # 2021-08-05: the old firmware
AFTER_US = (BOREAS_RESOLUTION_SWITCH_UNIX + 86_400) * 1_000_000


def test_real_radar_poses_load(boreas_gt: Path) -> None:
    reader = BoreasReader(boreas_gt, strict=True)
    gt = reader.ground_truth()
    assert gt is not None and len(gt) == 4477
    raw = np.loadtxt(boreas_gt / "applanix" / "radar_poses.csv", delimiter=",", skiprows=1, usecols=0, dtype=np.int64)
    assert np.array_equal(gt.stamps, raw)
    # nanosecond stamps: the drive is on 2021-08-05, about 19 minutes long
    assert gt.t[0] == pytest.approx(1_628_184_886.5516, abs=1e-3)
    assert 18 * 60 < gt.t[-1] - gt.t[0] < 20 * 60
    dt = np.diff(gt.t)
    speed = np.hypot(np.diff(gt.x), np.diff(gt.y)) / dt
    assert np.all(dt > 0.2) and np.all(dt < 0.3)
    assert speed.max() < 30.0 and speed.max() > 10.0
    # body yaw (CCW from east) points along the direction of travel when moving
    moving = speed > 3.0
    travel = np.arctan2(np.diff(gt.y), np.diff(gt.x))[moving]
    mid_yaw = gt.yaw[:-1][moving]
    error = np.angle(np.exp(1j * (travel - mid_yaw)))
    assert np.median(np.abs(error)) < 0.05


def test_resolution_follows_the_firmware_date(tmp_path: Path) -> None:
    writer = BoreasWriter(tmp_path)
    writer.write_scan(make_scan(BEFORE_US, BOREAS_OLD, 0))
    writer.write_scan(make_scan(AFTER_US, BOREAS_NEW, 1))
    scans = list(BoreasReader(tmp_path, strict=True).scans())
    assert [s.range_resolution for s in scans] == [0.0596, 0.04381]
    assert [s.n_bins for s in scans] == [3360, 6848]
    assert all(s.range_offset == -0.31 for s in scans)
    assert all(s.doppler_beta == 0.049 for s in scans)  # the CIR304-H's Doppler constant, both firmwares
    # file name = stamp of azimuth row 199 = library scan time
    assert sorted(int(p.stem) for p in (tmp_path / "radar").glob("*.png")) == [BEFORE_US, AFTER_US]
    with pytest.raises(ValueError, match="3360 bins"):
        writer.write_scan(make_scan(BEFORE_US + 250_000, BOREAS_NEW, 2))


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    scans = [make_scan(BEFORE_US + k * 250_000, BOREAS_OLD, k) for k in range(3)]
    rng = np.random.default_rng(5)
    n = 50
    t_us = BEFORE_US + np.arange(n, dtype=np.int64) * 5000
    imu = ImuSeries(t_us / 1e6, rng.normal(0, 0.2, n), rng.normal(0, 1, n), rng.normal(0, 1, n))
    gt = PoseSeries(
        t=np.array([s.timestamp for s in scans]),
        x=np.array([623425.5, 623427.25, 623429.1]),
        y=np.array([4848821.0, 4848821.3, 4848821.9]),
        yaw=np.array([3.1, -3.13, -3.05]),
        stamps=np.array([round(s.timestamp * 1e6) for s in scans], np.int64),
    )
    writer = BoreasWriter(tmp_path)
    writer.write_all(scans, imu, gt)

    reader = BoreasReader(tmp_path, strict=True)
    assert_same_scans(scans, reader.scans())
    got_imu = reader.imu()
    assert got_imu is not None
    for name in ("t", "wz", "ax", "ay"):
        assert np.array_equal(getattr(got_imu, name), getattr(imu, name)), name
    got = reader.ground_truth()
    assert got is not None
    for name in ("t", "x", "y", "yaw", "stamps"):
        assert np.array_equal(getattr(got, name), getattr(gt, name)), name


def test_written_poses_match_pyboreas_transform_convention(tmp_path: Path) -> None:
    """roll = pi, heading = yaw: the radar's x axis (forward) points along the
    yaw and its z axis down, under pyboreas' yawPitchRollToRot."""
    gt = PoseSeries(np.array([1.0]), np.array([0.0]), np.array([0.0]), np.array([0.7]), np.array([1_000_000], np.int64))
    BoreasWriter(tmp_path).write_ground_truth(gt)
    row = np.loadtxt(tmp_path / "applanix" / "radar_poses.csv", delimiter=",", skiprows=1)
    r, p, h = row[7], row[8], row[9]

    def cs(a: float) -> tuple[float, float]:
        return float(np.cos(a)), float(np.sin(a))

    (cr, sr), (cp, sp), (ch, sh) = cs(r), cs(p), cs(h)
    roll = np.array([[1, 0, 0], [0, cr, sr], [0, -sr, cr]])  # pyboreas.utils.utils.roll/pitch/yaw
    pitch = np.array([[cp, 0, -sp], [0, 1, 0], [sp, 0, cp]])
    yaw = np.array([[ch, sh, 0], [-sh, ch, 0], [0, 0, 1]])
    c_enu_radar = roll @ pitch @ yaw  # yawPitchRollToRot(heading, pitch, roll)
    assert np.allclose(c_enu_radar[:, 0], [np.cos(0.7), np.sin(0.7), 0.0])
    assert np.allclose(c_enu_radar[:, 2], [0.0, 0.0, -1.0])


def test_imu_is_rotated_into_the_body_frame(tmp_path: Path, boreas_gt: Path) -> None:
    # Applanix frame: x right, y forward, z up; a left turn while speeding up, drifting right
    write_rows(tmp_path / "applanix" / "imu.csv", [(1.0, 0.1, 0.0, 0.0, 0.0, 2.0, 0.5)], IMU_COLUMNS)
    BoreasWriter(tmp_path).finish()  # nominal calibration
    imu = BoreasReader(tmp_path, strict=True).imu()
    assert imu is not None
    assert (imu.wz[0], imu.ax[0], imu.ay[0]) == (0.1, 2.0, -0.5)
    # the raw IMU file wins and is in the IMU frame (x = -applanix y, y = -applanix x, z down)
    write_rows(tmp_path / "applanix" / "imu_raw.csv", [(1.0, -0.1, 0.0, 0.0, 0.0, -0.5, -2.0)], IMU_COLUMNS)
    raw = BoreasReader(tmp_path, strict=True).imu()
    assert raw is not None and (raw.wz[0], raw.ax[0], raw.ay[0]) == (0.1, 2.0, -0.5)
    # the real Applanix-lidar extrinsic is a proper rotation and the composed body rotation stays one
    (tmp_path / "calib" / "T_applanix_lidar.txt").write_text((boreas_gt / "calib" / "T_applanix_lidar.txt").read_text())
    rotation = body_from_applanix(tmp_path / "calib")
    assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) and np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-6)


def _devkit_radar_module(monkeypatch: pytest.MonkeyPatch) -> types.ModuleType:
    """pyboreas' own ``utils/radar.py``, imported without the package's
    ``__init__`` (which pulls in the whole devkit: pysteam, pylgmath, yaml).

    scripts/test.sh installs asrl-pyboreas with ``--no-deps``, because its
    declared opencv-python would replace the opencv-python-headless this
    project uses; ``load_radar`` itself needs only cv2 and numpy.
    """
    spec = importlib.util.find_spec("pyboreas")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("asrl-pyboreas is not installed (scripts/test.sh installs it with --no-deps)")
    package = types.ModuleType("pyboreas")
    package.__path__ = list(spec.submodule_search_locations)
    monkeypatch.setitem(sys.modules, "pyboreas", package)
    for name in ("pyboreas.utils", "pyboreas.utils.utils", "pyboreas.utils.lgmath", "pyboreas.utils.radar",
                 "pyboreas.data", "pyboreas.data.metadata_splits"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    return importlib.import_module("pyboreas.utils.radar")


def test_devkit_load_radar_decodes_our_scans(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    radar = _devkit_radar_module(monkeypatch)
    for middle, geometry in ((BEFORE_US, BOREAS_OLD), (AFTER_US, BOREAS_NEW)):
        scan = make_scan(middle, geometry, 3)
        path = BoreasWriter(tmp_path).write_scan(scan)
        timestamps, azimuths, _, fft_data, resolution = radar.load_radar(str(path))
        assert resolution == geometry.range_resolution
        assert np.array_equal(timestamps.reshape(-1), np.rint(scan.azimuth_times * 1e6).astype(np.int64))
        assert np.array_equal(azimuths.reshape(-1), scan.azimuths.astype(np.float32))
        min_bin = int(round(2.5 / resolution))  # the devkit zeroes the near range
        assert np.array_equal(fft_data[:, min_bin:], scan.power[:, min_bin:].astype(np.float32) / 255.0)


def test_scan_time_comes_from_the_file_name_without_a_decode(tmp_path: Path) -> None:
    """Boreas names a scan by its middle azimuth's stamp: the event order reads
    it from the name (no decode in the main process), exactly the decoded time."""
    writer = BoreasWriter(tmp_path)
    path = writer.write_scan(make_scan(1_628_170_440_123_456, BOREAS_OLD, seed=3))
    reader = BoreasReader(tmp_path)
    assert reader.scan_time(path) == reader.read_scan(path).timestamp
    path.write_bytes(path.read_bytes()[:300])  # a broken file still has its time
    assert reader.scan_time(path) == 1_628_170_440.123456
