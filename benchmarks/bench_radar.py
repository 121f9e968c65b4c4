"""Radar front-end figures for development: per-stage timings (the same as
``fdrio bench``, which owns that code in :mod:`fdrio.bench`) and, with
``--oxford``, the accuracy of each trap fix on the real Oxford pairs and the
diagnosis of their translation error (range resolution, bin centre, image
resolution, cross-power weighting, motion distortion, image regions).
Motion distortion is removed with the library's own de-skew
(:mod:`fdrio.radar.motion`) at the ground truth's velocities.

Why the accuracy part stays here: it needs a real Oxford folder with ground
truth, and it compares intermediate configurations that only matter while
the front end is being developed.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import cv2
import numpy as np

from fdrio.bench import _timed, bench_radar
from fdrio.config import RadarConfig
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.datasets.oxford import OxfordReader, frd_to_flu
from fdrio.radar.motion import Deskewer, SweepTiming
from fdrio.radar.odometry import RadarFrontEnd, build_window, refined_radar_config
from fdrio.radar.polar import pixel_coordinates
from fdrio.radar.translation import TranslationEstimator, turn_image


def accuracy_configs() -> dict[str, RadarConfig]:
    """The paper's configuration (its 2-D rotation correlation), the same
    with the radii summed first (the refined preset's 1-D correlation), each
    trap fix added to that in turn, and the refined configuration."""
    paper = RadarConfig()
    radial_sum = dataclasses.replace(paper, rotation_correlation="radial_sum")
    window = dataclasses.replace(radial_sum, window="disc", near_range_mask=10.0)
    fourier_mellin = dataclasses.replace(window, rotation_angular_cutoff=0.1, rotation_whitening=0.0, peak_refinement="parabolic")
    return {
        "paper": paper,
        "paper, radii summed (1-D correlation)": radial_sum,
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
    truth = _truth(root)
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


def rotation_correlation_costs(root: str | Path, repeats: int, resolution: float = BOREAS_OLD.cart_resolution) -> list[dict]:
    """CPU time (ms, median over ``repeats``) of the rotation signature (once
    per scan) and the rotation estimate (once per pair) with each
    ``rotation_correlation``, paper settings otherwise, on the first two
    scans of an Oxford folder. CPU time, so that a loaded machine inflates it
    less than the wall clock."""
    scans = list(OxfordReader(Path(root)).scans())[:2]
    rows = []
    for correlation in ("2d", "radial_sum"):
        front_end = RadarFrontEnd(dataclasses.replace(RadarConfig(), rotation_correlation=correlation), resolution)
        a, b = (front_end.prepare(s) for s in scans)
        rotation = front_end._rotation
        rows.append({
            "correlation": correlation,
            "signature_ms": float(np.median(_timed(lambda: rotation.signature(a.spectrum), repeats)[1])),
            "estimate_ms": float(np.median(_timed(lambda: rotation.estimate(a.signature, b.signature), repeats)[1])),
        })
    return rows


def _truth(root: Path) -> list[tuple[float, float, float]]:
    with open(root / "radar_odometry.csv") as f:
        return [frd_to_flu(float(r["x"]), float(r["y"]), float(r["yaw"])) for r in csv.DictReader(f)]


def translation_diagnostics(root: str | Path) -> list[dict]:
    """Signed length error of every Oxford pair (m) under the variants that
    could explain it, with the refined configuration: a scale error moves all
    pairs alike, a pixel-level one changes with the image resolution, motion
    distortion goes away with per-azimuth compensation, a moving object shows
    in one image region only."""
    root = Path(root)
    scans = list(OxfordReader(root).scans())
    truth = _truth(root)
    length = np.hypot(*np.array(truth)[:, :2].T)
    dts = [b.timestamp - a.timestamp for a, b in zip(scans, scans[1:])]
    pair_velocity = [np.array(m) / dt for m, dt in zip(truth, dts)]
    velocity = [np.mean(pair_velocity[max(k - 1, 0) : k + 1], axis=0) for k in range(len(scans))]
    base = refined_radar_config()

    def row(name: str, measured: list[float]) -> dict:
        err = np.array(measured) - length
        return {
            "variant": name,
            "error_m": err.tolist(),
            "error_percent": (100.0 * err / length).tolist(),
            "median_abs_percent": float(100.0 * np.median(np.abs(err) / length)),
            "total_percent": float(100.0 * (np.sum(measured) / length.sum() - 1.0)),
        }

    def registered(config: RadarConfig, resolution: float, images: list[np.ndarray] | None = None) -> list[float]:
        fe = RadarFrontEnd(config, resolution)
        images = images if images is not None else [fe.cartesian(s) for s in scans]
        prepared = [fe.prepare_image(im, s.timestamp, s.timestamp) for im, s in zip(images, scans)]
        return [float(np.hypot(r.dx, r.dy)) for r in (fe.register(a, b) for a, b in zip(prepared, prepared[1:]))]

    res = BOREAS_OLD.cart_resolution
    fe = RadarFrontEnd(base, res)
    rows = [row("refined (SDK: 0.0432 m bins at i * res)", registered(base, res))]
    for name, bin_res, offset in (("range resolution 0.0438 (dataset paper)", 0.0438, 0.0), ("SDK bin centre (i + 0.5) * 0.0432", 0.0432, 0.0216)):
        images = [fe.cartesian(dataclasses.replace(s, range_resolution=bin_res, range_offset=offset)) for s in scans]
        rows.append(row(name, registered(base, res, images)))
    for size, cart in ((1280, res / 2.0), (320, res * 2.0)):
        rows.append(row(f"image {size} px at {cart:.4f} m/px", registered(dataclasses.replace(base, image_size=size), cart)))
    rows.append(row("no Gaussian cross-power weighting", registered(dataclasses.replace(base, correlation_lowpass=0.0), res)))
    images = [fe.cartesian(s) for s in scans]
    deskew = Deskewer(base.image_size, res, base.turn_interpolation)
    compensated = [deskew(im, SweepTiming.of_scan(s), tuple(v)) for im, s, v in zip(images, scans, velocity)]
    rows.append(row("motion-compensated with the true velocities", registered(base, res, compensated)))
    x, y_right = pixel_coordinates(base.image_size, res)
    window = build_window(base, base.image_size, res)
    for name, mask in (("region front", x > 0), ("region back", x < 0), ("region left", y_right < 0), ("region right", y_right > 0)):
        soft = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 8.0)
        estimator = TranslationEstimator(base.image_size, window * soft, lowpass=base.correlation_lowpass, peak_refinement=base.peak_refinement)
        along = []
        for k, (dx, dy, dyaw) in enumerate(truth):  # yaw from the truth: the translation alone
            peak = estimator.correlate(estimator.spectrum(images[k]), turn_image(images[k + 1], dyaw, base.turn_interpolation))
            along.append(float(np.hypot(peak.shift[0] * res, peak.shift[1] * res)))
        rows.append(row(f"{name} (true yaw)", along))
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--oxford", type=Path, help="also measure accuracy on this Oxford folder (radar/, radar_odometry.csv)")
    args = parser.parse_args()
    for timing in bench_radar(args.repeats):
        row = timing.row()
        print(f"{row['config']:8s} {row['stage']:15s} median {row['ms_median']:7.2f} ms  min {row['ms_min']:7.2f} ms  CPU {row['cpu_ms_median']:7.2f} ms")
    if args.oxford:
        for row in rotation_correlation_costs(args.oxford, max(args.repeats, 5)):
            print(
                f"rotation_correlation {row['correlation']:10s} signature per scan {row['signature_ms']:6.2f} ms CPU"
                f"  estimate per pair {row['estimate_ms']:6.2f} ms CPU"
            )
        for row in oxford_pair_errors(args.oxford):
            print(
                f"{row['config']:42s} yaw err deg {' '.join(f'{v:+.3f}' for v in row['yaw_error_deg'])}"
                f" (median |.| {row['median_abs_yaw_error_deg']:.3f})"
                f"  trans err % {' '.join(f'{100 * v:.1f}' for v in row['translation_error_fraction'])}"
                f" (median {row['median_translation_error_percent']:.1f})"
            )
        print("translation diagnosis (refined config): signed length error per pair, m and %; median |%|; error of the summed length")
        for row in translation_diagnostics(args.oxford):
            print(
                f"{row['variant']:46s} m {' '.join(f'{v:+.3f}' for v in row['error_m'])}"
                f"  % {' '.join(f'{v:+.1f}' for v in row['error_percent'])}"
                f"  median {row['median_abs_percent']:.2f}  total {row['total_percent']:+.2f}"
            )
