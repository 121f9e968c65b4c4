"""Render one spinning-radar sweep: the world seen azimuth by azimuth, to 8-bit log power.

Why it is built this way (each step is a property of the real sensor that a
scan matcher must survive):

* every azimuth is seen from the pose at its own timestamp (motion
  distortion): each scatterer is assigned to the azimuth that looks at it
  *when the sensor is where it is at that moment* (fixed-point steps); at the
  seam of the sweep a scatterer is seen twice, from the start pose and from
  the end pose, as the real sensor does;
* occlusion: a z-buffer of rays, each cast from the pose of its azimuth; a
  scatterer behind a surface keeps only that surface's transmission (walls
  ~5 %, fences and vegetation more), a surface never hides its own echoes;
* the echo field is coherent: scatterers add as complex amplitudes with
  random phases, so neighbouring echoes interfere (speckle), and each echo's
  strength also fluctuates from scan to scan;
* the antenna pattern (two-way Gaussian main lobe from the one-way
  ``beam_width_deg``, side lobes) and the range response (a few bins and a
  side-lobe skirt) are convolutions of that field, done by FFT;
* Doppler: an FMCW up-chirp measures a closing target nearer by
  ``beta * closing speed`` (Burnett et al., RA-L 2021, where the correction
  adds ``beta * v . u`` back along the ray);
* range loss, attenuation, multipath ghosts, a noise floor that rises near the
  sensor, feed leakage in the first bins, soft receiver saturation, and the
  Navtech's output: ``round(20 log10(A))`` of an integer amplitude, which
  gives real scans their comb of levels 0, 6, 10, 12, 14, ...
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import fft as sp_fft

from ..datasets.constants import RadarGeometry
from .config import RenderConfig
from .route import Route
from .world import Occluders, Scatterers, World

FloatArray = NDArray[np.float64]
_HITS = 3  # surfaces remembered per occlusion ray


def sensor_poses(route: Route, azimuth_times: FloatArray, motion_distortion: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pose of the sensor for each azimuth (the scan-middle pose for all when
    motion distortion is off)."""
    if motion_distortion:
        return route.pose(azimuth_times)
    mid = azimuth_times[azimuth_times.size // 2 - 1]
    x, y, yaw = route.pose(np.array([mid]))
    n = azimuth_times.size
    return np.repeat(x, n), np.repeat(y, n), np.repeat(yaw, n)


def occlusion_buffer(occ: Occluders, ox: FloatArray, oy: FloatArray, world_angle: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """The nearest ``_HITS`` surfaces along each ray (origin ox, oy; direction
    world_angle): their ranges (inf: none), transmissions and surface ids,
    each ``(n_rays, _HITS)`` sorted by range."""
    n = world_angle.size
    if len(occ) == 0:
        return np.full((n, _HITS), np.inf), np.ones((n, _HITS)), np.full((n, _HITS), -1, np.int64)
    # float32: centimetres are plenty for a z-buffer, and it halves the memory traffic
    f32 = np.float32
    dx, dy = np.cos(world_angle).astype(f32)[:, None], np.sin(world_angle).astype(f32)[:, None]
    ex, ey = (occ.x1 - occ.x0).astype(f32)[None, :], (occ.y1 - occ.y0).astype(f32)[None, :]
    cx, cy = float(np.mean(ox)), float(np.mean(oy))  # local origin keeps float32 precise
    wx = (occ.x0 - cx).astype(f32)[None, :] - (ox - cx).astype(f32)[:, None]
    wy = (occ.y0 - cy).astype(f32)[None, :] - (oy - cy).astype(f32)[:, None]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / denom  # range along the ray
        u = (wx * dy - wy * dx) / denom  # position along the segment
    t = np.where((u >= 0) & (u <= 1) & (t > 0) & np.isfinite(t), t, f32(np.inf))
    k = min(_HITS, t.shape[1])
    idx = np.argpartition(t, k - 1, axis=1)[:, :k] if t.shape[1] > k else np.tile(np.arange(t.shape[1]), (n, 1))
    rng_k = np.take_along_axis(t, idx, axis=1)
    order = np.argsort(rng_k, axis=1)
    idx, rng_k = np.take_along_axis(idx, order, axis=1), np.take_along_axis(rng_k, order, axis=1)
    trans, surf = occ.transmission[idx], occ.surface[idx]
    if k < _HITS:
        pad = _HITS - k
        rng_k = np.hstack([rng_k, np.full((n, pad), np.inf)])
        trans = np.hstack([trans, np.ones((n, pad))])
        surf = np.hstack([surf, np.full((n, pad), -1, np.int64)])
    return rng_k, trans, surf


def _beam_kernel(cfg: RenderConfig, az_step: float, n_az: int) -> FloatArray:
    """Two-way antenna amplitude pattern on an ``n_az``-row grid, centred on row 0
    (negative offsets wrap to the end, as the FFT convolution wants)."""
    d = (np.mod(np.arange(n_az) + n_az // 2, n_az) - n_az // 2) * az_step
    fwhm = np.radians(cfg.beam_width_deg)
    main_db = -24.0 * (d / fwhm) ** 2  # twice the one-way Gaussian -3 dB at fwhm / 2
    extent = np.radians(cfg.side_lobe_extent_deg)
    side_db = np.where(np.abs(d) <= extent, cfg.side_lobe_db - 6.0 * np.abs(d) / extent, -200.0)
    return 10.0 ** (np.maximum(main_db, side_db) / 20.0)


def _range_kernel(cfg: RenderConfig, resolution: float, n_fft: int) -> FloatArray:
    """Range response (Gaussian main lobe, side-lobe skirt) on an ``n_fft`` grid centred on 0."""
    d = (np.mod(np.arange(n_fft) + n_fft // 2, n_fft) - n_fft // 2) * resolution
    main_db = 20.0 * np.log10(np.maximum(np.exp(-0.5 * (d / cfg.range_spread_m) ** 2), 1e-10))
    extent = cfg.range_side_lobe_extent_m
    side_db = np.where(np.abs(d) <= extent, cfg.range_side_lobe_db - 15.0 * np.abs(d) / extent, -200.0)
    return 10.0 ** (np.maximum(main_db, side_db) / 20.0)


def _respond(field: NDArray[np.complex64], cfg: RenderConfig, az_step: float, resolution: float) -> NDArray[np.complex64]:
    """Convolve the echo field with the beam and the range response, in the
    Fourier domain (the caller pads the azimuth rows, range is zero-padded here)."""
    n_az, n_bins = field.shape
    n_fft = sp_fft.next_fast_len(n_bins + int(np.ceil(cfg.range_side_lobe_extent_m / resolution)) + 8)
    beam = sp_fft.fft(_beam_kernel(cfg, az_step, n_az))
    rker = sp_fft.fft(_range_kernel(cfg, resolution, n_fft))
    spectrum = sp_fft.fft2(field, s=(n_az, n_fft))
    spectrum *= (beam[:, None] * rker[None, :]).astype(np.complex64)
    return sp_fft.ifft2(spectrum)[:, :n_bins]


def _assign_azimuths(
    scat: Scatterers, px: FloatArray, py: FloatArray, pyaw: FloatArray, pad: int, az0: float, az_step: float, start: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Fractional row (of the sweep; may run ``pad`` rows past either end), range
    and extended-timeline index of every scatterer, seen from the pose of the
    row that looks at it; the fixed point nearest to the ``start`` rows.

    The pose arrays cover rows ``-pad .. n + pad - 1`` (index = row + pad)."""
    n_az = px.size - 2 * pad
    row = np.asarray(start, np.float64)
    for _ in range(3):
        e = np.clip(np.round(row).astype(np.int64) + pad, 0, px.size - 1)
        dx, dy = scat.x - px[e], scat.y - py[e]
        # the sensor angle runs clockwise from forward: yaw - world angle
        phi = np.mod(pyaw[e] - np.arctan2(dy, dx), 2 * np.pi)
        frac = np.mod((phi - az0) / az_step, n_az)
        # the turn (before, during or after this sweep) nearest to the current guess
        row = frac + n_az * np.round((row - frac) / n_az)
    return row, np.hypot(dx, dy), e


def _both_sides_of_the_seam(scat: Scatterers, px: FloatArray, py: FloatArray, pyaw: FloatArray, pad: int, az0: float, az_step: float) -> tuple[Scatterers, FloatArray, FloatArray, NDArray[np.int64]]:
    """Assign every scatterer to its row; one near the start/end of the sweep
    is also seen half a turn of time later/earlier from the other end (the
    sensor has moved meanwhile), so it gets a second solution there."""
    n_az = px.size - 2 * pad
    row, rng_m, e = _assign_azimuths(scat, px, py, pyaw, pad, az0, az_step, np.full(len(scat), n_az / 2 - 1))
    early, late = np.flatnonzero(row < pad), np.flatnonzero(row > n_az - 1 - pad)
    if early.size + late.size == 0:
        return scat, row, rng_m, e
    again = np.concatenate([early, late])
    start = np.concatenate([row[early] + n_az, row[late] - n_az])
    row2, rng2, e2 = _assign_azimuths(scat.take(again), px, py, pyaw, pad, az0, az_step, start)
    both = scat.take(np.concatenate([np.arange(len(scat)), again]))
    return both, np.concatenate([row, row2]), np.concatenate([rng_m, rng2]), np.concatenate([e, e2])


def render_scan(
    world: World,
    route: Route,
    azimuth_times: FloatArray,
    azimuths: FloatArray,
    geometry: RadarGeometry,
    cfg: RenderConfig,
    rng: np.random.Generator,
) -> NDArray[np.uint8]:
    """The ``(n_azimuths, n_bins)`` 8-bit power of one sweep.

    ``azimuths`` are the sensor's angles (rad, clockwise from forward, evenly
    spaced); ``azimuth_times`` the time each was measured."""
    n_az, n_bins = azimuths.size, geometry.n_bins
    az_step = 2 * np.pi / n_az
    max_range = n_bins * geometry.range_resolution + geometry.range_offset
    # the timeline runs a beam width past both ends of the sweep, so that the
    # rows at the seam see what the antenna sees just before / after the sweep
    pad = int(np.ceil(np.radians(cfg.side_lobe_extent_deg) / az_step)) + 2
    dt = (azimuth_times[-1] - azimuth_times[0]) / (n_az - 1)
    t_ext = np.clip(azimuth_times[0] + np.arange(-pad, n_az + pad) * dt, route.t0, route.t1)
    t_ext[pad : pad + n_az] = azimuth_times
    px, py, pyaw = sensor_poses(route, t_ext, cfg.motion_distortion)
    mid = pad + n_az // 2 - 1
    scat, occ = world.local(float(px[mid]), float(py[mid]), max_range + 10.0, float(t_ext[mid]))

    # --- occlusion z-buffer: rays cast from the pose of their azimuth
    n_rays = n_az * cfg.occlusion_rays
    ray_az = pad + np.arange(n_rays) // cfg.occlusion_rays
    ray_phi = azimuths[0] + np.arange(n_rays) * (2 * np.pi / n_rays)
    hit_r, hit_t, hit_s = occlusion_buffer(occ, px[ray_az], py[ray_az], pyaw[ray_az] - ray_phi)

    # --- each scatterer at its own azimuth's pose
    scat, row, rng_m, a = _both_sides_of_the_seam(scat, px, py, pyaw, pad, float(azimuths[0]), az_step)
    ray = np.round(np.mod(row, n_az) * cfg.occlusion_rays).astype(np.int64) % n_rays
    in_front = (hit_r[ray] < rng_m[:, None] - 0.2) & (hit_s[ray] != scat.surface[:, None])
    transmission = np.prod(np.where(in_front, hit_t[ray], 1.0), axis=1)

    level = scat.level_db + cfg.gain_db
    world_dir = np.arctan2(scat.y - py[a], scat.x - px[a])
    facing = np.isfinite(scat.normal)
    if facing.any():
        cos_inc = np.abs(np.cos(world_dir[facing] - scat.normal[facing]))
        level[facing] += 20.0 * cfg.incidence_exponent * np.log10(np.maximum(cos_inc, 0.05))
    r_safe = np.maximum(rng_m, 0.5)
    level += -cfg.range_loss_db * np.log10(r_safe / 10.0) - cfg.attenuation_db_per_m * rng_m
    level += 10.0 * np.log10(np.maximum(transmission, 1e-12))
    level += rng.normal(0.0, cfg.speckle_db, level.size)

    # --- Doppler: the closing speed shortens the measured range
    measured = rng_m.copy()
    if cfg.doppler_beta:
        t_a = t_ext[a]
        svx, svy = route.world_velocity(t_a)
        ux, uy = np.cos(world_dir), np.sin(world_dir)
        closing = (svx - scat.vx) * ux + (svy - scat.vy) * uy
        measured -= cfg.doppler_beta * closing

    # --- multipath ghosts: an echo again further out on the same azimuth
    ghost = (level > cfg.ghost_min_db) & (rng.random(level.size) < cfg.ghost_probability)
    frac = np.concatenate([row, row[ghost]]) + pad
    measured = np.concatenate([measured, measured[ghost] + rng.uniform(3.0, 20.0, ghost.sum())])
    level = np.concatenate([level, level[ghost] - cfg.ghost_loss_db])

    # --- coherent deposit (bilinear in azimuth and range), then beam and range response
    field = _deposit(frac, (measured - geometry.range_offset) / geometry.range_resolution, level, n_az + 2 * pad, n_bins, rng)
    field = _respond(field, cfg, az_step, geometry.range_resolution)[pad : pad + n_az]
    re, im = np.ascontiguousarray(field.real), np.ascontiguousarray(field.imag)

    # --- receiver: leakage, noise floor, integer amplitude, 20 log10, saturation
    r_bins = np.arange(n_bins) * geometry.range_resolution + geometry.range_offset
    leak = (10.0 ** (cfg.leakage_db / 20.0) * np.exp(-0.5 * (np.maximum(r_bins, 0.0) / cfg.leakage_range) ** 4)).astype(np.float32)
    sigma = (cfg.noise_far + (cfg.noise_near - cfg.noise_far) * np.exp(-np.maximum(r_bins, 0.0) / cfg.noise_near_range)).astype(np.float32)
    n_leak = int(np.count_nonzero(leak > 1.0))
    re[:, :n_leak] += leak[None, :n_leak] * np.exp(rng.normal(0.0, 0.35, (n_az, n_leak))).astype(np.float32)
    re += rng.standard_normal((n_az, n_bins), dtype=np.float32) * sigma[None, :]
    im += rng.standard_normal((n_az, n_bins), dtype=np.float32) * sigma[None, :]
    # amplitudes below 1 read as level 0 like amplitude 1 (20 log10 1 = 0)
    amplitude = np.maximum(np.floor(np.hypot(re, im)), np.float32(1.0))
    return np.round(_saturate(np.float32(20.0) * np.log10(amplitude), cfg)).astype(np.uint8)


def _saturate(level: NDArray[np.float32], cfg: RenderConfig) -> NDArray[np.float32]:
    """Soft receiver saturation: linear below the knee, then compressed so that
    the output approaches (never reaches) the ceiling, as real scans' level
    histograms fade out instead of piling up at a clip value."""
    knee, ceiling = np.float32(cfg.saturation_knee_db), np.float32(min(cfg.saturation_db, 255.0))
    over = np.maximum(level - knee, np.float32(0.0))
    return np.where(level > knee, knee + over / (np.float32(1.0) + over / (ceiling - knee)), level)


def _deposit(frac_az: FloatArray, bin_pos: FloatArray, level_db: FloatArray, n_az: int, n_bins: int, rng: np.random.Generator) -> NDArray[np.complex64]:
    """Sum complex echoes (amplitude from dB, random phase) into the polar grid."""
    keep = (bin_pos >= 0) & (bin_pos < n_bins - 1) & (frac_az >= 0) & (frac_az < n_az - 1)
    frac_az, bin_pos, level_db = frac_az[keep], bin_pos[keep], level_db[keep]
    amp = 10.0 ** (level_db / 20.0) * np.exp(1j * rng.uniform(0, 2 * np.pi, level_db.size))
    a0 = np.floor(frac_az).astype(np.int64)
    b0 = np.floor(bin_pos).astype(np.int64)
    fa, fb = frac_az - a0, bin_pos - b0
    index = np.concatenate([(a0 + da) * n_bins + b0 + db for da in (0, 1) for db in (0, 1)])
    weight = np.concatenate([amp * wa * wb for wa in (1 - fa, fa) for wb in (1 - fb, fb)])
    size = n_az * n_bins
    re = np.bincount(index, weights=weight.real, minlength=size)
    im = np.bincount(index, weights=weight.imag, minlength=size)
    return (re + 1j * im).reshape(n_az, n_bins).astype(np.complex64)
