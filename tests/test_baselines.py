"""The yardsticks and the peer adapter (fdrio.baselines) on inputs whose answer is known.

A synthetic Boreas-layout drive (point reflectors, written with the dataset
writer so the real reader serves it): 1.5 s at rest, then an arc at
constant speed and yaw rate; a 200 Hz IMU with a known gyro bias and white
noise. The gyro + radar baseline must find the standstill from the radar
alone, recover the bias and the motion; dead reckoning must integrate a
hand-made constant-turn IMU onto the right circle; the KISS-ICP point
extraction must pick the right returns with the right geometry and stamps.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fdrio.baselines.dead_reckoning import dead_reckon, run_dead_reckoning
from fdrio.baselines.gyro import GyroHeading, Standstill, cumulative_yaw, first_seconds, mean_over
from fdrio.baselines.gyro_radar import run_gyro_radar
from fdrio.baselines.kiss_icp_peer import run_kiss_icp, strongest_bins, strongest_returns
from fdrio.baselines.method import MethodResult, NotApplicable
from fdrio.datasets.base import ImuSeries, PoseSeries, RadarScan
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.datasets.registry import open_sequence, writer_for
from fdrio.geometry import interpolate_poses, relative, wrap_angle

from scan_helpers import make_scan

T0 = 1628170440.0  # old Boreas firmware: 0.0596 m bins
REST, N_SCANS, PERIOD = 1.5, 22, 0.25
SPEED, YAW_RATE = 4.0, 0.15
GYRO_BIAS, GYRO_NOISE, IMU_HZ = 0.01, 0.002, 200.0


def true_pose(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At rest at the origin until T0 + REST, then an arc (speed, yaw rate constant)."""
    moving = np.clip(np.asarray(t, dtype=np.float64) - T0 - REST, 0.0, None)
    yaw = YAW_RATE * moving
    return SPEED / YAW_RATE * np.sin(yaw), SPEED / YAW_RATE * (1.0 - np.cos(yaw)), yaw


def reflector_scan(k: int, reflectors: np.ndarray, rng: np.random.Generator) -> RadarScan:
    """Scan k on the sensor's grids: weak noise, and a bright blob where each
    reflector is seen, from the pose at the time of the azimuth that sees it
    (the motion during the sweep is in the scan, as on a real sensor)."""
    grid = make_scan(int(round((T0 + PERIOD * k) * 1e6)), BOREAS_OLD, seed=k)
    power = rng.integers(0, 30, grid.power.shape, dtype=np.uint8)
    rows = np.full(len(reflectors), 199)
    for _ in range(3):  # the azimuth that sees each reflector, from the pose at that azimuth's time
        x, y, yaw = true_pose(grid.azimuth_times[rows])
        c, s = np.cos(yaw), np.sin(yaw)
        bx = c * (reflectors[:, 0] - x) + s * (reflectors[:, 1] - y)
        by = -s * (reflectors[:, 0] - x) + c * (reflectors[:, 1] - y)
        az = np.mod(-np.arctan2(by, bx), 2 * np.pi)  # clockwise from forward
        rows = np.floor(az / (2 * np.pi) * 400).astype(int) % 400  # row r looks along (r + 0.5) / 400 of a turn
    bins = np.rint((np.hypot(bx, by) - grid.range_offset) / grid.range_resolution).astype(int)
    for r, b in zip(rows, bins):
        power[[(r - 1) % 400, r, (r + 1) % 400], b - 2 : b + 3] = 255
    return dataclasses.replace(grid, power=power)


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("baselines") / "boreas-2021-08-05-13-34"
    rng = np.random.default_rng(11)
    angle, radius = rng.uniform(0, 2 * np.pi, 90), rng.uniform(8.0, 60.0, 90)
    reflectors = np.column_stack((radius * np.cos(angle), radius * np.sin(angle)))
    writer = writer_for("boreas", root)
    for k in range(N_SCANS):
        writer.write_scan(reflector_scan(k, reflectors, rng))
    t = T0 - 0.2 + np.arange(0.0, PERIOD * N_SCANS + 0.4, 1.0 / IMU_HZ)
    moving = t > T0 + REST
    wz = np.where(moving, YAW_RATE, 0.0) + GYRO_BIAS + rng.normal(0.0, GYRO_NOISE, len(t))
    writer.write_imu(ImuSeries(t, wz, np.zeros(len(t)), np.where(moving, SPEED * YAW_RATE, 0.0)))
    writer.write_ground_truth(PoseSeries(t, *true_pose(t)))
    writer.finish()
    return root


def _pose_errors(poses: PoseSeries) -> tuple[float, float]:
    """Largest position (m) and heading (deg) error against the true motion."""
    x, y, yaw = true_pose(poses.t)
    return float(np.hypot(poses.x - x, poses.y - y).max()), float(np.degrees(np.abs(wrap_angle(poses.yaw - yaw))).max())


