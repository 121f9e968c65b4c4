"""Routes: procedural limits, the real Boreas drive, and the body-frame derivatives the IMU reads."""

from __future__ import annotations

import numpy as np
import pytest

from fdrio.datasets.boreas import BoreasReader
from fdrio.sim.config import RouteConfig
from fdrio.sim.route import Route, procedural_route, route_from_radar_poses


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_procedural_route_is_long_enough_and_within_limits(seed: int) -> None:
    cfg = RouteConfig()
    route = procedural_route(cfg, np.random.default_rng(seed))
    t = np.arange(route.t0, route.t1, 0.05)
    speed = route.speed(t)
    ax, ay = route.body_acceleration(t)
    assert route.length() >= cfg.length_m
    assert speed.max() <= cfg.max_speed + 0.1
    assert speed.max() > 0.7 * cfg.max_speed  # it does speed up
    assert np.abs(ax).max() <= 1.5 * cfg.max_accel + 0.1
    assert np.abs(ay).max() <= cfg.max_lateral_accel * 1.25
    moving = np.flatnonzero(speed > 3.0)
    assert np.any(speed[moving[0] : moving[-1]] < 0.1), "no stop along the way"
    assert np.abs(np.degrees(np.unwrap(route.pose(t)[2]))).max() > 90, "no turns"


def test_circle_has_centripetal_acceleration_and_no_lateral_velocity() -> None:
    radius, speed = 20.0, 8.0
    w = speed / radius
    t = np.linspace(0.0, 30.0, 601)
    route = Route(t, radius * np.sin(w * t), radius * (1 - np.cos(w * t)), w * t)
    tq = np.linspace(2.0, 28.0, 50)
    vx, vy = route.body_velocity(tq)
    ax, ay = route.body_acceleration(tq)
    np.testing.assert_allclose(vx, speed, atol=1e-3)
    np.testing.assert_allclose(vy, 0.0, atol=1e-3)
    np.testing.assert_allclose(route.yaw_rate(tq), w, atol=1e-4)
    np.testing.assert_allclose(ax, 0.0, atol=1e-3)
    np.testing.assert_allclose(ay, speed * w, atol=1e-3)  # a = dv/dt + w x v, to the left


def test_real_boreas_drive_is_followed_closely(boreas_gt) -> None:
    route = route_from_radar_poses(boreas_gt / "applanix" / "radar_poses.csv", RouteConfig())
    gt = BoreasReader(boreas_gt, strict=True).ground_truth()
    x, y, yaw = route.pose(gt.t)
    err = np.hypot(x - (gt.x - gt.x[0]), y - (gt.y - gt.y[0]))
    assert np.percentile(err, 95) < 0.3
    heading_err = np.abs((yaw - gt.yaw + np.pi) % (2 * np.pi) - np.pi)
    assert np.percentile(heading_err, 95) < np.radians(2.0)
    assert route.length() == pytest.approx(7939, rel=0.01)
    assert route.speed(gt.t).max() < 21.0


def test_trajectory_outside_a_boreas_layout_is_refused(tmp_path) -> None:
    stray = tmp_path / "poses.csv"
    stray.write_text("GPSTime,easting\n")
    with pytest.raises(ValueError, match="applanix/radar_poses.csv"):
        route_from_radar_poses(stray, RouteConfig())
