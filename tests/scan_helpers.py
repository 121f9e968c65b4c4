"""Scans on the sensor's grids and the round-trip assertion the dataset tests share."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from fdrio.datasets.base import RadarScan
from fdrio.datasets.constants import NAVTECH_ENCODER_SIZE, RadarGeometry


def assert_same_scans(expected: Iterable[RadarScan], got: Iterable[RadarScan]) -> None:
    """Every scan came back bit for bit: time, azimuth times and angles, power."""
    for a, b in zip(expected, got, strict=True):
        assert a.timestamp == b.timestamp
        assert np.array_equal(a.azimuth_times, b.azimuth_times)
        assert np.array_equal(a.azimuths, b.azimuths)
        assert np.array_equal(a.power, b.power)


def make_scan(middle_us: int, geometry: RadarGeometry, seed: int) -> RadarScan:
    """A scan already on the sensor's grids (µs stamps, 5600-count encoder),
    stamped at its middle azimuth (row 199), with random power."""
    rng = np.random.default_rng(seed)
    stamps = middle_us + (np.arange(400, dtype=np.int64) - 199) * 625
    encoder = (np.arange(400) * 14 + 7) % NAVTECH_ENCODER_SIZE
    return RadarScan(
        timestamp=float(middle_us / 1e6),
        azimuth_times=stamps / 1e6,
        azimuths=encoder.astype(np.float64) / NAVTECH_ENCODER_SIZE * 2.0 * np.pi,
        power=rng.integers(0, 256, (400, geometry.n_bins), dtype=np.uint8),
        range_resolution=geometry.range_resolution,
        range_offset=geometry.range_offset,
    )
