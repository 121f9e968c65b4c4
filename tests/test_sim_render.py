"""The radar renderer on hand-made worlds: occlusion, motion distortion, Doppler, output levels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdrio.datasets.constants import BOREAS_OLD, NAVTECH_ENCODER_SIZE
from fdrio.sim.config import RenderConfig
from fdrio.sim.render import render_scan
from fdrio.sim.route import PathSamples, Route
from fdrio.sim.world import Movers, Occluders, Scatterers, World

G = BOREAS_OLD
N = G.n_azimuths
AZIMUTHS = np.round(np.arange(N) * NAVTECH_ENCODER_SIZE / N) / NAVTECH_ENCODER_SIZE * 2 * np.pi
TIMES = 100.0 + np.arange(N) * G.sweep_period / N
QUIET = RenderConfig(speckle_db=0.0, ghost_probability=0.0, noise_far=0.5, noise_near=0.5, leakage_db=0.0)


def _points(xy: list[tuple[float, float]], level: float = 90.0) -> Scatterers:
    x, y = np.array([p[0] for p in xy], float), np.array([p[1] for p in xy], float)
    n = x.size
    return Scatterers(x, y, np.full(n, level), np.full(n, np.nan), np.full(n, -1, np.int64), np.zeros(n), np.zeros(n))


def _world(scat: Scatterers, occ: Occluders | None = None) -> World:
    empty = np.zeros(0)
    occ = occ or Occluders(empty, empty, empty, empty, empty, np.zeros(0, np.int64))
    path = PathSamples(np.arange(3.0), np.arange(3.0), np.zeros(3), np.zeros(3))
    return World(scat, occ, Movers(empty, empty, empty, empty), path, 0.0)


def _route(speed: float) -> Route:
    """Driving along +x at ``speed``, at x = 0 when the sweep starts."""
    t = np.linspace(90.0, 110.0, 81)
    return Route(t, speed * (t - TIMES[0]), np.zeros_like(t), np.zeros_like(t))


def _bin(r: float) -> int:
    return int(round((r - G.range_offset) / G.range_resolution))


def _peak_range(power: np.ndarray, row: int, near: float, window: float = 4.0) -> float:
    lo, hi = _bin(near - window), _bin(near + window)
    return float(lo + np.argmax(power[row, lo:hi])) * G.range_resolution + G.range_offset


def test_a_wall_hides_the_pole_behind_it() -> None:
    pole = _points([(20.0, 0.0)])
    wall = Occluders(np.array([10.0]), np.array([-3.0]), np.array([10.0]), np.array([3.0]), np.array([0.0]), np.array([7]))
    rng = lambda: np.random.default_rng(1)  # noqa: E731
    open_view = render_scan(_world(pole), _route(0.0), TIMES, AZIMUTHS, G, QUIET, rng())
    hidden = render_scan(_world(pole, wall), _route(0.0), TIMES, AZIMUTHS, G, QUIET, rng())
    cells = (slice(0, 2), slice(_bin(19.5), _bin(20.5)))
    assert open_view[cells].max() > 60
    assert hidden[cells].max() < 15  # only the noise floor is left


def test_a_wall_does_not_hide_its_own_echoes_and_lets_its_transmission_through() -> None:
    wall_points = Scatterers(
        np.array([10.0, 20.0]), np.array([0.0, 0.0]), np.array([90.0, 90.0]), np.full(2, np.nan),
        np.array([7, -1]), np.zeros(2), np.zeros(2),
    )
    wall = Occluders(np.array([10.0]), np.array([-3.0]), np.array([10.0]), np.array([3.0]), np.array([0.1]), np.array([7]))
    power = render_scan(_world(wall_points, wall), _route(0.0), TIMES, AZIMUTHS, G, QUIET, np.random.default_rng(1))
    clear = render_scan(_world(wall_points), _route(0.0), TIMES, AZIMUTHS, G, QUIET, np.random.default_rng(1))
    at_wall = (slice(0, 2), slice(_bin(9.5), _bin(10.5)))
    behind = (slice(0, 2), slice(_bin(19.5), _bin(20.5)))
    assert power[at_wall].max() == pytest.approx(clear[at_wall].max(), abs=2)
    # 10 % transmission is -10 dB, one 8-bit level per dB
    assert clear[behind].max() - power[behind].max() == pytest.approx(10, abs=2)


def test_each_azimuth_is_rendered_from_its_own_pose() -> None:
    """Driving at 10 m/s: the pole ahead is seen at the start of the sweep
    (sensor at x = 0), the one behind half a sweep later (x = 1.25 m)."""
    poles = _world(_points([(30.0, 0.0), (-30.0, 0.0)]))
    cfg = dataclasses.replace(QUIET, doppler_beta=0.0)
    power = render_scan(poles, _route(10.0), TIMES, AZIMUTHS, G, cfg, np.random.default_rng(0))
    assert _peak_range(power, 0, 30.0) == pytest.approx(30.0, abs=2 * G.range_resolution)
    assert _peak_range(power, N // 2, 31.25) == pytest.approx(31.25, abs=2 * G.range_resolution)
    # without motion distortion both are seen from the middle pose (x = 1.24 m)
    still = render_scan(poles, _route(10.0), TIMES, AZIMUTHS, G, dataclasses.replace(cfg, motion_distortion=False), np.random.default_rng(0))
    middle_x = 10.0 * (TIMES[N // 2 - 1] - TIMES[0])
    assert _peak_range(still, 0, 30.0 - middle_x) == pytest.approx(30.0 - middle_x, abs=2 * G.range_resolution)


def test_doppler_shortens_the_range_of_a_target_being_approached() -> None:
    ahead = _world(_points([(30.0, 0.0)]))
    no_doppler = render_scan(ahead, _route(10.0), TIMES, AZIMUTHS, G, dataclasses.replace(QUIET, doppler_beta=0.0), np.random.default_rng(0))
    doppler = render_scan(ahead, _route(10.0), TIMES, AZIMUTHS, G, QUIET, np.random.default_rng(0))
    shift = _peak_range(no_doppler, 0, 30.0) - _peak_range(doppler, 0, 30.0)
    assert shift == pytest.approx(QUIET.doppler_beta * 10.0, abs=2 * G.range_resolution)


def test_output_has_the_navtech_level_comb() -> None:
    """20 log10 of an integer amplitude: levels 1-5, 7, 8 never occur."""
    power = render_scan(_world(_points([(15.0, 5.0)])), _route(5.0), TIMES, AZIMUTHS, G, RenderConfig(), np.random.default_rng(3))
    assert power.shape == (N, G.n_bins) and power.dtype == np.uint8
    levels = set(np.unique(power).tolist())
    assert {0, 6, 10}.issubset(levels)
    assert not levels & {1, 2, 3, 4, 5, 7, 8}


def test_multipath_ghost_appears_further_out_on_the_same_azimuth() -> None:
    pole = _world(_points([(20.0, 0.0)]))
    clean = render_scan(pole, _route(0.0), TIMES, AZIMUTHS, G, QUIET, np.random.default_rng(2))
    ghosty = render_scan(pole, _route(0.0), TIMES, AZIMUTHS, G, dataclasses.replace(QUIET, ghost_probability=1.0), np.random.default_rng(2))
    beyond = (slice(0, 2), slice(_bin(21.0), _bin(41.0)))
    extra = ghosty[beyond].astype(int) - clean[beyond]
    assert extra.max() > 10
    direct = ghosty[0:2, _bin(19.5) : _bin(20.5)].max()
    assert ghosty[beyond][extra > 10].max() < direct  # weaker than the echo it copies


def test_the_seam_rows_see_from_the_start_and_the_end_pose() -> None:
    """A pole straight ahead: the first row sees it from where the sweep began,
    the last row from 5 m further on (20 m/s for a quarter turn)."""
    ahead = _world(_points([(30.0, 0.0)]))
    cfg = dataclasses.replace(QUIET, doppler_beta=0.0)
    power = render_scan(ahead, _route(20.0), TIMES, AZIMUTHS, G, cfg, np.random.default_rng(0))
    end_x = 20.0 * (TIMES[-1] - TIMES[0])
    assert _peak_range(power, 0, 30.0, window=8.0) == pytest.approx(30.0, abs=2 * G.range_resolution)
    assert _peak_range(power, N - 1, 30.0, window=8.0) == pytest.approx(30.0 - end_x, abs=2 * G.range_resolution)
