"""MulRan (Navtech CIR204-H + Xsens): reader and writer.

Layout (a sequence folder)::

    sensor_data/radar/polar/<t_ns>.png   3360 rows (range) x 400 columns (azimuth), no metadata
    sensor_data/navtech_top_stamp.csv    one t_ns per scan: the dataset's scan index
    sensor_data/xsens_imu.csv            no header, 17 columns (t_ns, quaternion, euler,
                                         gyro, accel, magnetometer); legacy files: 8
    global_pose.csv                      no header, t_ns + 3x4 world-from-base, row-major

Conversions: a scan's stamp marks the END of the sweep and the PNG carries
no per-azimuth metadata, so azimuth i is placed at
``t_end - (399 - i) * 0.625 ms`` and angle ``i / 400 * 2 pi`` (clockwise, as
the sensor spins); the scan time is azimuth 199 (library convention), 0.125 s
before the stamp. Stamps are integer nanoseconds, converted with Python's
correctly rounded int division so that the writer recovers them exactly.

The body frame is the radar's (FLU; base -> radar: (1.50, -0.04, 1.97) m,
yaw 0.9 deg). IMU (base -> IMU: (-0.07, 0, 1.70) m, no rotation): gyro and
accelerometer rotated by the radar's yaw; gravity, which the raw Xsens
accelerometer includes, is removed with the sensor's orientation
quaternion, so road tilt does not leak into ax, ay. Lever arms are not
added (see boreas.py for why). Ground truth is the radar's pose,
``T_world_base @ T_base_radar``, yaw = direction of its x axis.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .base import DatasetError, ImuSeries, PoseSeries, RadarScan, SequenceReader, SequenceWriter
from .constants import GRAVITY, MULRAN, MULRAN_AZIMUTH_PERIOD_NS, MULRAN_BASE_IMU, MULRAN_BASE_RADAR
from .csvrows import count_columns, read_rows_or_report, write_rows
from .boreas import rigid_inverse
from .oxford import check_geometry, sorted_scans, stamp_of
from .png import decode_gray_png, write_gray_png
from .png_fast import image_size

IMU_COLUMNS = ("t_ns", "qx", "qy", "qz", "qw", "ex", "ey", "ez", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz")
LEGACY_IMU_COLUMNS = 8
POSE_COLUMNS = ("t_ns",) + tuple(f"T{r}{c}" for r in range(3) for c in range(4))
_MIDDLE = MULRAN.n_azimuths // 2 - 1


def azimuth_time(end_ns: int, i: int) -> float:
    """Time of azimuth ``i`` of a sweep stamped ``end_ns`` at its end."""
    return (end_ns - (MULRAN.n_azimuths - 1 - i) * MULRAN_AZIMUTH_PERIOD_NS) / 10**9


def sweep_times(end_ns: int) -> tuple[float, NDArray[np.float64]]:
    """(scan time, per-azimuth times) of a sweep stamped ``end_ns`` at its end."""
    times = np.array([azimuth_time(end_ns, i) for i in range(MULRAN.n_azimuths)])
    return float(times[_MIDDLE]), times


def to_ns(seconds: float) -> int:
    """The nanosecond stamp nearest a time; exact inverse of ``ns / 10**9``
    (the float is expanded to its exact rational value before rounding)."""
    return round(Fraction(seconds) * 10**9)


def end_stamp(scan_time: float) -> int:
    """Inverse of :func:`sweep_times`: the end stamp whose scan time is ``scan_time``."""
    return to_ns(scan_time) + (MULRAN.n_azimuths - 1 - _MIDDLE) * MULRAN_AZIMUTH_PERIOD_NS


def azimuth_grid() -> NDArray[np.float64]:
    """The fixed azimuth angles of a MulRan sweep (radians, clockwise)."""
    return np.arange(MULRAN.n_azimuths, dtype=np.float64) / MULRAN.n_azimuths * 2.0 * np.pi


def yaw_matrix(yaw: float) -> NDArray[np.float64]:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def base_from_sensor(extrinsic: tuple[float, float, float, float]) -> NDArray[np.float64]:
    """4x4 ``T_base_sensor`` from (x, y, z, yaw in degrees)."""
    x, y, z, yaw_deg = extrinsic
    t = np.eye(4)
    t[:3, :3] = yaw_matrix(np.deg2rad(yaw_deg))
    t[:3, 3] = (x, y, z)
    return t


def body_from_imu() -> NDArray[np.float64]:
    """Rotation taking IMU-frame vectors into the body (radar) frame."""
    return (rigid_inverse(base_from_sensor(MULRAN_BASE_RADAR)) @ base_from_sensor(MULRAN_BASE_IMU))[:3, :3]


def quaternion_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (n, 3, 3) of (n, 4) quaternions (x, y, z, w), normalised."""
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


