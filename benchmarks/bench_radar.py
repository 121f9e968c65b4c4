"""Per-stage timings of the radar front end (``fdrio bench`` calls :func:`bench_radar`).

Why a synthetic scan: the cost of every stage depends on the geometry (400
azimuths x 3360 bins, the Boreas CIR204 layout; a 640 px image), not on what
the radar saw, so the benchmark needs no data set. Each repetition uses fresh
azimuths (a slightly different start angle), so the polar -> cartesian time
includes the per-scan azimuth lookup that real scans with jittering encoder
angles pay.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np

from fdrio.config import RadarConfig
from fdrio.datasets.base import RadarScan
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.radar.odometry import RadarFrontEnd, refined_radar_config


def _synthetic_scan(seed: int) -> RadarScan:
    rng = np.random.default_rng(seed)
    g = BOREAS_OLD
    azimuths = (rng.uniform(0.0, 1e-3) + np.arange(g.n_azimuths) * 2.0 * np.pi / g.n_azimuths) % (2.0 * np.pi)
    azimuths = np.sort(azimuths)
    power = rng.integers(0, 60, (g.n_azimuths, g.n_bins), dtype=np.uint8)
    times = seed * g.sweep_period + np.linspace(0.0, g.sweep_period, g.n_azimuths, endpoint=False)
    return RadarScan(float(times[g.n_azimuths // 2 - 1]), times, azimuths, power, g.range_resolution, g.range_offset, f"synthetic-{seed}")


def _time_ms(fn: Callable[[], object], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def bench_radar(repeats: int = 20) -> list[dict]:
    """Rows ``{"config", "stage", "ms_mean", "ms_median", "ms_min", "repeats"}``
    for the paper's configuration and the refined one: polar->cart, prepare
    (windowed FFT + rotation signature), rotation, translation, and the total
    per scan (one prepare and one registration)."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    scans = [_synthetic_scan(i) for i in range(repeats + 1)]
    rows: list[dict] = []
    for name, config in (("paper", RadarConfig()), ("refined", refined_radar_config())):
        front_end = RadarFrontEnd(dataclasses.replace(config), BOREAS_OLD.cart_resolution)
        images = iter(scans)
        polar = _time_ms(lambda: front_end.cartesian(next(images)), repeats)
        image = front_end.cartesian(scans[0])
        prepare = _time_ms(lambda: front_end.prepare_image(image, 0.0, 0.0), repeats)
        a = front_end.prepare(scans[0])
        b = front_end.prepare(scans[1])
        rotation = _time_ms(lambda: front_end.rotation(a, b), repeats)
        angle, _ = front_end.rotation(a, b)
        translation = _time_ms(lambda: front_end.translation(a, b, angle), repeats)
        total = [sum(v) for v in zip(polar, prepare, rotation, translation)]
        for stage, ms in (("polar->cart", polar), ("prepare", prepare), ("rotation", rotation), ("translation", translation), ("total per scan", total)):
            rows.append(
                {
                    "config": name,
                    "stage": stage,
                    "ms_mean": float(np.mean(ms)),
                    "ms_median": float(np.median(ms)),
                    "ms_min": float(np.min(ms)),
                    "repeats": repeats,
                }
            )
    return rows


if __name__ == "__main__":
    for row in bench_radar():
        print(f"{row['config']:8s} {row['stage']:15s} mean {row['ms_mean']:7.2f} ms  median {row['ms_median']:7.2f} ms  min {row['ms_min']:7.2f} ms")
