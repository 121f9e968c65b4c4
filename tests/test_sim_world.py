"""The world along the route: a free road, every kind of feature, traffic that moves."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fdrio.sim.config import RouteConfig, WorldConfig
from fdrio.sim.route import procedural_route
from fdrio.sim.world import build_world


def _world(seed: int = 0, **changes):
    route = procedural_route(dataclasses.replace(RouteConfig(), length_m=600.0), np.random.default_rng(seed))
    cfg = dataclasses.replace(WorldConfig(), **changes)
    return route, build_world(route.path(1.0), cfg, np.random.default_rng(seed + 100), route.t0, route.duration), cfg


def test_the_road_is_free_and_features_line_it() -> None:
    route, world, cfg = _world()
    path = route.path(1.0)
    road = cKDTree(np.column_stack([path.x, path.y]))
    d, _ = road.query(np.column_stack([world.scatterers.x, world.scatterers.y]))
    assert d.min() >= cfg.road_clearance
    assert np.median(d) < cfg.clutter_width  # built along the route, not scattered anywhere
    surfaces = world.scatterers.surface
    assert np.unique(surfaces[surfaces >= 0]).size > 20  # facades, fences, cars, vegetation
    assert np.count_nonzero(surfaces < 0) > 1000  # poles and ground clutter
    for kind in (cfg.facade_transmission, cfg.fence_transmission, cfg.vegetation_transmission):
        assert np.any(np.isclose(world.occluders.transmission, kind))


def test_same_seed_same_world() -> None:
    _, a, _ = _world(3)
    _, b, _ = _world(3)
    _, c, _ = _world(4)
    np.testing.assert_array_equal(a.scatterers.x, b.scatterers.x)
    assert a.scatterers.x.size != c.scatterers.x.size or not np.array_equal(a.scatterers.x, c.scatterers.x)


def test_moving_vehicles_drive_along_the_road_at_their_speed() -> None:
    route, world, _ = _world(movers_per_km=40.0)
    t = route.t0 + route.duration / 2
    s1, _ = world._movers_at(t)
    s2, _ = world._movers_at(t + 0.5)
    car1, car2 = (-2 - s1.surface) // 4, (-2 - s2.surface) // 4  # mover index of each scatterer
    common = np.intersect1d(car1, car2)
    assert common.size > 0
    for car in common[:5]:
        a, b = car1 == car, car2 == car
        moved = np.hypot(s2.x[b].mean() - s1.x[a].mean(), s2.y[b].mean() - s1.y[a].mean())
        speed = np.hypot(s1.vx[a][0], s1.vy[a][0])
        assert 0.5 * speed * 0.5 < moved < 1.2 * speed * 0.5 + 0.1  # along a curved road, at most straight-line
        assert abs(world.movers.speed[car]) == pytest.approx(speed)
