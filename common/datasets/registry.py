"""Readers and writers by format name, and ``--format auto``.

Why a registry: the CLI, the replay service and the simulator name a format
as a string; this is the one place that maps names to classes and tells a
format from a folder's layout, so adding a dataset touches one table.
"""

from __future__ import annotations

from pathlib import Path

from .base import DatasetError, RadarScan, SequenceReader, SequenceWriter
from .boreas import BoreasReader, BoreasWriter
from .mulran import MulranReader, MulranWriter
from .oxford import OxfordReader, OxfordWriter

READERS: dict[str, type[SequenceReader]] = {"boreas": BoreasReader, "mulran": MulranReader, "oxford": OxfordReader}
WRITERS: dict[str, type[SequenceWriter]] = {"boreas": BoreasWriter, "mulran": MulranWriter, "oxford": OxfordWriter}
#: what ``--format`` accepts
FORMAT_CHOICES = ("auto", *READERS)

#: the layout that marks each format: any one of these paths (relative to the
#: sequence folder; a trailing ``/*.png`` means a folder holding PNG scans)
MARKERS: dict[str, tuple[str, ...]] = {
    "boreas": ("applanix/radar_poses.csv", "applanix/imu.csv", "applanix/imu_raw.csv", "calib/T_radar_lidar.txt"),
    "mulran": ("sensor_data/radar/polar/*.png", "sensor_data/navtech_top_stamp.csv", "sensor_data/xsens_imu.csv"),
    "oxford": ("radar.timestamps", "gt/radar_odometry.csv", "radar_odometry.csv"),
}


def _present(root: Path, marker: str) -> bool:
    if marker.endswith("/*.png"):
        folder = root / marker[: -len("/*.png")]
        return folder.is_dir() and any(folder.glob("*.png"))
    return (root / marker).exists()


def detect_format(path: str | Path) -> str:
    """The format whose layout the folder has.

    Raises :class:`DatasetError` listing what was looked for, per format,
    when no format or more than one matches.
    """
    root = Path(path)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder (a sequence is a folder laid out as its dataset ships it)")
    found = {name: [m for m in markers if _present(root, m)] for name, markers in MARKERS.items()}
    matches = [name for name, hits in found.items() if hits]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        wanted = "; ".join(f"{name}: {' or '.join(markers)}" for name, markers in MARKERS.items())
        raise DatasetError(f"{root}: no known dataset layout found; looked for {wanted}")
    seen = "; ".join(f"{name}: {', '.join(found[name])}" for name in matches)
    raise DatasetError(f"{root}: layout matches more than one format ({seen}); name the format explicitly")


def open_sequence(path: str | Path, format: str = "auto", strict: bool = False) -> SequenceReader:
    """A reader for the sequence folder; ``format="auto"`` detects it."""
    name = detect_format(path) if format == "auto" else format
    if name not in READERS:
        raise DatasetError(f"unknown format {format!r}; known: {', '.join(FORMAT_CHOICES)}")
    return READERS[name](path, strict=strict)


def writer_for(format_name: str, root: str | Path) -> SequenceWriter:
    """A writer that lays a sequence out in ``root`` as ``format_name`` ships it."""
    if format_name not in WRITERS:
        raise DatasetError(f"unknown format {format_name!r}; writable: {', '.join(WRITERS)}")
    return WRITERS[format_name](root)


def decode_scan(format_name: str, data: bytes, path: str | Path, max_range: float | None = None) -> RadarScan:
    """Decode a scan file's bytes as ``format_name`` stores them, without
    its sequence folder (a worker process that got the bytes over the bus),
    out to ``max_range`` (see :meth:`SequenceReader.read_scan`)."""
    if format_name not in READERS:
        raise DatasetError(f"{path}: unknown scan format {format_name!r}; known: {', '.join(READERS)}")
    return READERS[format_name].decode_scan(data, Path(path), max_range)