class MulranReader(SequenceReader):
    """Reads a MulRan sequence folder."""

    format_name = "mulran"
    geometry = MULRAN

    def scan_paths(self) -> list[Path]:
        """Scans listed in ``navtech_top_stamp.csv`` (a listed scan whose PNG is
        missing is reported when read); without the index, the PNGs found."""
        folder = self.root / "sensor_data" / "radar" / "polar"
        index = self.root / "sensor_data" / "navtech_top_stamp.csv"
        if not index.exists():
            return sorted_scans(folder)
        rows = read_rows_or_report(index, ("t_ns",), self.report, header=False, int_columns=(0,))
        if rows is None:
            return sorted_scans(folder)
        return [folder / f"{stamp}.png" for stamp in rows.ints[:, 0]]

    @classmethod
    def decode_scan(cls, data: bytes, path: Path, max_range: float | None = None) -> RadarScan:
        end_ns = stamp_of(path)
        image = decode_gray_png(data, path, rows=cls.geometry.bins_within(max_range))  # a row per range bin
        expected = (cls.geometry.n_bins, cls.geometry.n_azimuths)
        height, width = image_size(data)
        if (height, width) != expected:
            raise DatasetError(
                f"{path}: image is {height} x {width}, a MulRan scan is {expected[0]} x {expected[1]} "
                f"({cls.geometry.n_bins} range bins x {cls.geometry.n_azimuths} azimuths)"
            )
        timestamp, times = sweep_times(end_ns)
        return RadarScan(
            timestamp=timestamp,
            azimuth_times=times,
            azimuths=azimuth_grid(),
            power=np.ascontiguousarray(image.T),
            range_resolution=cls.geometry.range_resolution,
            range_offset=cls.geometry.range_offset,
            source=str(path),
            doppler_beta=cls.geometry.doppler_beta,
        )

    def scan_time(self, path: Path) -> float:
        """From the file name (the sweep's end stamp): MulRan's azimuths are
        evenly spaced, so the middle one's time needs no decode."""
        return azimuth_time(stamp_of(path), _MIDDLE)

    def imu(self) -> ImuSeries | None:
        path = self.root / "sensor_data" / "xsens_imu.csv"
        try:
            columns = count_columns(path)
        except DatasetError as err:
            self.report.problem(str(err))
            return None
        if columns == LEGACY_IMU_COLUMNS:
            self.report.problem(
                f"{path}: legacy 8-column file (time, orientation quaternion, euler angles): it has no raw "
                "gyro or accelerometer, so this sequence has no IMU; use the 17-column xsens_imu.csv"
            )
            return None
        rows = read_rows_or_report(path, IMU_COLUMNS, self.report, header=False, int_columns=(0,))
        if rows is None:
            return None
        values, stamps = rows.values, rows.ints[:, 0]
        degenerate = np.linalg.norm(values[:, 1:5], axis=1) < 0.5  # a unit quaternion is needed for gravity
        for line in rows.lines[degenerate]:
            self.report.problem(f"{path}: line {line}: orientation quaternion is not a rotation (norm < 0.5)")
        values, stamps = values[~degenerate], stamps[~degenerate]
        if not len(values):
            return None
        world_imu = quaternion_matrix(values[:, 1:5])
        gravity = world_imu[:, 2, :] * GRAVITY  # world up, seen from the IMU: R^T e_z
        specific = values[:, 11:14] - gravity
        body_imu = body_from_imu()
        gyro = values[:, 8:11] @ body_imu.T
        accel = specific @ body_imu.T
        t = np.array([int(v) / 10**9 for v in stamps])
        return ImuSeries(t, gyro[:, 2].copy(), accel[:, 0].copy(), accel[:, 1].copy())

    def ground_truth(self) -> PoseSeries | None:
        rows = read_rows_or_report(self.root / "global_pose.csv", POSE_COLUMNS, self.report, header=False, int_columns=(0,))
        if rows is None:
            return None
        n = len(rows)
        world_base = np.tile(np.eye(4), (n, 1, 1))
        world_base[:, :3, :] = rows.values[:, 1:].reshape(n, 3, 4)
        world_radar = world_base @ base_from_sensor(MULRAN_BASE_RADAR)
        stamps = rows.ints[:, 0].copy()
        t = np.array([int(v) / 10**9 for v in stamps])
        yaw = np.arctan2(world_radar[:, 1, 0], world_radar[:, 0, 0])
        return PoseSeries(t, world_radar[:, 0, 3].copy(), world_radar[:, 1, 3].copy(), yaw, stamps)


