"""The one interface every dataset reader implements, and the records it yields.

Why one interface: the odometry, the offline runner, the replay service and the
simulator's round-trip tests all consume the same three streams (radar scans,
IMU samples, ground-truth poses), whatever the dataset. The datasets differ in
file layout, time units, scan-time meaning and frames; each reader converts to
the conventions below, so nothing downstream knows which dataset it reads.

Conventions (fixed for the whole library):

* times are float seconds since the UNIX epoch;
* ``RadarScan.timestamp`` is the time of the middle azimuth of the sweep
  (row ``n_azimuths // 2 - 1``, which is Boreas' file-name row 199 of 400);
* the body frame is the radar frame turned to x forward, y left, z up, yaw
  counter-clockwise positive; IMU samples and ground truth are expressed in it
  with the dataset's extrinsics applied;
* ``RadarScan.azimuths`` keep the sensor's own angle (radians, clockwise from
  forward as the Navtech spins): the polar-to-cartesian step owns that
  convention.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray


#: the file fdrio's simulator leaves in the root of every sequence it writes
#: (its configuration and seed). Why: a simulated drive has the real layout,
#: so without it a simulated result could be taken for a real-data one
SIMULATED_MARKER = "fdrio_simulated.json"


def is_simulated(path: str | Path) -> bool:
    """True when ``path`` is, or lies inside, a sequence fdrio's simulator
    wrote (a sequence folder, or a file in one such as its ground truth)."""
    path = Path(path).resolve()
    return any((folder / SIMULATED_MARKER).is_file() for folder in (path, *path.parents))


def labelled(name: str, simulated: bool) -> str:
    """A sequence name as printed in tables: ``"<name> (simulated)"`` for a simulated one."""
    return f"{name} (simulated)" if simulated else name


class DatasetError(ValueError):
    """A dataset file is missing, malformed or inconsistent.

    The message always names the file (and the row, where there is one) and
    says what is wrong, so a user can find and fix the bad item.
    """


@dataclass(frozen=True)
class RadarScan:
    """One polar sweep of a spinning radar, as decoded from the dataset."""

    timestamp: float
    azimuth_times: NDArray[np.float64]
    azimuths: NDArray[np.float64]
    power: NDArray[np.uint8]
    range_resolution: float
    range_offset: float
    source: str = ""
    #: the sensor's Doppler range shift per m/s of closing speed, seconds
    #: (:class:`~fdrio.datasets.constants.RadarGeometry`): a sensor fact
    #: like the range resolution, which the de-skew undoes; 0: none known
    doppler_beta: float = 0.0

    @property
    def n_azimuths(self) -> int:
        return int(self.power.shape[0])

    @property
    def n_bins(self) -> int:
        return int(self.power.shape[1])


@dataclass(frozen=True)
class ImuSeries:
    """IMU samples in the body frame: yaw rate (rad/s), forward and lateral
    acceleration (m/s^2), gravity removed from the horizontal axes."""

    t: NDArray[np.float64]
    wz: NDArray[np.float64]
    ax: NDArray[np.float64]
    ay: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def slice(self, t0: float, t1: float) -> "ImuSeries":
        """Samples with ``t0 <= t <= t1`` (the paper clips the IMU to the radar span)."""
        keep = (self.t >= t0) & (self.t <= t1)
        return ImuSeries(self.t[keep], self.wz[keep], self.ax[keep], self.ay[keep])


@dataclass(frozen=True)
class PoseSeries:
    """Planar poses of the body frame in a world frame (x, y in metres, yaw in
    radians, counter-clockwise), with the dataset's own integer stamps kept so
    that outputs keyed by them (the Boreas benchmark file) can be written."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    yaw: NDArray[np.float64]
    stamps: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass
class InputReport:
    """What a reader skipped, so a run can say so at the end instead of dying.

    In strict mode the first problem raises :class:`DatasetError`; otherwise the
    bad item is skipped, counted and its message kept.
    """

    strict: bool = False
    problems: list[str] = field(default_factory=list)

    def problem(self, message: str) -> None:
        if self.strict:
            raise DatasetError(message)
        self.problems.append(message)

    @property
    def skipped(self) -> int:
        return len(self.problems)

    def summary(self) -> str:
        if not self.problems:
            return "no bad input"
        head = "\n  ".join(self.problems[:10])
        more = f"\n  ... and {len(self.problems) - 10} more" if len(self.problems) > 10 else ""
        return f"skipped {len(self.problems)} bad item(s):\n  {head}{more}"


