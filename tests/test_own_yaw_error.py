"""benchmarks/own_yaw_error.py: the ground truth's speed, the bins it reads the own yaw's error by, and the pairing of two renderings."""

from __future__ import annotations

import numpy as np

from benchmark_scripts import load_benchmark
from fdrio.datasets.base import PoseSeries


def test_speed_at_reads_a_constant_acceleration_off_the_poses() -> None:
    module = load_benchmark("own_yaw_error")
    t = np.arange(0.0, 10.0, 0.01)
    heading = np.radians(30.0)
    along = 5.0 * t + 0.5 * 1.5 * t * t  # 5 m/s, speeding up by 1.5 m/s^2, in a straight line at 30 degrees
    gt = PoseSeries(t, along * np.cos(heading), along * np.sin(heading), np.full_like(t, heading))
    ends = np.array([2.25, 6.0])
    np.testing.assert_allclose(module.speed_at(gt, ends), 5.0 + 1.5 * ends, atol=1e-6)
    acceleration = (module.speed_at(gt, ends) - module.speed_at(gt, ends - 0.25)) / 0.25
    labels = [label for label, low, high in module.ACCELERATION_BINS if np.all((acceleration >= low) & (acceleration < high))]
    assert labels == ["speeding up"]


def test_binned_summarises_each_speed_bin_over_its_own_pairs_only() -> None:
    module = load_benchmark("own_yaw_error")
    errors = np.array([1e-3, 3e-3, -2e-3, -4e-3, 5e-3])  # rad/s
    speeds = np.array([2.0, 4.0, 7.0, 9.0, 20.0])  # m/s: two under 5, two at 5 to 10, none at 10 to 15, one over 15
    lines = module.binned(errors, speeds, module.SPEED_BINS, "m/s")
    assert [line.split(" (")[0].strip() for line in lines] == [label for label, _, _ in module.SPEED_BINS]
    assert lines[0].endswith(module.summary(errors[:2]))
    assert lines[1].endswith(module.summary(errors[2:4]))
    assert lines[2].endswith("no pairs")
    assert lines[3].endswith(module.summary(errors[4:]))
    assert module.summary(errors[:2]) != module.summary(errors[2:4])


def test_paired_difference_uses_only_the_pairs_both_renderings_measured() -> None:
    module = load_benchmark("own_yaw_error")
    reference = {1.0: (0.75, 1e-3), 1.25: (1.0, 2e-3), 1.5: (1.25, -1e-3)}
    measured = {1.0: (0.75, 3e-3), 1.5: (1.25, 0.0), 1.75: (1.5, 9.0)}  # 1.25 missing, 1.75 unpaired
    assert module.paired_difference(measured, reference) == module.summary(np.array([2e-3, 1e-3]))
    assert module.paired_difference(measured, reference) != module.summary(np.array([2e-3, 1e-3, 9.0]))