class MulranWriter(SequenceWriter):
    """Writes the MulRan layout (the inverse of :class:`MulranReader`)."""

    format_name = "mulran"
    geometry = MULRAN

    def __init__(self, root: str | Path) -> None:
        super().__init__(root)
        self._stamps: list[int] = []

    def write_scan(self, scan: RadarScan) -> Path:
        """The PNG stores power only: the scan's azimuths and per-azimuth
        times must be MulRan's fixed grid (within 1 µs and 1e-9 rad), since
        the reader rebuilds them from the stamp. The end stamp is recovered
        from the float scan time (to the nearest ns; a float second at this
        epoch resolves ~240 ns), so a scan built with
        ``sweep_times(end_stamp(t))`` comes back bit for bit."""
        check_geometry(scan, self.geometry, "MulRan")
        end_ns = end_stamp(scan.timestamp)
        _, times = sweep_times(end_ns)
        if not np.allclose(scan.azimuth_times, times, rtol=0.0, atol=1e-6):
            raise ValueError("MulRan stores no per-azimuth times: azimuth_times must be evenly spaced at 0.625 ms around the scan time")
        if not np.allclose(scan.azimuths, azimuth_grid(), rtol=0.0, atol=1e-9):
            raise ValueError("MulRan stores no azimuths: they must be i / 400 * 2 pi")
        path = self.root / "sensor_data" / "radar" / "polar" / f"{end_ns}.png"
        write_gray_png(path, np.ascontiguousarray(np.asarray(scan.power, np.uint8).T))
        self._stamps.append(end_ns)
        return path

    def write_imu(self, imu: ImuSeries) -> None:
        """17-column ``xsens_imu.csv``: level orientation (identity quaternion,
        so the reader removes gravity from z only), gravity added back on z,
        roll/pitch rates 0, magnetometer 0."""
        imu_body = body_from_imu().T
        n = len(imu)
        zeros = np.zeros(n)
        gyro = np.c_[zeros, zeros, imu.wz] @ imu_body.T
        accel = np.c_[imu.ax, imu.ay, zeros] @ imu_body.T
        stamps = [to_ns(float(v)) for v in imu.t]
        rows = (
            (stamps[k], 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, gyro[k, 0], gyro[k, 1], gyro[k, 2],
             accel[k, 0], accel[k, 1], accel[k, 2] + GRAVITY, 0.0, 0.0, 0.0)
            for k in range(n)
        )
        write_rows(self.root / "sensor_data" / "xsens_imu.csv", rows)

    def write_ground_truth(self, gt: PoseSeries) -> None:
        """``global_pose.csv``: the base pose ``T_world_radar @ inv(T_base_radar)``
        (radar at its mounting height above a level base)."""
        radar_base = rigid_inverse(base_from_sensor(MULRAN_BASE_RADAR))
        rows = []
        for k in range(len(gt)):
            world_radar = np.eye(4)
            world_radar[:3, :3] = yaw_matrix(float(gt.yaw[k]))
            world_radar[:3, 3] = (gt.x[k], gt.y[k], MULRAN_BASE_RADAR[2])
            world_base = world_radar @ radar_base
            stamp = int(gt.stamps[k]) if len(gt.stamps) == len(gt) else to_ns(float(gt.t[k]))
            rows.append((stamp, *(float(v) for v in world_base[:3, :].reshape(-1))))
        write_rows(self.root / "global_pose.csv", rows)

    def finish(self) -> None:
        """``navtech_top_stamp.csv``: the end stamp of every written scan."""
        write_rows(self.root / "sensor_data" / "navtech_top_stamp.csv", ((s,) for s in sorted(self._stamps)))
