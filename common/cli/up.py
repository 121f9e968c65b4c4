"""``fdrio up``: the whole streaming system on this machine, for one sequence.

Starts replay, radar_odometry, fusion and logger as separate processes talking
Zenoh on loopback, replays the sequence, writes the MCAP log into ``--out``,
stops everything, and prints the metrics computed from that log (so what is
printed is what a user would get from ``fdrio evaluate --est RUN.mcap``).
A service that dies is restarted (see :mod:`fdrio.services.launcher`); the
restarts are printed, and when the logger itself was restarted the metrics
come from its files together.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..bus import BusSettings
from ..config import to_toml
from ..datasets.base import PoseSeries
from ._common import add_config_arguments, config_from_args
from .service import with_stream_overrides


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("up", help="run the four streaming services on loopback for one sequence")
    parser.add_argument("path", type=Path, nargs="?", default=None, help="sequence folder (default: the built-in demo sequence)")
    parser.add_argument("--out", type=Path, default=Path("logs"), help="folder for the MCAP log and the service logs (default: logs)")
    add_config_arguments(parser)
    parser.add_argument("--rate", type=float, default=None, help="1 real time, k x real time, 0 as fast as consumed (default: stream.rate)")
    parser.add_argument("--mode", choices=("lossless", "live"), default=None, help="delivery mode (default: stream.mode)")
    parser.add_argument("--timeout", type=float, default=None, help="give up after this many seconds")
    parser.add_argument("--vehicle", default=None, help="key namespace fdrio/<vehicle>/ (default: stream.vehicle)")
    parser.add_argument(
        "--zenoh-config", type=Path, default=None, metavar="FILE",
        help="zenoh json5 file for every process (e.g. a client of a site's router; default: a private loopback hub)",
    )
    parser.set_defaults(func=run)


def _default_sequence() -> Path:
    try:
        from .demo import demo_sequence_path
    except ImportError:
        raise FileNotFoundError("no built-in demo sequence in this build: give a sequence PATH") from None
    return Path(demo_sequence_path())


def read_run_poses(mcaps: list[Path]) -> PoseSeries:
    """The trajectory of a run logged in one or more files (a restarted
    logger's), in time order, each time once."""
    from ..mcaplog import read_poses

    parts = [read_poses(path) for path in mcaps]
    t, x, y, yaw = (np.concatenate([getattr(p, name) for p in parts]) for name in ("t", "x", "y", "yaw"))
    order = np.argsort(t, kind="stable")
    keep = np.r_[True, np.diff(t[order]) > 0]
    return PoseSeries(t[order][keep], x[order][keep], y[order][keep], yaw[order][keep])


def _print_metrics(mcaps: list[Path], sequence: Path) -> None:
    from ..datasets.registry import open_sequence
    from ..evaluation.kitti import EvaluationError, evaluate_trajectory
    from ..geometry import interpolate_poses
    from ..evaluation.kitti import default_step

    poses = read_run_poses(mcaps)
    print(f"poses in the log: {len(poses)}")
    reader = open_sequence(sequence)
    gt = reader.ground_truth()
    if gt is None:
        print("no ground truth: no metrics")
        return
    x, y, _ = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, poses.t[-1:])
    print(f"end-point error: {float(np.hypot(poses.x[-1] - x[0], poses.y[-1] - y[0])):.2f} m")
    try:
        metrics = evaluate_trajectory(gt, poses, step=default_step(reader.format_name), name=sequence.name)
    except EvaluationError as err:
        print(f"no KITTI metrics: {err}")
        return
    print(
        f"KITTI drift ({metrics.n_segments} segments, {metrics.path_length_m:.0f} m): "
        f"{metrics.translation_error_percent:.2f} % / {metrics.rotation_error_deg_per_100m:.3f} deg/100m"
    )


def run(args: argparse.Namespace) -> int:
    from ..services.launcher import launch

    config = with_stream_overrides(config_from_args(args), rate=args.rate, mode=args.mode, vehicle=args.vehicle)
    sequence = args.path if args.path is not None else _default_sequence()
    # the services read the resolved configuration (preset + file + options), kept beside the log
    args.out.mkdir(parents=True, exist_ok=True)
    resolved = args.out / "config.toml"
    resolved.write_text(to_toml(config))
    bus = BusSettings(zenoh_config=args.zenoh_config) if args.zenoh_config is not None else None
    result = launch(sequence, args.out, config, config_path=resolved, timeout=args.timeout, bus=bus)
    for name, counts in sorted(result.status.items()):
        print(f"{name}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if restarted := {name: n for name, n in result.restarts.items() if n}:
        print("restarted: " + ", ".join(f"{name} {n}x" for name, n in sorted(restarted.items())))
    for name in result.settled:
        print(f"{name} exited {result.exit_codes.get(name)} after its part of the run was done; not restarted")
    if not result.ok:
        print(f"fdrio up: {result.failure}", file=sys.stderr)
        return 1
    print("log: " + ", ".join(str(path) for path in result.mcaps))
    _print_metrics(result.mcaps, sequence)
    return 0
