"""Assertions the dataset round-trip tests share."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from fdrio.datasets.base import RadarScan


def assert_same_scans(expected: Iterable[RadarScan], got: Iterable[RadarScan]) -> None:
    """Every scan came back bit for bit: time, azimuth times and angles, power."""
    for a, b in zip(expected, got, strict=True):
        assert a.timestamp == b.timestamp
        assert np.array_equal(a.azimuth_times, b.azimuth_times)
        assert np.array_equal(a.azimuths, b.azimuths)
        assert np.array_equal(a.power, b.power)
