"""Oxford Radar RobotCar: reader and writer, plus the Navtech scan <-> PNG step
that Boreas shares (Boreas kept Oxford's PNG row layout; pyboreas' own
``load_radar`` says it decodes "an Oxford Radar RobotCar Dataset example").

Layout (a sequence folder)::

    radar/<t>.png             400 rows x (11 + 3768) columns, row layout in navtech_png
    radar.timestamps          "<t> <valid>" per scan: the dataset's scan index
    gt/radar_odometry.csv     relative motion between consecutive scans

The real sample in ``shared/data/oxford-tiny`` keeps ``radar_odometry.csv`` at
the folder top; both places are read.

Conventions converted here: the file name is the stamp of the FIRST azimuth
(the library's scan time is the middle azimuth, row 199); the ground truth is
the motion from the earlier scan (``destination``) to the later (``source``)
in the radar frame (x forward, y right, z down), chained here into FLU poses
(y left, counter-clockwise yaw) starting at the identity. Oxford has no raw IMU.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry import compose, relative
from .base import DatasetError, ImuSeries, PoseSeries, RadarScan, SequenceReader, SequenceWriter
from .constants import NAVTECH_ENCODER_SIZE, NAVTECH_META_COLUMNS, OXFORD, RadarGeometry
from .csvrows import read_rows_or_report, write_rows
from .navtech_png import NavtechRows, decode_rows, encode_rows
from .png import decode_gray_png, write_gray_png
from .png_fast import image_size

ODOMETRY_COLUMNS = (
    "source_timestamp",
    "destination_timestamp",
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "yaw",
    "source_radar_timestamp",
    "destination_radar_timestamp",
)
_VALID = 255


def stamp_of(path: Path) -> int:
    """The integer stamp a scan file is named by."""
    try:
        return int(path.stem)
    except ValueError:
        raise DatasetError(f"{path}: file name is not an integer timestamp") from None


def sorted_scans(folder: Path) -> list[Path]:
    """``*.png`` in ``folder`` in time order (by the stamp in the name)."""
    paths = [p for p in folder.glob("*.png") if p.stem.isdigit()]
    return sorted(paths, key=lambda p: int(p.stem))


def decode_navtech_scan(data: bytes, path: Path, geometry: RadarGeometry, dataset: str, max_range: float | None = None) -> RadarScan:
    """Decode a Navtech PNG's bytes (Oxford/Boreas rows, from ``path``) into a :class:`RadarScan`,
    its power only out to ``max_range`` m (None: all bins; see :meth:`SequenceReader.read_scan`).

    The scan time is the stamp of row ``n_azimuths // 2 - 1`` (library
    convention); per-azimuth times are the rows' microsecond stamps.
    """
    image = decode_gray_png(data, path, columns=NAVTECH_META_COLUMNS + geometry.bins_within(max_range))
    expected = (geometry.n_azimuths, NAVTECH_META_COLUMNS + geometry.n_bins)
    height, width = image_size(data)
    if (height, width) != expected:
        raise DatasetError(
            f"{path}: image is {height} x {width}, a {dataset} scan is "
            f"{expected[0]} x {expected[1]} ({geometry.n_azimuths} azimuths, "
            f"{NAVTECH_META_COLUMNS} metadata columns + {geometry.n_bins} range bins)"
        )
    rows = decode_rows(image, path)
    times = rows.timestamps_us.astype(np.float64) / 1e6  # exact: µs stamps < 2**53
    return RadarScan(
        timestamp=float(times[geometry.n_azimuths // 2 - 1]),
        azimuth_times=times,
        azimuths=rows.azimuths,
        power=rows.power,
        range_resolution=geometry.range_resolution,
        range_offset=geometry.range_offset,
        source=str(path),
        doppler_beta=geometry.doppler_beta,
    )


def navtech_rows_of(scan: RadarScan, geometry: RadarGeometry, dataset: str) -> NavtechRows:
    """Inverse of :func:`decode_navtech_scan`: the rows to encode.

    Times are rounded to the microsecond and azimuths to the 5600-count
    encoder, as the sensor stores them; a scan already on those grids (every
    scan a reader yields) comes back bit for bit.
    """
    check_geometry(scan, geometry, dataset)
    stamps = np.rint(np.asarray(scan.azimuth_times, np.float64) * 1e6).astype(np.int64)
    counts = np.rint(np.asarray(scan.azimuths, np.float64) / (2.0 * np.pi) * NAVTECH_ENCODER_SIZE).astype(np.int64)
    encoder = (counts % NAVTECH_ENCODER_SIZE).astype(np.uint16)
    valid = np.full(scan.n_azimuths, _VALID, np.uint8)
    return NavtechRows(stamps, encoder, valid, np.asarray(scan.power, np.uint8))


def check_geometry(scan: RadarScan, geometry: RadarGeometry, dataset: str) -> None:
    """A writer refuses a scan its format cannot store (wrong shape or bins)."""
    if scan.power.shape != (geometry.n_azimuths, geometry.n_bins):
        raise ValueError(
            f"a {dataset} scan has {geometry.n_azimuths} azimuths x {geometry.n_bins} bins, got {scan.power.shape}"
        )
    if scan.range_resolution != geometry.range_resolution or scan.range_offset != geometry.range_offset:
        raise ValueError(
            f"a {dataset} scan has range resolution {geometry.range_resolution} m and offset "
            f"{geometry.range_offset} m, got {scan.range_resolution} and {scan.range_offset}"
        )
    if scan.power.dtype != np.uint8:
        raise ValueError(f"scan power must be uint8 (8-bit log power), got {scan.power.dtype}")


def frd_to_flu(x: float, y: float, yaw: float) -> tuple[float, float, float]:
    """A planar motion in the radar frame (x fwd, y right, z down) expressed
    in the body frame (x fwd, y left, z up): y and yaw change sign. Its own
    inverse."""
    return (x, -y, -yaw)


class OxfordReader(SequenceReader):
    """Reads an Oxford Radar RobotCar sequence folder."""

    format_name = "oxford"
    geometry = OXFORD

    def scan_paths(self) -> list[Path]:
        """Scans listed in ``radar.timestamps`` (a listed scan whose file is
        missing is reported when read); without the index, the PNGs found."""
        index = self.root / "radar.timestamps"
        if not index.exists():
            return sorted_scans(self.root / "radar")
        rows = read_rows_or_report(index, ("timestamp", "valid"), self.report, header=False, int_columns=(0,), delimiter=None)
        if rows is None:
            return sorted_scans(self.root / "radar")
        return [self.root / "radar" / f"{stamp}.png" for stamp in rows.ints[:, 0]]

    @classmethod
    def decode_scan(cls, data: bytes, path: Path, max_range: float | None = None) -> RadarScan:
        stamp_of(path)
        return decode_navtech_scan(data, path, cls.geometry, "Oxford", max_range)

    def imu(self) -> ImuSeries | None:
        """Oxford Radar RobotCar ships no raw IMU."""
        return None

    def odometry_path(self) -> Path:
        """``gt/radar_odometry.csv`` as the dataset ships it, else the file at the top."""
        shipped = self.root / "gt" / "radar_odometry.csv"
        return shipped if shipped.exists() or not (self.root / "radar_odometry.csv").exists() else self.root / "radar_odometry.csv"

    def ground_truth(self) -> PoseSeries | None:
        """Chain the relative motions into body poses, the first scan at the
        identity. ``t`` is the odometry's own (mid-sweep) time of each pose,
        ``stamps`` the radar scan stamp (file name) it belongs to.

        A chain that breaks (a bad or missing row) cannot place the later
        poses in the same frame: the series ends there, and the break is reported.
        """
        path = self.odometry_path()
        rows = read_rows_or_report(path, ODOMETRY_COLUMNS, self.report, header=True, int_columns=(0, 1, 8, 9))
        if rows is None:
            return None
        times = [int(rows.ints[0, 1])]
        stamps = [int(rows.ints[0, 3])]
        poses = [(0.0, 0.0, 0.0)]
        for k in range(len(rows)):
            source, dest, source_radar, dest_radar = (int(v) for v in rows.ints[k])
            if dest_radar != stamps[-1]:
                self.report.problem(
                    f"{path}: line {rows.lines[k]}: motion starts at scan {dest_radar}, but the chain is at scan "
                    f"{stamps[-1]}; ground truth ends there"
                )
                break
            x, y, _, _, _, yaw = rows.values[k, 2:8]
            poses.append(compose(poses[-1], frd_to_flu(float(x), float(y), float(yaw))))
            times.append(source)
            stamps.append(source_radar)
        arr = np.asarray(poses, np.float64)
        return PoseSeries(
            t=np.asarray(times, np.float64) / 1e6,
            x=arr[:, 0],
            y=arr[:, 1],
            yaw=arr[:, 2],
            stamps=np.asarray(stamps, np.int64),
        )


class OxfordWriter(SequenceWriter):
    """Writes the Oxford layout (the inverse of :class:`OxfordReader`)."""

    format_name = "oxford"
    geometry = OXFORD

    def __init__(self, root: str | Path) -> None:
        super().__init__(root)
        self._stamps: list[int] = []

    def write_scan(self, scan: RadarScan) -> Path:
        rows = navtech_rows_of(scan, self.geometry, "Oxford")
        path = self.root / "radar" / f"{int(rows.timestamps_us[0])}.png"
        write_gray_png(path, encode_rows(rows))
        self._stamps.append(int(rows.timestamps_us[0]))
        return path

    def write_imu(self, imu: ImuSeries) -> None:
        raise ValueError("Oxford Radar RobotCar sequences have no IMU file; write boreas or mulran for radar + IMU")

    def write_ground_truth(self, gt: PoseSeries) -> None:
        """Relative motions between consecutive poses, in the radar frame.

        ``t`` goes to the odometry time columns (µs) and ``stamps`` (or, if
        empty, the rounded ``t``) to the radar scan columns. The reader chains
        them back: poses agree to float round-off (not bit for bit: the
        format stores relative motions).
        """
        times = np.rint(np.asarray(gt.t) * 1e6).astype(np.int64)
        scans = np.asarray(gt.stamps, np.int64) if len(gt.stamps) == len(gt) else times
        rows = []
        for k in range(1, len(gt)):
            a = (float(gt.x[k - 1]), float(gt.y[k - 1]), float(gt.yaw[k - 1]))
            b = (float(gt.x[k]), float(gt.y[k]), float(gt.yaw[k]))
            x, y, yaw = frd_to_flu(*relative(a, b))
            rows.append((int(times[k]), int(times[k - 1]), x, y, 0.0, 0.0, 0.0, yaw, int(scans[k]), int(scans[k - 1])))
        write_rows(self.root / "gt" / "radar_odometry.csv", rows, ODOMETRY_COLUMNS)

    def finish(self) -> None:
        """``radar.timestamps``: every written scan, flagged valid (1)."""
        index = self.root / "radar.timestamps"
        index.parent.mkdir(parents=True, exist_ok=True)
        index.write_text("".join(f"{stamp} 1\n" for stamp in sorted(self._stamps)))
