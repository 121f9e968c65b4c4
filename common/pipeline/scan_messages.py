"""Radar scans to and from their bus message (:class:`fdrio.messages.Scan`).

Why one module: the replay builds the message, and the odometry's workers
and the logger's preview turn it back into a :class:`RadarScan`; a scan may
travel as its file stores it (a replayed dataset PNG) or decoded (a driver's
sweep), and both ends must agree on which fields carry what.
"""

from __future__ import annotations

import numpy as np

from ..datasets.base import RadarScan
from ..datasets.registry import decode_scan
from ..messages import Scan
from .events import ScanEvent


def stored_scan_message(event: ScanEvent, data: bytes | str, imu_before: int, encoding: str) -> Scan:
    """The message of a scan file forwarded as stored: ``data`` its bytes,
    or the reason it could not be read (then an error message, so the scan's
    sequence number is still answered)."""
    empty = np.zeros(0)
    common = (event.seq, event.time, event.time, imu_before, np.zeros((0, 0), np.uint8), empty, empty)
    if isinstance(data, str):
        return Scan(*common, error=data)
    return Scan(*common, source=str(event.path), encoded=data, encoding=encoding)


def decoded_scan_message(event: ScanEvent, scan: RadarScan, imu_before: int) -> Scan:
    """The message of a decoded sweep."""
    return Scan(
        event.seq, scan.timestamp, event.time, imu_before, scan.power, scan.azimuths, scan.azimuth_times,
        scan.range_resolution, scan.range_offset, scan.source or str(event.path), doppler_beta=scan.doppler_beta,
    )


def radar_scan_of(message: Scan, max_range: float | None = None) -> RadarScan:
    """The sweep a message carries, decoded where it travelled encoded (out
    to ``max_range``: see :meth:`fdrio.datasets.base.SequenceReader.read_scan`;
    a decoded sweep comes whole); :class:`DatasetError` naming the file when
    its bytes do not decode."""
    if message.encoded:
        return decode_scan(message.encoding, message.encoded, message.source, max_range)
    return RadarScan(
        message.t, message.azimuth_times, message.azimuths, message.power,
        message.range_resolution, message.range_offset, message.source, message.doppler_beta,
    )
