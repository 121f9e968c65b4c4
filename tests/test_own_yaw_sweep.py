"""benchmarks/own_yaw_sweep.py: a setting keeps the radar's own yaw exactly on the pairs the registration would measure."""

from __future__ import annotations

from benchmark_scripts import load_benchmark
from fdrio.config import RadarConfig
from fdrio.radar.odometry import RadarMeasurement, Registration


def _pair(index: int, wz: float) -> RadarMeasurement:
    registration = Registration(1.0, 0.0, wz * 0.25, 0.9, rotation_source="gyro")
    return RadarMeasurement(index * 0.25, (index - 1) * 0.25, 4.0, 0.0, wz, 0.9, registration, True, own_wz=wz + 0.001)


def test_kept_drops_the_pairs_the_setting_would_not_measure() -> None:
    module = load_benchmark("own_yaw_sweep")
    outputs = [(0.0, None)] + [(i * 0.25, _pair(i, wz)) for i, wz in enumerate([0.0, 0.005, 0.03, 0.01, -0.03, 0.0, 0.015], start=1)]
    kept = module.kept(outputs, RadarConfig(own_yaw_every=2, own_yaw_max_rate=0.02))
    assert [m.own_wz is not None for _, m in kept[1:]] == [False, True, False, True, False, True, False]
    every_pair = module.kept(outputs, RadarConfig(own_yaw_every=1, own_yaw_max_rate=0.012))
    assert [m.own_wz is not None for _, m in every_pair[1:]] == [True, True, False, True, False, True, False]
    assert kept[0] == (0.0, None) and kept[2][1].vx == 4.0