def _pair_errors(poses: PoseSeries) -> np.ndarray:
    """Per consecutive pair: the error of the relative motion (dx, dy, dyaw)."""
    truth = np.column_stack(true_pose(poses.t))
    est = np.column_stack((poses.x, poses.y, poses.yaw))
    return np.array([np.subtract(relative(est[k - 1], est[k]), relative(truth[k - 1], truth[k])) for k in range(1, len(poses))])


@pytest.fixture(scope="module")
def baseline(drive: Path) -> MethodResult:
    return run_gyro_radar(open_sequence(drive), workers=1)


def test_baseline_recovers_the_known_motion(baseline: MethodResult) -> None:
    result = baseline
    assert result.n_scans == N_SCANS and len(result.poses) == N_SCANS
    pairs = _pair_errors(result.poses)
    # every pair's translation within a quarter pixel (0.2384 m/px); the
    # parabolic peak's pull towards whole pixels is what remains (-1.5 % here)
    assert np.abs(pairs[:, :2]).max() < 0.25 * BOREAS_OLD.cart_resolution
    position, heading = _pose_errors(result.poses)
    assert position < 0.025 * SPEED * (PERIOD * N_SCANS - REST)
    assert heading < 0.05
    assert result.registration_s > 0 and result.wall_s > result.registration_s


def test_baseline_bias_comes_from_the_radar_standstill_not_the_ground_truth(drive: Path, baseline: MethodResult, monkeypatch) -> None:
    reader = open_sequence(drive)
    monkeypatch.setattr(reader, "ground_truth", lambda: None)
    result = run_gyro_radar(reader, workers=2)
    notes = result.notes
    assert notes["standstill_source"] == "radar"
    # the pairs up to the one ending at T0 + REST stand still; the window ends
    # at that pair's earlier scan
    assert notes["standstill_s"] == pytest.approx(REST - PERIOD, abs=1e-3)
    # 250 samples of 0.002 rad/s noise: the mean is good to a few 1e-4
    assert notes["gyro_bias_rad_s"] == pytest.approx(GYRO_BIAS, abs=4e-4)
    # without ground truth the start is the origin; the shape of the motion is the same
    with_gt = baseline
    assert with_gt.notes["gyro_bias_rad_s"] == notes["gyro_bias_rad_s"]
    first, last = (result.poses.x[0], result.poses.y[0], result.poses.yaw[0]), (result.poses.x[-1], result.poses.y[-1], result.poses.yaw[-1])
    first_gt, last_gt = (with_gt.poses.x[0], with_gt.poses.y[0], with_gt.poses.yaw[0]), (with_gt.poses.x[-1], with_gt.poses.y[-1], with_gt.poses.yaw[-1])
    assert relative(first, last) == pytest.approx(relative(first_gt, last_gt), abs=1e-9)


def test_baseline_without_a_standstill_says_so(drive: Path) -> None:
    """A drive that moves from its first scan on: no standstill, zero bias."""
    reader = open_sequence(drive)
    paths = reader.scan_paths()[int(REST / PERIOD) + 1 :]
    reader.scan_paths = lambda: paths  # type: ignore[method-assign]
    notes = run_gyro_radar(reader, workers=1).notes
    assert notes["standstill_source"] == "none" and notes["gyro_bias_rad_s"] == 0.0


def test_imu_bias_and_heading_integration() -> None:
    t = np.arange(0.0, 4.0, 0.005)
    imu = ImuSeries(t, np.where(t < 2.0, 0.003, 0.5 + 0.003), 0.02 + 0 * t, -0.01 + 0 * t)
    still = first_seconds(imu)
    assert (still.t0, still.t1) == (0.0, 1.5)
    assert mean_over(imu, still) == pytest.approx((0.003, 0.02, -0.01))
    assert mean_over(imu, Standstill(9.0, 9.0, "none")) == (0.0, 0.0, 0.0)
    # 0.5 rad/s over the last 1.5 s after 3.0 s; the step sits inside one sample
    assert cumulative_yaw(imu, 0.003, [3.5])[0] == pytest.approx(0.5 * 1.5, abs=0.5 * 0.005)
    heading = GyroHeading(imu, [1.0, 2.5, 3.5])
    assert heading.turn(1, 2, 0.003) == pytest.approx(0.5, abs=1e-9)
    assert heading.yaw(0.003)[2] == pytest.approx(cumulative_yaw(imu, 0.003, [3.5])[0] - cumulative_yaw(imu, 0.003, [1.0])[0])


