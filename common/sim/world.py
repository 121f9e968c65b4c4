"""The 2-D world the radar sees, built along the route.

Why two kinds of primitive: what the radar *sees* is a cloud of point
scatterers (a facade is hundreds of them, each with its own strength, so the
echo has texture and speckle), while what *hides* things is a set of line
segments (the facade as a surface, a car's sides), each letting a fraction of
the power through. Every scatterer names the surface it lies on so that a wall
never hides its own echoes. Moving vehicles are boxes that follow the road in
either direction and are placed at their positions for each scan.

The world is laid out in zones of one character, as a drive through a town
meets them: urban (continuous facades with side streets, poles, parked cars),
suburban (fences, set-back houses, vegetation) and open (few features:
the hard case for scan matching).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .config import WorldConfig
from .route import PathSamples

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_CAR_LENGTH, _CAR_WIDTH = 4.5, 1.8
_ISOTROPIC = np.nan


@dataclass(frozen=True)
class Scatterers:
    """Point echoes: position, strength at 10 m (dB), surface normal angle
    (NaN: isotropic), the surface they lie on (-1: none) and their velocity."""

    x: FloatArray
    y: FloatArray
    level_db: FloatArray
    normal: FloatArray
    surface: IntArray
    vx: FloatArray
    vy: FloatArray

    def __len__(self) -> int:
        return int(self.x.size)

    def take(self, keep: NDArray[np.bool_] | IntArray) -> "Scatterers":
        return Scatterers(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))

    @staticmethod
    def empty() -> "Scatterers":
        return Scatterers(*(np.zeros(0, np.int64 if f == "surface" else np.float64) for f in Scatterers.__dataclass_fields__))

    @staticmethod
    def concat(parts: list["Scatterers"]) -> "Scatterers":
        if not parts:
            return Scatterers.empty()
        return Scatterers(*(np.concatenate([getattr(p, f) for p in parts]) for f in Scatterers.__dataclass_fields__))


@dataclass(frozen=True)
class Occluders:
    """Line segments that block the beam, letting ``transmission`` of the power through."""

    x0: FloatArray
    y0: FloatArray
    x1: FloatArray
    y1: FloatArray
    transmission: FloatArray
    surface: IntArray

    def __len__(self) -> int:
        return int(self.x0.size)

    def take(self, keep: NDArray[np.bool_] | IntArray) -> "Occluders":
        return Occluders(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))

    @staticmethod
    def empty() -> "Occluders":
        return Occluders(*(np.zeros(0, np.int64 if f == "surface" else np.float64) for f in Occluders.__dataclass_fields__))

    @staticmethod
    def concat(parts: list["Occluders"]) -> "Occluders":
        if not parts:
            return Occluders.empty()
        return Occluders(*(np.concatenate([getattr(p, f) for p in parts]) for f in Occluders.__dataclass_fields__))


class _Builder:
    """Accumulates primitives, handing out surface ids."""

    def __init__(self, rng: np.random.Generator, cfg: WorldConfig) -> None:
        self.rng, self.cfg = rng, cfg
        self.scat: list[Scatterers] = []
        self.occ: list[Occluders] = []
        self.next_surface = 0

    def surface_id(self) -> int:
        self.next_surface += 1
        return self.next_surface - 1

    def points(self, x: FloatArray, y: FloatArray, level: FloatArray, normal: FloatArray | None = None, surface: int | IntArray = -1) -> None:
        n = x.size
        self.scat.append(
            Scatterers(
                np.asarray(x, float), np.asarray(y, float), np.asarray(level, float),
                np.full(n, _ISOTROPIC) if normal is None else np.asarray(normal, float),
                np.broadcast_to(np.asarray(surface, np.int64), (n,)).copy(), np.zeros(n), np.zeros(n),
            )
        )

    def polyline(self, x: FloatArray, y: FloatArray, level_db: float, transmission: float, texture_db: float = 4.0, faces: bool = False) -> None:
        """An extended surface through the vertices (x, y): occluding segments
        between vertices, and textured scatterers every ``surface_spacing``.

        A street front (``faces=False``) is one surface, so that it never
        shadows itself at grazing angles; a closed outline (``faces=True``: a
        building, a car) gives every side its own surface, so that the near
        sides hide the far ones."""
        if x.size < 2:
            return
        n_seg = x.size - 1
        if faces:
            sids = np.arange(self.next_surface, self.next_surface + n_seg, dtype=np.int64)
            self.next_surface += n_seg
        else:
            sids = np.full(n_seg, self.surface_id(), np.int64)
        self.occ.append(Occluders(x[:-1], y[:-1], x[1:], y[1:], np.full(n_seg, transmission), sids))
        seg_len = np.hypot(np.diff(x), np.diff(y))
        arc = np.concatenate(([0.0], np.cumsum(seg_len)))
        s = np.arange(self.rng.uniform(0, self.cfg.surface_spacing), arc[-1], self.cfg.surface_spacing)
        if s.size == 0:
            return
        px, py = np.interp(s, arc, x), np.interp(s, arc, y)
        seg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, n_seg - 1)
        normal = np.arctan2(np.diff(y), np.diff(x))[seg] + np.pi / 2
        level = level_db + self.rng.normal(0.0, texture_db, s.size)
        # window frames, drain pipes, fence posts: a few much stronger points
        strong = self.rng.random(s.size) < 0.08
        level[strong] += self.rng.uniform(10.0, 30.0, strong.sum())
        normal[strong] = _ISOTROPIC
        self.points(px, py, level, normal, sids[seg])

    def building(self, cx: float, cy: float, heading: float, length: float, depth: float) -> None:
        """A rectangular building: four facades around one block."""
        lx = np.array([1, 1, -1, -1, 1]) * length / 2
        ly = np.array([1, -1, -1, 1, 1]) * depth / 2
        c, s = np.cos(heading), np.sin(heading)
        self.polyline(cx + c * lx - s * ly, cy + s * lx + c * ly, self.cfg.facade_db, self.cfg.facade_transmission, faces=True)

    def car(self, cx: float, cy: float, heading: float, level_db: float) -> None:
        """A parked car: an occluding box with strong corners and weaker sides."""
        bx, by = _car_outline(cx, cy, heading)
        self.polyline(bx, by, level_db - 8.0, 0.02, texture_db=5.0, faces=True)
        self.points(bx[:4], by[:4], level_db + self.rng.normal(0, 3, 4))

    def blob(self, cx: float, cy: float, radius: float, n: int, level_db: float, transmission: float) -> None:
        """Vegetation: many weak scatterers in a disc, and a cross of penetrable segments."""
        r = radius * np.sqrt(self.rng.random(n))
        a = self.rng.uniform(0, 2 * np.pi, n)
        sid = self.surface_id()
        self.points(cx + r * np.cos(a), cy + r * np.sin(a), level_db + self.rng.normal(0, 6, n), None, sid)
        t = self.rng.uniform(0, np.pi)
        dx, dy = radius * np.cos(t), radius * np.sin(t)
        self.occ.append(
            Occluders(
                np.array([cx - dx, cx + dy]), np.array([cy - dy, cy - dx]),
                np.array([cx + dx, cx - dy]), np.array([cy + dy, cy + dx]),
                np.full(2, transmission), np.full(2, sid, np.int64),
            )
        )


def _car_outline(cx: float, cy: float, heading: float) -> tuple[FloatArray, FloatArray]:
    """Closed outline (5 vertices, first repeated) of a car box."""
    hl, hw = _CAR_LENGTH / 2, _CAR_WIDTH / 2
    lx = np.array([hl, hl, -hl, -hl, hl])
    ly = np.array([hw, -hw, -hw, hw, hw])
    c, s = np.cos(heading), np.sin(heading)
    return cx + c * lx - s * ly, cy + s * lx + c * ly


@dataclass(frozen=True)
class Movers:
    """Vehicles driving along the route's path at constant speed: arc length
    at t = 0 of the route, speed (negative = oncoming), lateral offset."""

    s0: FloatArray
    speed: FloatArray
    offset: FloatArray
    level_db: FloatArray


class World:
    """Static primitives, indexed for range queries, plus the moving vehicles."""

    def __init__(self, scatterers: Scatterers, occluders: Occluders, movers: Movers, path: PathSamples, t0: float) -> None:
        self.scatterers, self.occluders, self.movers, self.path, self.t0 = scatterers, occluders, movers, path, t0
        self._scat_tree = cKDTree(np.column_stack([scatterers.x, scatterers.y])) if len(scatterers) else None
        mid = np.column_stack([(occluders.x0 + occluders.x1) / 2, (occluders.y0 + occluders.y1) / 2])
        self._occ_tree = cKDTree(mid) if len(occluders) else None
        self._occ_half = float(np.max(np.hypot(occluders.x1 - occluders.x0, occluders.y1 - occluders.y0)) / 2) if len(occluders) else 0.0

    def local(self, x: float, y: float, radius: float, t: float) -> tuple[Scatterers, Occluders]:
        """Everything within ``radius`` of (x, y), with the movers placed at time ``t``."""
        scat = self.scatterers.take(np.asarray(self._scat_tree.query_ball_point((x, y), radius), np.int64)) if self._scat_tree else self.scatterers
        occ = self.occluders.take(np.asarray(self._occ_tree.query_ball_point((x, y), radius + self._occ_half), np.int64)) if self._occ_tree else self.occluders
        mov_s, mov_o = self._movers_at(t)
        if len(mov_s):
            near = np.hypot(mov_s.x - x, mov_s.y - y) < radius
            scat = Scatterers.concat([scat, mov_s.take(near)])
            occ = Occluders.concat([occ, mov_o])
        return scat, occ

    def _movers_at(self, t: float) -> tuple[Scatterers, Occluders]:
        m, p = self.movers, self.path
        s = m.s0 + m.speed * (t - self.t0)
        on_road = (s > p.s[0]) & (s < p.s[-1])
        scat, occ = [], []
        nx, ny = p.normal()
        for i in np.flatnonzero(on_road):
            cx = np.interp(s[i], p.s, p.x) + m.offset[i] * np.interp(s[i], p.s, nx)
            cy = np.interp(s[i], p.s, p.y) + m.offset[i] * np.interp(s[i], p.s, ny)
            heading = np.interp(s[i], p.s, p.heading) + (np.pi if m.speed[i] < 0 else 0.0)
            # ds/dt along the path, turned into a world velocity
            vx, vy = abs(m.speed[i]) * np.cos(heading), abs(m.speed[i]) * np.sin(heading)
            bx, by = _car_outline(cx, cy, heading)
            # one surface per side (ids below -1: mover i has -2 - 4 i - side)
            sids = -2 - 4 * int(i) - np.arange(4, dtype=np.int64)
            occ.append(Occluders(bx[:-1], by[:-1], bx[1:], by[1:], np.full(4, 0.02), sids))
            # corners plus a few points along the sides
            k = np.linspace(0, 1, 4, endpoint=False)
            px = np.concatenate([bx[j] + k * (bx[j + 1] - bx[j]) for j in range(4)])
            py = np.concatenate([by[j] + k * (by[j + 1] - by[j]) for j in range(4)])
            n = px.size
            scat.append(Scatterers(px, py, np.full(n, m.level_db[i]), np.full(n, _ISOTROPIC), np.repeat(sids, k.size), np.full(n, vx), np.full(n, vy)))
        return Scatterers.concat(scat), Occluders.concat(occ)


def build_world(path: PathSamples, cfg: WorldConfig, rng: np.random.Generator, t0: float, duration: float) -> World:
    """Lay the zones, surfaces, objects and traffic out along ``path``
    (samples every metre of the route; ``t0`` and ``duration`` are the route's
    time span, over which the traffic is spread)."""
    b = _Builder(rng, cfg)
    nx, ny = path.normal()
    n_zone = int(np.ceil((path.s[-1] + 1) / cfg.zone_length))
    zones = rng.choice(3, size=n_zone, p=np.asarray(cfg.zone_mix) / np.sum(cfg.zone_mix))
    zone_of = (path.s // cfg.zone_length).astype(int)

    def offset_line(lo: int, hi: int, side: int, offset: float) -> tuple[FloatArray, FloatArray]:
        sl = slice(lo, hi + 1, 2)
        return path.x[sl] + side * offset * nx[sl], path.y[sl] + side * offset * ny[sl]

    for side in (-1, 1):
        i = 0
        while i < path.s.size - 2:
            zone = zones[zone_of[i]]
            if zone == 0:  # urban: a facade block, then a side street
                length = int(rng.uniform(20, 70))
                off = rng.uniform(*cfg.facade_offset)
                b.polyline(*offset_line(i, min(i + length, path.s.size - 1), side, off), cfg.facade_db, cfg.facade_transmission)
                i += length + int(rng.uniform(4, 14))
            elif zone == 1:  # suburban: fence by the pavement, a house set back
                length = int(rng.uniform(15, 40))
                hi = min(i + length, path.s.size - 1)
                if rng.random() < 0.6:
                    b.polyline(*offset_line(i, hi, side, rng.uniform(4.0, 7.0)), cfg.fence_db, cfg.fence_transmission, texture_db=6.0)
                if rng.random() < 0.7:
                    lo = i + int(rng.uniform(0, length / 2))
                    b.polyline(*offset_line(lo, min(lo + int(rng.uniform(8, 16)), path.s.size - 1), side, rng.uniform(12.0, 25.0)), cfg.facade_db, cfg.facade_transmission)
                i = hi + int(rng.uniform(2, 10))
            else:  # open: now and then a fence or a wall far off
                length = int(rng.uniform(30, 80))
                if rng.random() < 0.25:
                    hi = min(i + int(length / 3), path.s.size - 1)
                    b.polyline(*offset_line(i, hi, side, rng.uniform(8.0, 40.0)), cfg.fence_db, cfg.fence_transmission, texture_db=6.0)
                i += length
        # the town behind the street front: buildings at random orientations
        for k in range(0, path.s.size, 30):
            if zones[zone_of[k]] == 2 or rng.random() > cfg.backdrop_per_30m:
                continue
            off = side * rng.uniform(*cfg.backdrop_offset)
            b.building(path.x[k] + off * nx[k], path.y[k] + off * ny[k], path.heading[k] + rng.normal(0, 0.3), rng.uniform(8, 30), rng.uniform(8, 20))
        # poles along the kerb
        s_pole = np.cumsum(rng.uniform(0.5, 1.5, int(path.s[-1] / cfg.pole_spacing * 1.2) + 1) * cfg.pole_spacing)
        s_pole = s_pole[s_pole < path.s[-1]]
        s_pole = s_pole[(zones[(s_pole // cfg.zone_length).astype(int)] != 2) | (rng.random(s_pole.size) < 0.3)]
        idx = np.searchsorted(path.s, s_pole).clip(0, path.s.size - 1)
        off = rng.uniform(3.5, 5.0, idx.size) * side
        b.points(path.x[idx] + off * nx[idx], path.y[idx] + off * ny[idx], cfg.pole_db + rng.normal(0, 4, idx.size))
        # parked cars, mostly in town
        for k in range(0, path.s.size - 8, 8):
            p = cfg.parked_car_probability * (0.3 if zones[zone_of[k]] == 2 else 1.0)
            if rng.random() < p:
                off = side * rng.uniform(4.1, 4.6)
                b.car(path.x[k] + off * nx[k], path.y[k] + off * ny[k], path.heading[k], cfg.car_db)
        # vegetation
        n_veg = rng.poisson(cfg.vegetation_per_100m * path.s[-1] / 100.0 / 2)
        k = rng.integers(0, path.s.size, n_veg)
        off = side * rng.uniform(5.0, 30.0, n_veg)
        for kk, oo in zip(k, off):
            b.blob(path.x[kk] + oo * nx[kk], path.y[kk] + oo * ny[kk], rng.uniform(1.0, 3.5), cfg.vegetation_points, cfg.vegetation_db, cfg.vegetation_transmission)
    # ground clutter over a band along the road
    n_clutter = rng.poisson(cfg.clutter_density * path.s[-1] * 2 * cfg.clutter_width)
    k = rng.integers(0, path.s.size, n_clutter)
    off = rng.uniform(-cfg.clutter_width, cfg.clutter_width, n_clutter)
    jitter = rng.uniform(-0.5, 0.5, n_clutter)
    hx, hy = np.cos(path.heading[k]), np.sin(path.heading[k])
    b.points(path.x[k] + off * nx[k] + jitter * hx, path.y[k] + off * ny[k] + jitter * hy, cfg.clutter_db + rng.normal(0, 6, n_clutter))

    scat = Scatterers.concat(b.scat)
    occ = Occluders.concat(b.occ)
    # keep the road itself free
    road = cKDTree(np.column_stack([path.x, path.y]))
    scat = scat.take(road.query(np.column_stack([scat.x, scat.y]))[0] >= cfg.road_clearance)
    mid = np.column_stack([(occ.x0 + occ.x1) / 2, (occ.y0 + occ.y1) / 2])
    ends = np.minimum(road.query(np.column_stack([occ.x0, occ.y0]))[0], road.query(np.column_stack([occ.x1, occ.y1]))[0])
    occ = occ.take(np.minimum(road.query(mid)[0], ends) >= cfg.road_clearance * 0.8)

    n_mov = rng.poisson(cfg.movers_per_km * path.s[-1] / 1000.0)
    speed = rng.uniform(*cfg.mover_speed, n_mov) * rng.choice([-1.0, 1.0], n_mov)
    # spread the traffic so that it meets the vehicle during the drive
    s0 = rng.uniform(0, path.s[-1], n_mov) - speed * rng.uniform(0, duration, n_mov)
    lane = np.where(speed < 0, 3.5, rng.choice([-3.5, 3.5], n_mov))
    movers = Movers(s0, speed, lane, cfg.car_db + rng.normal(0, 3, n_mov))
    return World(scat, occ, movers, path, t0)
