"""``fdrio evaluate``: KITTI drift of estimated trajectories against ground truth.

``--gt`` and ``--est`` may be repeated in pairs (one pair per sequence); the
table then ends with the mean over the sequences, as the paper reports it.
A ground truth is a trajectory file or a dataset sequence folder; an estimate
is a KITTI/TUM/Boreas file, a ``fdrio run`` output directory or an MCAP run
log. A KITTI estimate (no times) takes the ground truth's times when it has
one pose per ground-truth pose.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..datasets.base import DatasetError, PoseSeries, is_simulated, labelled
from ..evaluation.formats import RUN_DIR_TRAJECTORY, read_trajectory
from ..evaluation.kitti import KITTI_STEP, EvaluationError, Metrics, anchor_to_ground_truth, evaluate_trajectory, mean_metrics


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="KITTI drift (t%%, deg/100m) of estimated trajectories against ground truth",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--gt", action="append", required=True, type=Path, metavar="PATH",
                        help="ground truth: trajectory file or sequence folder (repeat per sequence)")
    parser.add_argument("--est", action="append", required=True, type=Path, metavar="PATH",
                        help="estimate: KITTI/TUM/Boreas file, run directory or .mcap log (repeat per sequence)")
    parser.add_argument("--step", type=int, default=KITTI_STEP,
                        help="start-frame step of the segments (10 as kitti-odom-eval, 4 as the Boreas radar benchmark)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the metrics as JSON")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="also write trajectory and error plots")
    parser.set_defaults(func=run)


def load_ground_truth(path: Path) -> PoseSeries:
    """A ground-truth trajectory file, or a dataset sequence folder's ground truth."""
    if path.is_dir() and not (path / RUN_DIR_TRAJECTORY).exists():
        from ..datasets.registry import open_sequence  # lazily: only folders need the readers

        gt = open_sequence(path).ground_truth()
        if gt is None:
            raise DatasetError(f"{path}: the sequence has no ground truth")
        return gt
    return read_trajectory(path)


def sequence_name(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def format_table(rows: list[Metrics], simulated: list[bool] | None = None) -> str:
    """The drift table; ``simulated`` (one flag per row) marks the rows of
    simulated sequences "(simulated)" next to their name."""
    flags = simulated if simulated is not None else [False] * len(rows)
    header = f"{'sequence':<40} {'segments':>8} {'path [m]':>10} {'t [%]':>8} {'r [deg/100m]':>13}"
    lines = [header, "-" * len(header)]
    for m, flag in zip(rows, flags, strict=True):
        lines.append(
            f"{labelled(m.name, flag):<40} {m.n_segments:>8d} {m.path_length_m:>10.1f} "
            f"{m.translation_error_percent:>8.3f} {m.rotation_error_deg_per_100m:>13.4f}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if len(args.gt) != len(args.est):
        print(f"fdrio evaluate: error: {len(args.gt)} --gt but {len(args.est)} --est: give them in pairs", file=sys.stderr)
        return 2
    if args.step < 1:
        print(f"fdrio evaluate: error: --step must be >= 1, got {args.step}", file=sys.stderr)
        return 2
    per_sequence: list[Metrics] = []
    simulated: list[bool] = []
    try:
        for gt_path, est_path in zip(args.gt, args.est):
            gt = load_ground_truth(gt_path)
            est = read_trajectory(est_path, reference_times=gt.t)
            name = sequence_name(gt_path)
            metrics = evaluate_trajectory(gt, est, step=args.step, name=name)
            per_sequence.append(metrics)
            simulated.append(is_simulated(gt_path))
            if args.plots:
                _plot(args.plots, name, gt, est, metrics)
    except EvaluationError as err:
        print(f"fdrio evaluate: error: {err}", file=sys.stderr)
        return 1
    rows = per_sequence + ([mean_metrics(per_sequence)] if len(per_sequence) > 1 else [])
    # a mean over simulated sequences is a simulated figure too
    print(format_table(rows, simulated + ([any(simulated)] if len(per_sequence) > 1 else [])))
    if args.json:
        summary = rows[-1]
        document = {
            "translation_error_percent": summary.translation_error_percent,
            "rotation_error_deg_per_100m": summary.rotation_error_deg_per_100m,
            "step": args.step,
            "simulated": any(simulated),
            "sequences": [{**m.to_dict(), "simulated": flag} for m, flag in zip(per_sequence, simulated)],
            "mean": summary.to_dict(),
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(document, indent=2) + "\n")
    return 0


def _plot(folder: Path, name: str, gt: PoseSeries, est: PoseSeries, metrics: Metrics) -> None:
    from ..evaluation import plots  # lazily: matplotlib only when plots are asked for

    plots.plot_trajectory(anchor_to_ground_truth(gt, est), folder / f"{name}_trajectory.png", gt=gt, title=name)
    plots.plot_segment_errors(metrics, folder / f"{name}_errors.png")