def test_dead_reckoning_follows_a_constant_turn_circle() -> None:
    """2 s at rest, 2 s of straight acceleration to 5 m/s, then a constant
    0.25 rad/s turn (radius 20 m) for a whole circle; biased, noise-free IMU."""
    rest, accel_s, v, w, bias, accel_bias = 2.0, 2.0, 5.0, 0.25, 0.02, (0.05, -0.03)
    t = np.arange(0.0, rest + accel_s + 2 * np.pi / w, 0.005)
    straight = (t >= rest) & (t < rest + accel_s)
    turning = t >= rest + accel_s
    imu = ImuSeries(
        t,
        np.where(turning, w, 0.0) + bias,
        np.where(straight, v / accel_s, 0.0) + accel_bias[0],
        np.where(turning, v * w, 0.0) + accel_bias[1],
    )
    start = (10.0, -3.0, 0.3)
    poses = dead_reckon(imu, first_seconds(imu), start, t[turning])
    # the circle's centre: the end of the straight (5 m further along 0.3 rad), 20 m to its left
    c, s = np.cos(start[2]), np.sin(start[2])
    begin = np.array(start[:2]) + 0.5 * v * accel_s * np.array([c, s])
    centre = begin + v / w * np.array([-s, c])
    radius = np.hypot(poses.x - centre[0], poses.y - centre[1])
    assert radius == pytest.approx(v / w, abs=0.05)
    assert (poses.x[-1], poses.y[-1]) == pytest.approx(tuple(begin), abs=0.1)
    assert wrap_angle(poses.yaw[-1] - start[2]) == pytest.approx(0.0, abs=1e-3)


def test_dead_reckoning_on_the_drive_reports_at_the_scan_times(drive: Path) -> None:
    reader = open_sequence(drive)
    default = run_dead_reckoning(reader)
    assert default.notes["standstill_source"] == "first 1.5 s of IMU"
    assert default.poses.t == pytest.approx([reader.scan_time(p) for p in reader.scan_paths()])
    assert (default.poses.x[0], default.poses.y[0], default.poses.yaw[0]) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    # a standstill given by the caller (as compare passes the baseline's) is the one used
    given = run_dead_reckoning(reader, standstill=Standstill(T0, T0 + REST, "radar"))
    assert given.notes["standstill_source"] == "radar"
    assert given.notes["gyro_bias_rad_s"] == pytest.approx(GYRO_BIAS, abs=4e-4)


def test_methods_that_need_an_imu_refuse_a_sequence_without_one(drive: Path, monkeypatch) -> None:
    reader = open_sequence(drive)
    monkeypatch.setattr(reader, "imu", lambda: None)
    for method in (run_gyro_radar, run_dead_reckoning):
        with pytest.raises(NotApplicable, match="needs an IMU"):
            method(reader)


def test_strongest_returns_geometry_and_stamps() -> None:
    grid = make_scan(int(T0 * 1e6), BOREAS_OLD, seed=0)
    power = np.zeros_like(grid.power)
    power[0, [100, 200, 300, 400]] = [200, 250, 100, 220]  # forward: 3 above 0.5, keep the 2 strongest
    power[100, 50] = 255  # about 90 degrees clockwise: the right, -y
    power[100, 51] = 120  # below the threshold (0.47)
    scan = dataclasses.replace(grid, power=power)
    points, stamps, latest = strongest_returns(scan, k=2, threshold=0.5)
    ranges = np.hypot(points[:, 0], points[:, 1])
    expected_bins = np.array([50, 200, 400])
    assert np.sort(ranges) == pytest.approx(expected_bins * scan.range_resolution + scan.range_offset)
    forward = points[ranges > 5.0]
    assert np.arctan2(-forward[:, 1], forward[:, 0]) == pytest.approx(scan.azimuths[0])
    right = points[np.argmin(ranges)]
    az = scan.azimuths[100]
    assert right[:2] == pytest.approx((ranges.min() * np.cos(az), -ranges.min() * np.sin(az)))
    assert right[1] < 0 and np.all(points[:, 2] == 0.0)
    sweep = scan.azimuth_times[-1] - scan.azimuth_times[0]
    assert sorted(stamps) == pytest.approx([0.0, 0.0, (scan.azimuth_times[100] - scan.azimuth_times[0]) / sweep])
    assert latest == scan.azimuth_times[100]
    with pytest.raises(ValueError, match="k must be"):
        strongest_returns(scan, k=0, threshold=0.5)


def test_strongest_bins_break_ties_towards_the_sensor_and_come_in_range_order() -> None:
    power = np.zeros((2, 50), np.uint8)
    power[0, [30, 10, 20, 40]] = [255, 255, 255, 200]
    power[1, [5, 45]] = [90, 91]
    assert strongest_bins(power, 2).tolist() == [[10, 20], [5, 45]]
    # the k strongest are the first k of the 2k strongest, whatever the ties
    assert strongest_bins(power, 3)[0].tolist() == [10, 20, 30]


def test_kiss_icp_tracks_the_known_motion(drive: Path) -> None:
    result = run_kiss_icp(open_sequence(drive), workers=1)
    assert result.n_scans == N_SCANS and len(result.poses) == N_SCANS
    poses = result.poses
    # the step from rest to 4 m/s (no real car does that) upsets its
    # constant-velocity prediction for a few scans; after that it tracks
    settled = slice(N_SCANS - 10, None)
    x, y, _ = true_pose(poses.t)
    assert np.hypot(poses.x - x, poses.y - y)[settled].max() < 0.25
    # each pose is dated at its latest return: dating it at the sweep's middle instead is worse
    mx, my, _ = true_pose(poses.t - PERIOD / 2)
    assert np.hypot(poses.x - x, poses.y - y)[settled].mean() < 0.5 * np.hypot(poses.x - mx, poses.y - my)[settled].mean()
