"""The vehicle's motion: a C2-smooth planar route that can be sampled at any time.

Why splines: the radar renders every azimuth from the pose at its own
microsecond, and the IMU reads the route's first and second derivatives
(yaw rate, body accelerations), so the route must be smooth to second order
and evaluable anywhere, not a table of poses. Both sources end up as cubic
splines of x(t), y(t), yaw(t) in a local ENU-like world frame (x east, y
north, yaw counter-clockwise from x): a procedural drive is generated on a
dense time grid and interpolated; a real drive (Boreas ``radar_poses.csv``) is
fitted with a smoothing spline, which removes the GNSS jitter at stops.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline, make_smoothing_spline
from scipy.ndimage import gaussian_filter1d

from ..datasets.base import DatasetError
from .config import RouteConfig

FloatArray = NDArray[np.float64]


class Route:
    """A planar body trajectory with analytic derivatives."""

    def __init__(self, t: FloatArray, x: FloatArray, y: FloatArray, yaw: FloatArray, *, smoothing: float = 0.0) -> None:
        """Fit x, y, unwrapped yaw over ``t``: interpolating when ``smoothing`` is 0,
        else a smoothing spline whose penalty corresponds to that time constant (s)."""
        t = np.asarray(t, np.float64)
        if t.size < 4 or not np.all(np.diff(t) > 0):
            raise ValueError("a route needs at least 4 samples at increasing times")
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self._origin = self.t0
        tt = t - self._origin
        yaw_u = np.unwrap(np.asarray(yaw, np.float64))
        if smoothing > 0:
            # the penalty lam weights the integrated squared 2nd derivative;
            # lam ~ tau^3 * (typical sample spacing) gives a cut-off near 1/tau
            lam = smoothing**3 * float(np.median(np.diff(tt)))
            self._fx = make_smoothing_spline(tt, x, lam=lam)
            self._fy = make_smoothing_spline(tt, y, lam=lam)
            self._fyaw = make_smoothing_spline(tt, yaw_u, lam=lam)
        else:
            self._fx, self._fy, self._fyaw = CubicSpline(tt, x), CubicSpline(tt, y), CubicSpline(tt, yaw_u)

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def _tt(self, t: FloatArray | float) -> FloatArray:
        return np.asarray(t, np.float64) - self._origin

    def pose(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """World pose (x, y, yaw wrapped to [-pi, pi)) at time(s) ``t``."""
        tt = self._tt(t)
        yaw = (self._fyaw(tt) + np.pi) % (2 * np.pi) - np.pi
        return self._fx(tt), self._fy(tt), yaw

    def world_velocity(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        tt = self._tt(t)
        return self._fx(tt, 1), self._fy(tt, 1)

    def yaw_rate(self, t: FloatArray | float) -> FloatArray:
        return self._fyaw(self._tt(t), 1)

    def body_velocity(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Forward and leftward velocity of the body, m/s."""
        vx, vy = self.world_velocity(t)
        yaw = self._fyaw(self._tt(t))
        c, s = np.cos(yaw), np.sin(yaw)
        return c * vx + s * vy, -s * vx + c * vy

    def body_acceleration(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Forward and leftward specific force (gravity removed) in the body frame.

        ``R^T p''`` equals ``dv_b/dt + w x v_b``: the centripetal term is what a
        real accelerometer feels in a turn."""
        tt = self._tt(t)
        ax, ay = self._fx(tt, 2), self._fy(tt, 2)
        yaw = self._fyaw(tt)
        c, s = np.cos(yaw), np.sin(yaw)
        return c * ax + s * ay, -s * ax + c * ay

    def speed(self, t: FloatArray | float) -> FloatArray:
        vx, vy = self.world_velocity(t)
        return np.hypot(vx, vy)

    def length(self, dt: float = 0.05) -> float:
        """Path length in metres."""
        t = np.arange(self.t0, self.t1, dt)
        return float(np.sum(self.speed(t)) * dt)

    def path(self, spacing: float = 1.0) -> "PathSamples":
        """The driven path sampled every ``spacing`` metres of arc length (for
        building the world along it); standing still adds no samples."""
        t = np.arange(self.t0, self.t1, 0.02)
        x, y, yaw = self.pose(t)
        step = np.hypot(np.diff(x), np.diff(y))
        s = np.concatenate(([0.0], np.cumsum(step)))
        s_new = np.arange(0.0, s[-1], spacing)
        keep = np.concatenate(([True], step > 1e-6))
        s_k, x_k, y_k, yaw_k = s[keep], x[keep], y[keep], np.unwrap(yaw[keep])
        return PathSamples(s_new, np.interp(s_new, s_k, x_k), np.interp(s_new, s_k, y_k), np.interp(s_new, s_k, yaw_k))

    def clipped(self, seconds: float | None) -> "Route":
        """The first ``seconds`` of this route (the same spline, a shorter span)."""
        if seconds is None or seconds >= self.duration:
            return self
        if seconds <= 0:
            raise ValueError(f"seconds must be positive, got {seconds}")
        clone = object.__new__(Route)
        clone.__dict__.update(self.__dict__)
        clone.t1 = self.t0 + float(seconds)
        return clone


@dataclass(frozen=True)
class PathSamples:
    """Points along the route's path every fixed arc length."""

    s: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray

    def normal(self) -> tuple[FloatArray, FloatArray]:
        """Unit vectors to the left of the direction of travel."""
        return -np.sin(self.heading), np.cos(self.heading)


# --------------------------------------------------------------------------- procedural


def _curvature_elements(cfg: RouteConfig, rng: np.random.Generator, ds: float) -> tuple[FloatArray, list[int]]:
    """Piecewise-constant curvature along the path (straights, turns, curves,
    roundabouts), and the sample indices where the vehicle must stop."""
    kappa: list[FloatArray] = []
    stops: list[int] = []
    total = 0.0

    def add(length: float, k: float) -> None:
        nonlocal total
        n = max(1, int(round(length / ds)))
        kappa.append(np.full(n, k))
        total += n * ds

    add(60.0, 0.0)
    while total < cfg.length_m:
        kind = rng.random()
        if kind < cfg.p_roundabout:
            radius = rng.uniform(12.0, 20.0)
            add(20.0, 0.0)
            add(radius * np.pi / 6, -1.0 / radius)  # right turn onto the ring
            add(radius * rng.choice([np.pi / 2, np.pi, 1.5 * np.pi]) + radius * np.pi / 3, 1.0 / radius)
            add(radius * np.pi / 6, -1.0 / radius)  # exit
        elif kind < 0.55:
            radius = rng.uniform(10.0, 25.0)
            add(radius * np.pi / 2, rng.choice([-1.0, 1.0]) / radius)  # a 90 degree junction turn
        elif kind < 0.75:
            radius = rng.uniform(60.0, 250.0)
            add(radius * rng.uniform(0.2, 0.8), rng.choice([-1.0, 1.0]) / radius)  # a bend
        add(rng.uniform(80.0, 300.0), 0.0)
        if rng.random() < cfg.p_stop:
            stops.append(int(round(total / ds)) - 1)
    if not stops:  # every drive meets at least one red light
        stops.append(int(round(total / ds / 2)))
    add(40.0, 0.0)
    return np.concatenate(kappa), stops


def procedural_route(cfg: RouteConfig, rng: np.random.Generator, start_time: float = 0.0) -> Route:
    """A drive of at least ``cfg.length_m`` metres with stops and speed changes.

    The path is built in arc length (smoothed curvature, so heading and
    position are smooth), then driven in time by a speed controller that
    respects the speed limit of each stretch, the lateral-acceleration limit of
    the curves, the braking distance to the next stop, and then low-pass
    filtered so that the acceleration (what the IMU sees) is continuous."""
    ds = 0.25
    kappa, stops = _curvature_elements(cfg, rng, ds)
    kappa = gaussian_filter1d(kappa, 6.0 / ds, mode="nearest")
    heading = np.concatenate(([0.0], np.cumsum(kappa[:-1]) * ds))
    px = np.concatenate(([0.0], np.cumsum(np.cos(heading[:-1])) * ds))
    py = np.concatenate(([0.0], np.cumsum(np.sin(heading[:-1])) * ds))
    s_grid = np.arange(kappa.size) * ds

    # speed limit along the path: a cruise speed per stretch, slower in curves
    n_stretch = int(np.ceil(s_grid[-1] / 250.0)) + 1
    cruise = rng.uniform(cfg.min_cruise, cfg.max_speed, n_stretch)[(s_grid // 250.0).astype(int)]
    v_lim = np.minimum(cruise, np.sqrt(cfg.max_lateral_accel / np.maximum(np.abs(kappa), 1e-6)))
    v_lim = np.minimum(v_lim, cfg.max_speed)
    # braking envelope of the speed limit itself (slow down before a curve)
    for i in range(kappa.size - 2, -1, -1):
        v_lim[i] = min(v_lim[i], np.sqrt(v_lim[i + 1] ** 2 + 2 * 0.8 * cfg.max_accel * ds))
    stop_arcs = [k * ds for k in sorted(stops)] + [s_grid[-1]]

    dt = 0.02
    s, v, clock, rest = 0.0, 0.0, 0.0, cfg.initial_rest
    next_stop = 0
    times, arcs = [], []
    while s < s_grid[-1] - 1.0:
        times.append(clock)
        arcs.append(s)
        clock += dt
        if rest > 0:
            rest -= dt
            continue
        to_stop = stop_arcs[next_stop] - s
        target = min(v_lim[min(int(s / ds), kappa.size - 1)], np.sqrt(2 * 0.8 * cfg.max_accel * max(to_stop, 0.0)))
        v = min(v + cfg.max_accel * dt, target) if target >= v else max(v - 1.5 * cfg.max_accel * dt, target)
        if to_stop < 0.3 and next_stop < len(stop_arcs) - 1:
            v, rest = 0.0, cfg.stop_seconds
            next_stop += 1
            continue
        s += max(v, 0.05) * dt
    t_arr = np.asarray(times)
    s_arr = np.asarray(arcs)
    # smooth the speed (jerk-limited driving), keeping the distance covered
    speed = gaussian_filter1d(np.gradient(s_arr, dt), 0.4 / dt, mode="nearest")
    s_arr = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)))
    knots = slice(None, None, 5)
    tk, sk = t_arr[knots], s_arr[knots]
    x = np.interp(sk, s_grid, px)
    y = np.interp(sk, s_grid, py)
    yaw = np.interp(sk, s_grid, heading)
    return Route(tk + start_time, x, y, yaw)


# --------------------------------------------------------------------------- real


def route_from_radar_poses(path: Path, cfg: RouteConfig) -> Route:
    """The smoothed route of a real Boreas drive, read by the Boreas reader from
    ``<sequence>/applanix/radar_poses.csv`` (``path`` is that file or the
    sequence folder), in a local frame whose origin is the first pose (ENU
    axes kept, so the drive's headings stay true)."""
    from ..datasets.boreas import BoreasReader

    path = Path(path)
    root = path.parent.parent if path.suffix == ".csv" else path
    expected = root / "applanix" / "radar_poses.csv"
    if path.suffix == ".csv" and path.resolve() != expected.resolve():
        raise DatasetError(f"{path}: a trajectory must sit in a Boreas sequence as <sequence>/applanix/radar_poses.csv")
    gt = BoreasReader(root, strict=True).ground_truth()
    if gt is None or len(gt) < 4:
        raise DatasetError(f"{expected}: no usable poses (need at least 4)")
    return Route(gt.t, gt.x - gt.x[0], gt.y - gt.y[0], gt.yaw, smoothing=cfg.trajectory_smoothing)
