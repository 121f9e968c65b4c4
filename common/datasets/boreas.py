"""Boreas (Navtech CIR304-H + Applanix): reader and writer.

Layout (a sequence folder, as ``pyboreas`` reads it)::

    radar/<t>.png               Navtech rows (Oxford layout), µs stamps; name = stamp of row 199
    applanix/radar_poses.csv    one pose of the radar per scan, ENU
    applanix/imu_raw.csv        raw IMU (IMU frame), or
    applanix/imu.csv            IMU from the post-processed solution (Applanix frame)
    calib/T_applanix_lidar.txt, calib/T_radar_lidar.txt   4x4 extrinsics

Conversions (checked against pyboreas ``utils/radar.py``, ``utils/utils.py``,
``data/calib.py``):

* range resolution by the file-name date, as ``load_radar`` does: 0.0596 m up
  to 2021-09-21 (unix 1632182400), 0.04381 m after; range offset -0.31 m
  (``Calib.radar_offset``); the width must match that firmware's bin count;
* ``radar_poses.csv``: ``T_enu_radar`` is built from (heading, pitch, roll)
  about the radar frame (x fwd, y right, z down: roll is about pi). The body
  x axis is the radar x axis, and its horizontal direction is exactly the
  heading whatever the roll and pitch, so body yaw = heading, position =
  (easting, northing). ``GPSTime`` is µs in the dataset; the shared real
  sample carries ns: told apart by magnitude;
* IMU: rotated into the body frame with
  ``R_body_applanix = R_body_radar @ inv(T_applanix_lidar @ inv(T_radar_lidar))``.
  Lever-arm terms (the radar sits under a metre from the Applanix origin) are
  not added: the yaw rate is the same everywhere on a rigid body, and the
  centripetal term w^2 r stays below 0.05 m/s^2 at urban yaw rates
  (< 0.2 rad/s), under the accelerometer noise the filter assumes; adding
  the angular-acceleration term would need a differentiated gyro.
  ``imu.csv`` has gravity removed; ``imu_raw.csv`` does not, which only
  affects the horizontal axes through road tilt.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .base import DatasetError, ImuSeries, PoseSeries, RadarScan, SequenceReader, SequenceWriter
from .constants import (
    BOREAS_NEW,
    BOREAS_NOMINAL_T_APPLANIX_LIDAR,
    BOREAS_NOMINAL_T_RADAR_LIDAR,
    BOREAS_OLD,
    BOREAS_R_IMU_APPLANIX,
    BOREAS_RESOLUTION_SWITCH_UNIX,
    R_BODY_RADAR,
    RadarGeometry,
)
from .csvrows import read_rows_or_report, write_rows
from .navtech_png import encode_rows
from .oxford import decode_navtech_scan, navtech_rows_of, sorted_scans, stamp_of
from .png import write_gray_png

POSE_COLUMNS = (
    "GPSTime",
    "easting",
    "northing",
    "altitude",
    "vel_east",
    "vel_north",
    "vel_up",
    "roll",
    "pitch",
    "heading",
    "angvel_z",
    "angvel_y",
    "angvel_x",
)
IMU_COLUMNS = ("GPSTime", "angvel_z", "angvel_y", "angvel_x", "accelz", "accely", "accelx")
#: GPSTime above this is nanoseconds (µs stamps of any date this century are ~1.6e15)
_NS_THRESHOLD = 10**17


def geometry_at(stamp_us: int) -> RadarGeometry:
    """The radar firmware in use at a scan's time (pyboreas' ``load_radar`` rule:
    strictly after the switch second)."""
    return BOREAS_NEW if stamp_us / 1e6 > BOREAS_RESOLUTION_SWITCH_UNIX else BOREAS_OLD


def rigid_inverse(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a 4x4 rigid transform as [R^T, -R^T p] (exact for the
    permutation rotations the writer stores, unlike a general matrix inverse)."""
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def read_transform(path: Path) -> NDArray[np.float64]:
    """A 4x4 calibration matrix file (white-space separated, as the dataset ships)."""
    try:
        matrix = np.loadtxt(path, dtype=np.float64)
    except FileNotFoundError:
        raise DatasetError(f"{path}: file not found") from None
    except ValueError as err:
        raise DatasetError(f"{path}: not a numeric matrix ({err})") from None
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise DatasetError(f"{path}: expected a finite 4x4 matrix, got shape {matrix.shape}")
    return matrix


def body_from_applanix(calib: Path) -> NDArray[np.float64]:
    """Rotation taking Applanix-frame vectors into the body frame."""
    t_applanix_radar = read_transform(calib / "T_applanix_lidar.txt") @ rigid_inverse(read_transform(calib / "T_radar_lidar.txt"))
    return np.asarray(R_BODY_RADAR) @ t_applanix_radar[:3, :3].T


def stamps_to_seconds(stamps: NDArray[np.int64]) -> tuple[NDArray[np.float64], int]:
    """GPSTime column to seconds, and the units per second found (1e6 or 1e9)."""
    per_second = 10**9 if int(stamps[0]) > _NS_THRESHOLD else 10**6
    return stamps.astype(np.float64) / per_second, per_second


