"""How KISS-ICP's radar settings (k, threshold, voxel) were chosen, once.

Usage: ``python benchmarks/kiss_icp_settings.py SEQ [SEQ ...] [--workers N] [--json F]``

Each drive is decoded once (the 24 strongest bins of every azimuth are
kept, which is all any setting here reads); then KISS-ICP runs for the
issue's starting point (12 returns per azimuth above 0.25, voxel 0.8 m) and
one-at-a-time changes of each knob, and again around the better threshold
of that first round (:data:`SETTINGS`); every run is scored with the same
KITTI 2-D drift as ``fdrio compare``. The setting kept in
:data:`fdrio.baselines.kiss_icp_peer.DEFAULT` is the one with the best mean
over the drives given; it is not tuned per sequence. The README
("Trajectories on simulated drives") names the setting kept.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import time
from pathlib import Path

import numpy as np

from fdrio.baselines.kiss_icp_peer import KissRadarConfig, in_world, register_clouds, strongest_bins, strongest_returns
from fdrio.baselines.method import NotApplicable
from fdrio.baselines.scan_pool import load_scans
from fdrio.config import FdrioConfig
from fdrio.datasets.base import RadarScan
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.kitti import EvaluationError, default_step, evaluate_trajectory
from fdrio.pipeline.events import selected_scans

#: the most returns per azimuth any setting below reads
KEEP = 24
#: the project's issue 7 started KISS-ICP at 12 returns above 0.25, voxel 0.8 m
ISSUE = KissRadarConfig(k=12, threshold=0.25, voxel_size=0.8)


def one_at_a_time(centre: KissRadarConfig, thresholds: tuple[float, ...]) -> list[KissRadarConfig]:
    """``centre`` and each knob moved alone: k halved and doubled, the given
    thresholds, the voxel 0.5 and 1.2 m."""
    return [
        centre,
        *(dataclasses.replace(centre, k=k) for k in (centre.k // 2, centre.k * 2)),
        *(dataclasses.replace(centre, threshold=t) for t in thresholds),
        *(dataclasses.replace(centre, voxel_size=v) for v in (0.5, 1.2)),
    ]


#: two rounds: around the issue's setting, then around the threshold that
#: won the first round on seed 31 (0.35: fewer, stronger points)
SETTINGS = list(dict.fromkeys([
    *one_at_a_time(ISSUE, (0.15, 0.35)),
    *one_at_a_time(dataclasses.replace(ISSUE, threshold=0.35), (0.45, 0.55)),
]))


def _strongest_only(keep: int, scan: RadarScan) -> RadarScan:
    """The scan with every bin but the ``keep`` strongest of each azimuth zeroed
    (the same k strongest for any k <= keep), stored sparse to travel cheaply."""
    bins = strongest_bins(scan.power, keep)
    return dataclasses.replace(scan, power=np.stack((bins, np.take_along_axis(scan.power, bins, axis=1))).astype(np.uint16))


def _expanded(sparse: RadarScan, n_bins: int) -> RadarScan:
    power = np.zeros((sparse.power.shape[1], n_bins), np.uint8)
    np.put_along_axis(power, sparse.power[0].astype(np.intp), sparse.power[1].astype(np.uint8), axis=1)
    return dataclasses.replace(sparse, power=power)


def _label(s: KissRadarConfig) -> str:
    return f"k {s.k}, > {s.threshold:g}, voxel {s.voxel_size:g} m"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequences", nargs="+", type=Path)
    parser.add_argument("--workers", type=int)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    results: dict[str, dict[str, dict]] = {_label(s): {} for s in SETTINGS}
    for path in args.sequences:
        reader = open_sequence(path)
        n_bins = reader.read_scan(reader.scan_paths()[0]).n_bins
        paths = [p for _, p in selected_scans(reader, FdrioConfig())]
        factory = functools.partial(functools.partial, _strongest_only, KEEP)
        cached = [loaded.value for loaded in load_scans(reader, paths, factory, args.workers) if loaded.value is not None]
        gt, step = reader.ground_truth(), default_step(reader.format_name)
        for settings in SETTINGS:
            tick = time.perf_counter()
            clouds = (strongest_returns(_expanded(scan, n_bins), settings.k, settings.threshold) for scan in cached)
            try:
                registered = register_clouds(clouds, settings)
                metrics = evaluate_trajectory(gt, in_world(registered, gt), step=step)
                cell = {"t": metrics.translation_error_percent, "r": metrics.rotation_error_deg_per_100m,
                        "ms_per_frame": 1e3 * registered.register_s / max(len(registered.times), 1)}
            except (NotApplicable, EvaluationError) as err:
                cell = {"error": str(err)}
            results[_label(settings)][reader.name] = cell
            print(f"{reader.name}: {_label(settings)}: {cell} ({time.perf_counter() - tick:.0f} s)", flush=True)
    names = [open_sequence(p).name for p in args.sequences]
    print("\n| setting | " + " | ".join(names) + " | mean t % / deg/100m | ms/frame |")
    print("|---" * (len(names) + 3) + "|")
    for label, cells in results.items():
        ok = [c for c in cells.values() if "t" in c]
        per = [f"{c['t']:.2f} / {c['r']:.3f}" if "t" in c else "n/a" for c in cells.values()]
        mean = f"{np.mean([c['t'] for c in ok]):.2f} / {np.mean([c['r'] for c in ok]):.3f}" if len(ok) == len(cells) else "n/a"
        ms = f"{np.mean([c['ms_per_frame'] for c in ok]):.1f}" if ok else "n/a"
        print(f"| {label} | " + " | ".join(per) + f" | {mean} | {ms} |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
