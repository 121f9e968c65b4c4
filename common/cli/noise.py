"""``fdrio noise``: measure the filter's noise figures on sequences with ground truth."""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np

from ._common import FORMATS, add_config_arguments, config_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "noise",
        help="measure radar, IMU and motion noise on sequences with ground truth",
        description="Runs the radar front end on each sequence and compares it with the ground truth: the "
        "robust standard deviation of the radar velocity error (vx, vy; wz from a second pass with the "
        "radar's own rotation), the radar's own de-skewed yaw over its spans (kalman.radar_yaw_noise; measured on "
        "every pair that would measure it, stops or not), the IMU noise at standstill and the motion's random-walk densities. "
        "Prints a table per sequence and the pooled values (median over sequences) as a TOML [kalman] "
        "snippet; these are how the refined preset's noise defaults were set.",
    )
    parser.add_argument("paths", type=Path, nargs="+", metavar="PATH", help="sequence folders with ground truth")
    parser.add_argument("--format", choices=FORMATS, default="auto", help="dataset layout (default: detected)")
    add_config_arguments(parser)
    parser.add_argument("--workers", type=int, help="registration processes (default: one per CPU)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON")
    parser.set_defaults(func=run)


def _measure(path: Path, args: argparse.Namespace):
    from ..datasets.base import DatasetError, labelled
    from ..datasets.registry import open_sequence
    from ..evaluation.noise import measure_noise, radar_velocity_errors, robust_std
    from ..pipeline import own_yaw_throughout, run_offline

    config = config_from_args(args)
    reader = open_sequence(path, args.format)
    gt = reader.ground_truth()
    if gt is None:
        raise DatasetError(f"{path}: no ground truth to measure the noise against")
    result = run_offline(reader, config, workers=args.workers, progress=True)
    spans = own_yaw_throughout(reader, config, result, workers=args.workers) if config.kalman.radar_yaw_until_stop else []
    figures = measure_noise(labelled(reader.name, reader.simulated), result.measurements, reader.imu(), gt, spans)
    if config.radar.gyro_prior:  # the radar's own yaw (no-IMU fallback) needs a pass without the gyro
        radar_only = copy.deepcopy(config)
        radar_only.radar.gyro_prior = False
        errors, measured = radar_velocity_errors(run_offline(reader, radar_only, workers=args.workers, progress=True).measurements, gt)
        figures = type(figures)(**{**figures.to_dict(), "radar_std": (*figures.radar_std[:2], robust_std(errors[measured, 2]))})
    return figures


def run(args: argparse.Namespace) -> int:
    rows = [_measure(path, args) for path in args.paths]
    print("| sequence | pairs | radar std vx, vy (m/s), wz (rad/s) | radar own yaw: spans, std (rad/s) | "
          "IMU std wz (rad/s), ax, ay (m/s^2) | motion density wz, ax, ay |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.sequence} | {r.radar_pairs} | {_triple(r.radar_std)} | {r.radar_yaw_spans}, {r.radar_yaw_std:.5f} | "
              f"{_triple(r.imu_std)} | {_triple(r.motion_density, '.2e')} |")
    pooled = {name: [float(np.nanmedian([getattr(r, name)[i] for r in rows])) for i in range(3)]
              for name in ("radar_std", "imu_std", "motion_density")}
    yaw_stds = [r.radar_yaw_std for r in rows if r.radar_yaw_spans]
    yaw_noise = float(np.median(yaw_stds)) if yaw_stds else float("nan")
    print("\nmedian over the sequences, as [kalman] settings:")
    print(f"radar_noise = [{_list(pooled['radar_std'])}]")
    print(radar_yaw_noise_line(yaw_noise))
    print(f"imu_noise = [{_list(pooled['imu_std'])}]")
    print(f"# process_noise for wz, ax, ay: {_list(pooled['motion_density'], '.3g')}")
    if args.json:
        args.json.write_text(json.dumps({"sequences": [r.to_dict() for r in rows], "median": {**pooled, "radar_yaw_std": yaw_noise}}, indent=2) + "\n")
    return 0


def radar_yaw_noise_line(noise: float) -> str:
    """The snippet's ``radar_yaw_noise`` line, or a TOML comment saying why
    there is none (a NaN would not parse): no pair measured the radar's own
    yaw, which needs an IMU and ``kalman.radar_yaw_until_stop``."""
    if np.isfinite(noise):
        return f"radar_yaw_noise = {noise:.4g}"
    return "# radar_yaw_noise: not measured (no pair measures the radar's own yaw: it needs an IMU and kalman.radar_yaw_until_stop)"


def _triple(values, fmt: str = ".4f") -> str:
    return ", ".join(format(v, fmt) for v in values)


def _list(values, fmt: str = ".4g") -> str:
    return ", ".join(format(v, fmt) for v in values)