class BoreasReader(SequenceReader):
    """Reads a Boreas sequence folder."""

    format_name = "boreas"

    def scan_paths(self) -> list[Path]:
        return sorted_scans(self.root / "radar")

    @classmethod
    def decode_scan(cls, data: bytes, path: Path, max_range: float | None = None) -> RadarScan:
        return decode_navtech_scan(data, path, geometry_at(stamp_of(path)), "Boreas", max_range)

    def scan_time(self, path: Path) -> float:
        """The file name: Boreas names a scan by the stamp of its middle
        azimuth (row 199), the library's scan time, so no decode is needed."""
        return stamp_of(path) / 1e6

    def imu(self) -> ImuSeries | None:
        """``applanix/imu_raw.csv`` if present (the raw sensor), else ``imu.csv``."""
        raw = self.root / "applanix" / "imu_raw.csv"
        path = raw if raw.exists() else self.root / "applanix" / "imu.csv"
        rows = read_rows_or_report(path, IMU_COLUMNS, self.report, header=True)
        if rows is None:
            return None
        try:
            rotation = body_from_applanix(self.root / "calib")
        except DatasetError as err:
            self.report.problem(f"{err}: cannot rotate {path} into the body frame")
            return None
        if path == raw:
            rotation = rotation @ np.asarray(BOREAS_R_IMU_APPLANIX).T
        gyro = rows.values[:, [3, 2, 1]] @ rotation.T
        accel = rows.values[:, [6, 5, 4]] @ rotation.T
        return ImuSeries(rows.values[:, 0].copy(), gyro[:, 2].copy(), accel[:, 0].copy(), accel[:, 1].copy())

    def ground_truth(self) -> PoseSeries | None:
        """Radar (body) poses in ENU; ``stamps`` = the raw ``GPSTime`` column."""
        rows = read_rows_or_report(self.root / "applanix" / "radar_poses.csv", POSE_COLUMNS, self.report, header=True, int_columns=(0,))
        if rows is None:
            return None
        stamps = rows.ints[:, 0].copy()
        t, _ = stamps_to_seconds(stamps)
        heading = rows.values[:, 9]
        yaw = np.where(np.abs(heading) <= np.pi, heading, (heading + np.pi) % (2 * np.pi) - np.pi)
        return PoseSeries(t, rows.values[:, 1].copy(), rows.values[:, 2].copy(), yaw, stamps)


class BoreasWriter(SequenceWriter):
    """Writes the Boreas layout (the inverse of :class:`BoreasReader`), with
    the nominal calibration of ``constants.BOREAS_NOMINAL_*``."""

    format_name = "boreas"

    def write_scan(self, scan: RadarScan) -> Path:
        middle = scan.n_azimuths // 2 - 1
        stamp = int(np.rint(scan.azimuth_times[middle] * 1e6))
        rows = navtech_rows_of(scan, geometry_at(stamp), "Boreas")
        path = self.root / "radar" / f"{int(rows.timestamps_us[middle])}.png"
        write_gray_png(path, encode_rows(rows))
        return path

    def write_imu(self, imu: ImuSeries) -> None:
        """``applanix/imu.csv`` in the Applanix frame (roll/pitch rates and
        vertical acceleration, absent from the body-frame series, are 0)."""
        self._write_calib()
        to_applanix = body_from_applanix(self.root / "calib").T
        n = len(imu)
        zeros = np.zeros(n)
        gyro = np.c_[zeros, zeros, imu.wz] @ to_applanix.T
        accel = np.c_[imu.ax, imu.ay, zeros] @ to_applanix.T
        rows = (
            (float(imu.t[k]), gyro[k, 2], gyro[k, 1], gyro[k, 0], accel[k, 2], accel[k, 1], accel[k, 0]) for k in range(n)
        )
        write_rows(self.root / "applanix" / "imu.csv", rows, IMU_COLUMNS)

    def write_ground_truth(self, gt: PoseSeries) -> None:
        """``applanix/radar_poses.csv`` with µs ``GPSTime`` (``stamps`` if
        given, else the rounded ``t``): roll = pi (the radar looks down the
        body z axis), pitch 0, heading = yaw; velocities and the radar-frame
        yaw rate (z down: minus the body's) by finite differences."""
        stamps = np.asarray(gt.stamps, np.int64) if len(gt.stamps) == len(gt) else np.rint(np.asarray(gt.t) * 1e6).astype(np.int64)
        if len(gt) >= 2:
            vel_e, vel_n = np.gradient(gt.x, gt.t), np.gradient(gt.y, gt.t)
            yaw_rate = np.gradient(np.unwrap(gt.yaw), gt.t)
        else:
            vel_e = vel_n = yaw_rate = np.zeros(len(gt))
        rows = (
            (int(stamps[k]), float(gt.x[k]), float(gt.y[k]), 0.0, float(vel_e[k]), float(vel_n[k]), 0.0, float(np.pi), 0.0,
             float(gt.yaw[k]), float(-yaw_rate[k]), 0.0, 0.0)
            for k in range(len(gt))
        )
        write_rows(self.root / "applanix" / "radar_poses.csv", rows, POSE_COLUMNS)

    def finish(self) -> None:
        self._write_calib()

    def _write_calib(self) -> None:
        calib = self.root / "calib"
        calib.mkdir(parents=True, exist_ok=True)
        np.savetxt(calib / "T_applanix_lidar.txt", np.asarray(BOREAS_NOMINAL_T_APPLANIX_LIDAR))
        np.savetxt(calib / "T_radar_lidar.txt", np.asarray(BOREAS_NOMINAL_T_RADAR_LIDAR))

