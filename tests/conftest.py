"""Shared test fixtures: the real data in ../shared, skipped with a reason when absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(os.environ.get("FDRIO_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


def _shared(sub: str) -> Path:
    path = SHARED_DATA / sub
    if not path.exists():
        pytest.skip(f"real data not available: {path} is absent (set FDRIO_SHARED_DATA to the shared/data folder)")
    return path


@pytest.fixture(scope="session")
def oxford_tiny() -> Path:
    """Six consecutive real Oxford Radar RobotCar scans with ground-truth odometry."""
    return _shared("oxford-tiny")


@pytest.fixture(scope="session")
def boreas_gt() -> Path:
    """The real ground-truth radar poses of one Boreas drive."""
    return _shared("boreas-gt/boreas-2021-08-05-13-34")
