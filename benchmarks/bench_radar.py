"""Radar front-end figures for development: per-stage timings (the same as
``fdrio bench``, which owns that code in :mod:`fdrio.bench`) and, with
``--oxford``, the accuracy of each trap fix on the real Oxford pairs.

Why the accuracy part stays here: it needs a real Oxford folder with ground
truth, and it compares intermediate configurations that only matter while
the front end is being developed.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import numpy as np

from fdrio.bench import bench_radar
from fdrio.config import RadarConfig
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.datasets.oxford import OxfordReader, frd_to_flu
from fdrio.radar.odometry import RadarFrontEnd, refined_radar_config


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
    for timing in bench_radar(args.repeats):
        row = timing.row()
        print(f"{row['config']:8s} {row['stage']:15s} median {row['ms_median']:7.2f} ms  min {row['ms_min']:7.2f} ms  CPU {row['cpu_ms_median']:7.2f} ms")
    if args.oxford:
        for row in oxford_pair_errors(args.oxford):
            print(
                f"{row['config']:42s} yaw err deg {' '.join(f'{v:+.3f}' for v in row['yaw_error_deg'])}"
                f" (median |.| {row['median_abs_yaw_error_deg']:.3f})"
                f"  trans err % {' '.join(f'{100 * v:.1f}' for v in row['translation_error_fraction'])}"
                f" (median {row['median_translation_error_percent']:.1f})"
            )
