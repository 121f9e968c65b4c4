"""benchmarks/own_yaw_error.py: the ground truth's speed and the acceleration bins it reads the own yaw's error by."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from fdrio.datasets.base import PoseSeries

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "own_yaw_error.py"


def test_speed_at_reads_a_constant_acceleration_off_the_poses() -> None:
    spec = importlib.util.spec_from_file_location("own_yaw_error", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    t = np.arange(0.0, 10.0, 0.01)
    heading = np.radians(30.0)
    along = 5.0 * t + 0.5 * 1.5 * t * t  # 5 m/s, speeding up by 1.5 m/s^2, in a straight line at 30 degrees
    gt = PoseSeries(t, along * np.cos(heading), along * np.sin(heading), np.full_like(t, heading))
    ends = np.array([2.25, 6.0])
    np.testing.assert_allclose(module.speed_at(gt, ends), 5.0 + 1.5 * ends, atol=1e-6)
    acceleration = (module.speed_at(gt, ends) - module.speed_at(gt, ends - 0.25)) / 0.25
    labels = [label for label, low, high in module.ACCELERATION_BINS if np.all((acceleration >= low) & (acceleration < high))]
    assert labels == ["speeding up"]
