"""IMU error model: bias, noise and rate, on a stationary and a moving route."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdrio.datasets.constants import BOREAS_IMU_HZ
from fdrio.sim.config import ImuConfig, RouteConfig
from fdrio.sim.imu import simulate_imu
from fdrio.sim.route import Route, procedural_route


def _still(seconds: float) -> Route:
    t = np.linspace(1000.0, 1000.0 + seconds, 50)
    return Route(t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, 0.3))


def test_stationary_gyro_mean_is_the_configured_bias() -> None:
    cfg = ImuConfig()
    seconds = 60.0
    imu = simulate_imu(_still(seconds), BOREAS_IMU_HZ, cfg, np.random.default_rng(5))
    n = len(imu)
    assert n == pytest.approx(seconds * BOREAS_IMU_HZ, abs=1)
    np.testing.assert_allclose(np.diff(imu.t), 1.0 / BOREAS_IMU_HZ, atol=1e-6)
    # white noise averages down; the random walk wanders by ~ walk * sqrt(T)
    tol = 4 * cfg.gyro_noise / np.sqrt(n) + 3 * cfg.gyro_bias_walk * np.sqrt(seconds)
    assert abs(imu.wz.mean() - cfg.gyro_bias) < tol
    assert tol < cfg.gyro_bias / 4  # the check can tell the bias from none
    assert imu.wz.std() == pytest.approx(cfg.gyro_noise, rel=0.1)
    assert imu.ax.mean() == pytest.approx(cfg.accel_bias[0], abs=4 * cfg.accel_noise / np.sqrt(n))
    assert imu.ay.mean() == pytest.approx(cfg.accel_bias[1], abs=4 * cfg.accel_noise / np.sqrt(n))


def test_perfect_imu_reads_the_route() -> None:
    route = procedural_route(dataclasses.replace(RouteConfig(), length_m=300.0), np.random.default_rng(2))
    perfect = ImuConfig(gyro_noise=0.0, gyro_bias=0.0, gyro_bias_walk=0.0, accel_noise=0.0, accel_bias=(0.0, 0.0))
    imu = simulate_imu(route, 100.0, perfect, np.random.default_rng(0))
    ax, ay = route.body_acceleration(imu.t)
    np.testing.assert_allclose(imu.wz, route.yaw_rate(imu.t))
    np.testing.assert_allclose(imu.ax, ax)
    np.testing.assert_allclose(imu.ay, ay)
    assert np.abs(imu.wz).max() > 0.1  # the route turns
