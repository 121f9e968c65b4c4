"""Per-stage timings of the radar front end (``fdrio bench`` calls :func:`bench_radar`).

Why a synthetic scan: the cost of every stage depends on the geometry (400
azimuths x 3360 bins, the Boreas CIR204 layout; a 640 px image), not on what
the radar saw, so the benchmark needs no data set. Each repetition uses fresh
azimuths (a slightly different start angle), so the polar -> cartesian time
includes the per-scan azimuth lookup that real scans with jittering encoder
angles pay.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path
from typing import Callable

import numpy as np

from fdrio.config import RadarConfig
from fdrio.datasets.base import RadarScan
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.datasets.oxford import OxfordReader, frd_to_flu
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


def accuracy_configs() -> dict[str, RadarConfig]:
    """The paper's configuration, each trap fix added in turn, and the refined one."""
    paper = RadarConfig()
    window = dataclasses.replace(paper, window="disc", near_range_mask=10.0)
    fourier_mellin = dataclasses.replace(window, rotation_angular_cutoff=0.1, rotation_whitening=0.0, peak_refinement="parabolic")
    return {
        "paper": paper,
        "+disc window, near mask": window,
        "+angular cutoff, whitening 0, parabolic": fourier_mellin,
        "refined (+angle search, low-pass)": refined_radar_config(),
    }


def oxford_pair_errors(root: str | Path, resolution: float = BOREAS_OLD.cart_resolution) -> list[dict]:
    """Per configuration: yaw error (deg) and translation error (fraction of
    the step) of every consecutive pair of an Oxford folder against its
    ``radar_odometry.csv`` (converted to FLU), and their medians."""
    root = Path(root)
    scans = list(OxfordReader(root).scans())
    with open(root / "radar_odometry.csv") as f:
        truth = [frd_to_flu(float(r["x"]), float(r["y"]), float(r["yaw"])) for r in csv.DictReader(f)]
    rows = []
    for name, config in accuracy_configs().items():
        front_end = RadarFrontEnd(config, resolution)
        prepared = [front_end.prepare(s) for s in scans]
        yaw, trans = [], []
        for (a, b), (dx, dy, dyaw) in zip(zip(prepared, prepared[1:]), truth):
            r = front_end.register(a, b)
            yaw.append(float(np.degrees(r.dyaw - dyaw)))
            trans.append(float(np.hypot(r.dx - dx, r.dy - dy) / np.hypot(dx, dy)))
        rows.append(
            {
                "config": name,
                "yaw_error_deg": yaw,
                "translation_error_fraction": trans,
                "median_abs_yaw_error_deg": float(np.median(np.abs(yaw))),
                "median_translation_error_percent": float(100.0 * np.median(trans)),
            }
        )
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--oxford", type=Path, help="also measure accuracy on this Oxford folder (radar/, radar_odometry.csv)")
    args = parser.parse_args()
    for row in bench_radar(args.repeats):
        print(f"{row['config']:8s} {row['stage']:15s} mean {row['ms_mean']:7.2f} ms  median {row['ms_median']:7.2f} ms  min {row['ms_min']:7.2f} ms")
    if args.oxford:
        for row in oxford_pair_errors(args.oxford):
            print(
                f"{row['config']:42s} yaw err deg {' '.join(f'{v:+.3f}' for v in row['yaw_error_deg'])}"
                f" (median |.| {row['median_abs_yaw_error_deg']:.3f})"
                f"  trans err % {' '.join(f'{100 * v:.1f}' for v in row['translation_error_fraction'])}"
                f" (median {row['median_translation_error_percent']:.1f})"
            )
