"""The Navtech row layout shared by Boreas and Oxford radar PNGs.

One row per azimuth: bytes 0-7 little-endian int64 timestamp (microseconds),
bytes 8-9 uint16 encoder count, byte 10 valid flag (255 = measured), bytes
11.. the power per range bin. Decoding and encoding live here once; the
readers add each dataset's resolution, offset and scan-time convention.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .base import DatasetError
from .constants import NAVTECH_ENCODER_SIZE, NAVTECH_META_COLUMNS


@dataclass(frozen=True)
class NavtechRows:
    """The decoded columns of a Navtech PNG."""

    timestamps_us: NDArray[np.int64]
    encoder: NDArray[np.uint16]
    valid: NDArray[np.uint8]
    power: NDArray[np.uint8]

    @property
    def azimuths(self) -> NDArray[np.float64]:
        return self.encoder.astype(np.float64) / NAVTECH_ENCODER_SIZE * 2.0 * np.pi


def decode_rows(image: NDArray[np.uint8], path: Path) -> NavtechRows:
    """Split a Navtech PNG into its metadata columns and power."""
    if image.ndim != 2 or image.shape[1] <= NAVTECH_META_COLUMNS:
        raise DatasetError(f"{path}: image of shape {image.shape} has no room for the {NAVTECH_META_COLUMNS} metadata columns")
    meta = np.ascontiguousarray(image[:, :NAVTECH_META_COLUMNS])
    timestamps = meta[:, 0:8].copy().view("<i8").reshape(-1).astype(np.int64)
    encoder = meta[:, 8:10].copy().view("<u2").reshape(-1).astype(np.uint16)
    return NavtechRows(timestamps, encoder, meta[:, 10].copy(), np.ascontiguousarray(image[:, NAVTECH_META_COLUMNS:]))


def encode_rows(rows: NavtechRows) -> NDArray[np.uint8]:
    """Inverse of :func:`decode_rows`: the PNG pixel array."""
    n = rows.power.shape[0]
    meta = np.zeros((n, NAVTECH_META_COLUMNS), np.uint8)
    meta[:, 0:8] = rows.timestamps_us.astype("<i8").reshape(-1, 1).view(np.uint8)
    meta[:, 8:10] = rows.encoder.astype("<u2").reshape(-1, 1).view(np.uint8)
    meta[:, 10] = rows.valid
    return np.hstack([meta, rows.power.astype(np.uint8)])
