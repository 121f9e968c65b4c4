"""``fdrio run`` (the whole method on one sequence) and ``fdrio register`` (one scan pair)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..datasets.base import labelled
from ..evaluation.kitti import BOREAS_STEP, KITTI_STEP
from ..evaluation.report import run_and_write
from ._common import add_config_arguments, add_sequence_arguments, config_from_args, open_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    run = subparsers.add_parser(
        "run",
        help="run FD-RIO on a sequence and write poses, metrics and plots",
        description="Run the whole method (radar phase correlation + IMU Kalman fusion) on one sequence. "
        "Writes poses_tum.txt (every fused event), poses_kitti.txt + times.txt (one pose per scan), "
        "<sequence>.txt (Boreas benchmark format, Boreas input only), metrics.json (with ground truth: "
        "KITTI drift) and plots into --out.",
    )
    add_sequence_arguments(run)
    add_config_arguments(run)
    run.add_argument("--out", type=Path, help="output folder (default: runs/<sequence>)")
    run.add_argument("--step", type=int, help=f"KITTI start-frame step (default {BOREAS_STEP} for Boreas, else {KITTI_STEP})")
    run.add_argument("--workers", type=int, help="scan-loading processes (default: one per CPU)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.set_defaults(func=run_command)

    reg = subparsers.add_parser(
        "register",
        help="print the motion between two radar scans as JSON",
        description="Register two scans by phase correlation and print the sensor motion from A (earlier) "
        "to B in A's frame: x forward, y left, yaw counter-clockwise positive, "
        'as {"dx": m, "dy": m, "dyaw": rad, "quality": ...}.',
    )
    reg.add_argument("scan_a", type=Path, metavar="SCAN_A")
    reg.add_argument("scan_b", type=Path, metavar="SCAN_B")
    reg.add_argument("--format", choices=("auto", "boreas", "mulran", "oxford"), default="auto",
                     help="dataset layout (default: detected from the scans' sequence folder)")
    add_config_arguments(reg)
    reg.set_defaults(func=register_command)


def summary_line(doc: dict) -> str:
    """One line a person reads at the end of a run."""
    parts = [f"{doc['scans']} scans, {doc['imu_samples']} IMU samples, {doc['radar_hz']:.1f} scans/s"]
    if "translation_error_percent" in doc:
        parts.append(f"drift {doc['translation_error_percent']:.2f} % / {doc['rotation_error_deg_per_100m']:.3f} deg/100m")
    elif "evaluation_error" in doc:
        parts.append(f"not evaluated: {doc['evaluation_error']}")
    if doc["skipped_inputs"]:
        parts.append(f"{len(doc['skipped_inputs'])} bad input item(s) skipped (listed in metrics.json)")
    return "; ".join(parts)


def run_command(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    reader = open_from_args(args)
    out = args.out or Path("runs") / reader.name
    doc, _ = run_and_write(reader, config, out, step=args.step, workers=args.workers, plots=not args.no_plots)
    print(f"{labelled(reader.name, reader.simulated)} ({reader.format_name}): {summary_line(doc)}")
    if doc["skipped_inputs"]:
        print(reader.report.summary(), file=sys.stderr)
    print(f"wrote {out}/")
    return 0


def register_command(args: argparse.Namespace) -> int:
    from ..datasets.registry import open_sequence
    from ..pipeline import cart_resolution
    from ..radar.odometry import RadarFrontEnd

    config = config_from_args(args)
    readers = [open_sequence(_sequence_root(p), args.format, strict=True) for p in (args.scan_a, args.scan_b)]
    front_end = RadarFrontEnd(config.radar, cart_resolution(config, readers[0].format_name))
    a, b = (front_end.prepare(r.read_scan(p)) for r, p in zip(readers, (args.scan_a, args.scan_b)))
    registration = front_end.register(a, b)
    print(json.dumps({
        "dx": registration.dx,
        "dy": registration.dy,
        "dyaw": registration.dyaw,
        "quality": registration.quality,
        "rotation_quality": registration.rotation_quality,
        "dt": b.timestamp - a.timestamp,
    }))
    return 0


def _sequence_root(scan: Path) -> Path:
    """The sequence folder a scan file belongs to: the first parent the format
    detection recognises (radar/<t>.png, sensor_data/radar/polar/<t>.png)."""
    from ..datasets.base import DatasetError
    from ..datasets.registry import detect_format

    if not scan.is_file():
        raise DatasetError(f"{scan}: scan file not found")
    for parent in scan.resolve().parents:
        try:
            detect_format(parent)
        except DatasetError:
            continue
        return parent
    raise DatasetError(f"{scan}: no parent folder looks like a Boreas, MulRan or Oxford sequence")