class SequenceReader(abc.ABC):
    """Opens one sequence folder laid out as the dataset ships it."""

    #: short name of the format, e.g. ``"boreas"``
    format_name: str = ""

    def __init__(self, root: str | Path, *, strict: bool = False) -> None:
        self.root = Path(root)
        self.report = InputReport(strict=strict)

    @property
    def name(self) -> str:
        """The sequence name (the folder name, as the datasets use it)."""
        return self.root.name

    @property
    def simulated(self) -> bool:
        """True for a sequence written by fdrio's simulator (its
        :data:`SIMULATED_MARKER` file lies in the sequence folder)."""
        return (self.root / SIMULATED_MARKER).is_file()

    @abc.abstractmethod
    def scan_paths(self) -> list[Path]:
        """Radar scan files in time order."""

    def read_scan(self, path: Path, max_range: float | None = None) -> RadarScan:
        """Read and decode one scan; raises :class:`DatasetError` naming the file.

        ``max_range`` (m): the power may end at the first bins past it (None:
        every bin). Why: the registration's image reaches about half a
        Boreas sweep's range, and decoding only those bins saves a fifth of
        the decode; the whole file is checked either way."""
        return self.decode_scan(self.read_scan_file(path), path, max_range)

    def read_scan_file(self, path: Path) -> bytes:
        """One scan file's bytes as stored, checked to be whole but not
        decoded (every format here stores a scan as one PNG file). Why apart
        from decoding: the replay forwards scans as stored, and the decoding
        (the costly part) runs in the consumers' worker processes."""
        from .png import read_png_file  # png.py imports DatasetError from here

        return read_png_file(path)

    @classmethod
    @abc.abstractmethod
    def decode_scan(cls, data: bytes, path: Path, max_range: float | None = None) -> RadarScan:
        """Decode the bytes of the scan file ``path`` (they need not be read
        from it: the file's name carries format details such as the stamp),
        out to ``max_range`` (see :meth:`read_scan`); raises
        :class:`DatasetError` naming the file."""

    def scan_time(self, path: Path) -> float:
        """The scan's timestamp (middle azimuth) as cheaply as the format allows.

        Used to order scans against IMU samples before any scan is decoded (so
        that decoding can run in parallel workers), so it must be exactly the
        decoded scan's ``timestamp``. Readers whose file names carry that
        stamp override this (Boreas, MulRan); the default decodes the file
        (Oxford names a scan by its first azimuth, not its middle one).
        """
        return self.read_scan(path).timestamp

    @abc.abstractmethod
    def imu(self) -> ImuSeries | None:
        """All IMU samples in time order, or ``None`` if the dataset has none."""

    @abc.abstractmethod
    def ground_truth(self) -> PoseSeries | None:
        """Ground-truth body poses, or ``None`` where the sequence has none."""

    def scans(self) -> Iterator[RadarScan]:
        """Decode every scan in time order, skipping (and reporting) bad ones."""
        last_time = -np.inf
        for path in self.scan_paths():
            try:
                scan = self.read_scan(path)
            except DatasetError as err:
                self.report.problem(str(err))
                continue
            if scan.timestamp <= last_time:
                self.report.problem(f"{path}: scan time {scan.timestamp:.6f} s does not come after the previous scan")
                continue
            last_time = scan.timestamp
            yield scan


class SequenceWriter(abc.ABC):
    """Writes a sequence in a dataset's own file layout (the simulator's output).

    ``reader(writer(x)) == x``: a writer takes the same body-frame records a
    reader yields and applies the inverse of every conversion the reader does
    (extrinsics, time units, scan-time convention), so that the readers that
    serve real data are the ones the simulator's sequences test.
    """

    format_name: str = ""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    @abc.abstractmethod
    def write_scan(self, scan: RadarScan) -> Path:
        """Write one radar scan file and return its path."""

    @abc.abstractmethod
    def write_imu(self, imu: ImuSeries) -> None:
        """Write the IMU file (body-frame samples, converted to the dataset's frame)."""

    @abc.abstractmethod
    def write_ground_truth(self, gt: PoseSeries) -> None:
        """Write the ground-truth file(s)."""

    def finish(self) -> None:
        """Write whatever indexes the scans (stamp lists, calibration); default: nothing."""

    def write_all(self, scans: Iterable[RadarScan], imu: ImuSeries | None, gt: PoseSeries | None) -> None:
        """A whole sequence: every scan, the IMU and ground truth (where given), then :meth:`finish`."""
        for scan in scans:
            self.write_scan(scan)
        if imu is not None:
            self.write_imu(imu)
        if gt is not None:
            self.write_ground_truth(gt)
        self.finish()
