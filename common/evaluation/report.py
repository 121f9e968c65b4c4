"""Everything ``fdrio run`` leaves in its output folder, from one :class:`RunResult`.

Why one function: the offline runner, the demo and the ablation all write the
same files with the same names (other tools rely on them: ``fdrio evaluate``
reads ``poses_tum.txt``, the Boreas benchmark wants ``<sequence>.txt``).

Files: ``poses_tum.txt`` (a pose at every fused event, IMU rate: the same
poses the MCAP log's pose channel carries), ``poses_kitti.txt`` with
``times.txt`` (one pose per radar scan), ``<sequence>.txt`` (Boreas input
only: the Boreas odometry-benchmark file, one row per ``radar_poses.csv``
row), ``metrics.json`` and the plots. With ground truth, also the ground truth
the run was evaluated against, in the same world and body frame: ``gt_tum.txt``
(every ground-truth pose at its own stamp; evo associates by time) and
``gt_kitti.txt`` (the ground truth interpolated at the scan times, one row per
``poses_kitti.txt`` row), so that ``evo_ape tum gt_tum.txt poses_tum.txt`` and
``evo_ape kitti gt_kitti.txt poses_kitti.txt`` work on any result folder.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ..datasets.base import PoseSeries
from ..geometry import interpolate_poses
from ..config import FdrioConfig
from ..datasets.base import SequenceReader
from ..pipeline.offline import RunResult, cart_resolution, run_offline
from ..radar.odometry import PreparedScan, Registration, unturned_shift
from ..radar.translation import turn_image
from .ape import absolute_pose_error
from .formats import write_boreas, write_kitti, write_tum
from .kitti import EvaluationError, Metrics, anchor_to_ground_truth, default_step, evaluate_trajectory, match_to_ground_truth


def aligned_later_image(earlier: PreparedScan, later: PreparedScan, registration: Registration, resolution: float) -> NDArray[np.float32]:
    """The later scan's image moved into the earlier one's by the estimated
    motion (turned back, then shifted back): for the registration figure,
    where a good estimate makes the two images coincide. Both images may be
    rendered turned (their ``heading``): the turn left between them is undone,
    and the shift is turned into the earlier image as rendered."""
    turned = turn_image(later.image, registration.dyaw - (later.heading - earlier.heading))
    rows, cols = unturned_shift((registration.dx / resolution, registration.dy / resolution), -earlier.heading)
    shift = np.float32([[1, 0, -cols], [0, 1, -rows]])
    size = turned.shape[0]
    return cv2.warpAffine(turned, shift, (size, size), flags=cv2.INTER_LINEAR, borderValue=0.0)


def run_metrics(result: RunResult, step: int) -> tuple[dict[str, Any], Metrics | None]:
    """``metrics.json``'s content (drift when there is ground truth, counts and
    timings always) and the drift metrics themselves."""
    times = result.times
    doc: dict[str, Any] = {
        "sequence": result.sequence,
        "format": result.format_name,
        "scans": result.n_scans,
        "imu_samples": result.n_imu,
        "radar_hz": result.radar_hz,
        "ms_per_scan": {
            "load_and_prepare": 1e3 * times.load_and_prepare / max(result.n_scans, 1),
            "register": 1e3 * times.register / max(result.n_scans - 1, 1),
            "wall": 1e3 * times.wall / max(result.n_scans, 1),
        },
        "ms_per_imu_sample": 1e3 * times.fusion / max(result.n_imu + result.n_scans, 1),
        "skipped_inputs": result.report.problems,
    }
    metrics = None
    if result.ground_truth is not None and len(result.ground_truth) >= 2:
        try:
            metrics = evaluate_trajectory(result.ground_truth, result.trajectory, step=step, name=result.sequence)
        except EvaluationError as err:
            doc["evaluation_error"] = str(err)
        try:  # what `evo_ape tum gt_tum.txt poses_tum.txt` prints
            doc["ape_translation_m"] = absolute_pose_error(result.ground_truth, result.trajectory).to_dict()
        except EvaluationError as err:
            doc["ape_error"] = str(err)
    if metrics is not None:
        doc = {
            "translation_error_percent": metrics.translation_error_percent,
            "rotation_error_deg_per_100m": metrics.rotation_error_deg_per_100m,
            **doc,
            "kitti": metrics.to_dict(),
        }
    return doc, metrics


def write_run_outputs(
    result: RunResult,
    out_dir: Path,
    *,
    step: int,
    resolution: float,
    config: dict[str, Any],
    plots: bool = True,
    simulated: bool = False,
) -> tuple[dict[str, Any], Metrics | None]:
    """Write the run's trajectory files, metrics and plots; returns the
    metrics document and the drift metrics (None without ground truth).
    ``simulated`` (the sequence came from fdrio's simulator) is recorded in
    ``metrics.json`` so that its figures are never taken for real-data ones."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_tum(out_dir / "poses_tum.txt", result.trajectory)
    write_kitti(out_dir / "poses_kitti.txt", result.scan_poses)
    np.savetxt(out_dir / "times.txt", result.scan_poses.t, fmt="%.6f")
    gt = result.ground_truth
    if result.format_name == "boreas" and gt is not None and len(gt.stamps) == len(gt):
        at_gt, _ = match_to_ground_truth(gt, result.trajectory)
        write_boreas(out_dir / f"{result.sequence}.txt", _with_stamps(at_gt, gt.stamps))
    doc, metrics = run_metrics(result, step)
    if gt is not None and len(gt) >= 2:
        missing = write_ground_truth_files(out_dir, gt, result.scan_poses.t)
        if missing:
            doc["gt_kitti_error"] = missing
    doc["simulated"] = simulated
    doc["config"] = config
    (out_dir / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    if plots:
        _write_plots(result, out_dir, metrics, resolution)
    return doc, metrics


def write_ground_truth_files(out_dir: Path, gt: PoseSeries, scan_times: NDArray[np.float64]) -> str:
    """``gt_tum.txt`` (the whole ground truth at its own stamps: evo pairs it
    with ``poses_tum.txt`` by time, as the KITTI evaluation matches the
    estimate to the ground-truth times) and ``gt_kitti.txt`` (the ground truth
    at each scan time, for evo's row-by-row KITTI mode). A KITTI row cannot be
    invented where the ground truth does not reach a scan time, so then
    ``gt_kitti.txt`` is not written; the returned text says why ("" when
    written)."""
    write_tum(out_dir / "gt_tum.txt", gt)
    outside = (scan_times < gt.t[0]) | (scan_times > gt.t[-1])
    if outside.any():
        (out_dir / "gt_kitti.txt").unlink(missing_ok=True)  # never leave an earlier run's file beside these poses
        return (
            f"gt_kitti.txt not written: {int(outside.sum())} of {len(scan_times)} scan times lie outside the "
            f"ground truth's span [{gt.t[0]:.3f}, {gt.t[-1]:.3f}] s"
        )
    x, y, yaw = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, scan_times)
    write_kitti(out_dir / "gt_kitti.txt", PoseSeries(scan_times, x, y, yaw))
    return ""


def _with_stamps(poses: PoseSeries, stamps: NDArray[np.int64]) -> PoseSeries:
    return PoseSeries(poses.t, poses.x, poses.y, poses.yaw, stamps)


def _write_plots(result: RunResult, out_dir: Path, metrics: Metrics | None, resolution: float) -> None:
    from . import plots  # lazily: matplotlib only when plots are written

    gt = result.ground_truth
    est = anchor_to_ground_truth(gt, result.trajectory) if gt is not None and len(gt) >= 2 else result.trajectory
    plots.plot_trajectory(est, out_dir / "trajectory.png", gt=gt, title=result.sequence)
    if metrics is not None:
        plots.plot_segment_errors(metrics, out_dir / "errors.png")
    if result.prepared_pair is not None:
        earlier, later = result.prepared_pair
        registration = next((m.registration for m in result.measurements if m.t == later.timestamp), None)
        if registration is not None:
            plots.plot_registration(
                earlier.image,
                later.image,
                aligned_later_image(earlier, later, registration, resolution),
                out_dir / "registration.png",
                title=f"{result.sequence}: dx {registration.dx:.2f} m, dy {registration.dy:.2f} m, "
                f"dyaw {np.degrees(registration.dyaw):.2f} deg",
            )


def run_and_write(reader: SequenceReader, config: FdrioConfig, out: Path, *, step: int | None = None,
                  workers: int | None = None, plots: bool = True, progress: bool = True) -> tuple[dict, Metrics | None]:
    """Run the method on a sequence and write every output into ``out``;
    the metrics document and the drift metrics. The one run-and-write path
    of ``fdrio run``, the demo and ``fdrio benchmark``."""
    n_scans = len(reader.scan_paths()) // config.radar.skip
    result = run_offline(reader, config, workers=workers, progress=progress, keep_pair=min(n_scans // 2, 40))
    return write_run_outputs(
        result,
        out,
        step=step or default_step(reader.format_name),
        resolution=cart_resolution(config, reader.format_name),
        config=config.to_dict(),
        plots=plots,
        simulated=reader.simulated,
    )
