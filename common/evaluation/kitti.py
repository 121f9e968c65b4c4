"""KITTI odometry drift, computed as kitti-odom-eval and the Boreas devkit do.

For every ``step``-th ground-truth frame ``f`` and every length ``L`` in
100..800 m, the last frame ``l`` is the first one whose distance along the
ground truth exceeds ``dist[f] + L``; the error pose is
``inv(inv(Pf) Pl) (inv(Gf) Gl)`` (P estimate, G ground truth, both
world-from-body), translation error ``|t| / L`` and rotation error
``angle / L``. A sequence's figure is the mean over its segments (translation
in %, rotation in deg/100m -- the Boreas devkit prints deg/m); several
sequences are summarised by the mean of the per-sequence figures, as the
devkit's ``compute_kitti_metrics`` does.

Matching: the estimate is interpolated at the ground-truth times (linear
position, shortest-arc yaw: the planar SLERP); ground-truth frames outside the
estimate's time span have no estimate, and segments touching them are skipped,
as kitti-odom-eval skips frames missing from the result. No alignment: the
relative poses ``inv(Pf) Pl`` do not change when the whole estimate is moved,
so anchoring its first pose on the ground truth (:func:`anchor_to_ground_truth`,
for plots and files) leaves the metrics unchanged.

2-D and 3-D: :func:`segment_errors` works on 4x4 poses; ``planar=True`` (the
Boreas radar benchmark) keeps only the error's planar translation and yaw.
:class:`~fdrio.datasets.base.PoseSeries` is planar, so
:func:`evaluate_trajectory` is the 2-D variant.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..datasets.base import PoseSeries
from ..geometry import interpolate_poses, wrap_angle

FloatArray = NDArray[np.float64]

#: KITTI segment lengths, metres
LENGTHS: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
#: kitti-odom-eval's start-frame step (10 frames = 1 s at KITTI's 10 Hz)
KITTI_STEP = 10
#: the Boreas radar benchmark's step (4 frames = 1 s at 4 Hz)
BOREAS_STEP = 4


def default_step(format_name: str) -> int:
    """The Boreas radar benchmark steps 4 frames, kitti-odom-eval 10."""
    return BOREAS_STEP if format_name == "boreas" else KITTI_STEP
#: ground-truth frames this close outside the estimate's span still match it, s
_TIME_TOLERANCE = 1e-4


class EvaluationError(ValueError):
    """The trajectories cannot be evaluated (too short, no overlap, bad times)."""


@dataclass(frozen=True)
class SegmentErrors:
    """One row per evaluated segment."""

    first_frame: NDArray[np.int64]
    length: FloatArray
    #: translation error / length (fraction)
    translation: FloatArray
    #: rotation error / length (rad/m)
    rotation: FloatArray

    def __len__(self) -> int:
        return int(self.first_frame.shape[0])


@dataclass(frozen=True)
class Metrics:
    """KITTI drift of one sequence (or the mean of several)."""

    translation_error_percent: float
    rotation_error_deg_per_100m: float
    n_segments: int
    #: segment lengths the per-length figures refer to, metres
    lengths: tuple[float, ...]
    #: mean translation error per length, % (nan where no segment of that length)
    translation_by_length: tuple[float, ...]
    #: mean rotation error per length, deg/100m (nan where none)
    rotation_by_length: tuple[float, ...]
    #: ground-truth path length, metres
    path_length_m: float
    step: int
    name: str = ""
    n_sequences: int = 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: tuples as lists, nan as None."""
        out = asdict(self)
        for key in ("lengths", "translation_by_length", "rotation_by_length"):
            out[key] = [None if not np.isfinite(v) else float(v) for v in out[key]]
        return out


def poses_to_matrices(poses: PoseSeries) -> FloatArray:
    """(N, 4, 4) world-from-body matrices of planar poses."""
    n = len(poses)
    m = np.tile(np.eye(4), (n, 1, 1))
    c, s = np.cos(poses.yaw), np.sin(poses.yaw)
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    m[:, 0, 3], m[:, 1, 3] = poses.x, poses.y
    return m


def trajectory_distances(gt: FloatArray) -> FloatArray:
    """Cumulative path length along (N, 4, 4) world-from-body poses."""
    steps = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def segment_errors(
    gt: FloatArray,
    est: FloatArray,
    step: int = KITTI_STEP,
    lengths: Sequence[float] = LENGTHS,
    planar: bool = True,
    valid: NDArray[np.bool_] | None = None,
) -> SegmentErrors:
    """Per-segment drift of frame-matched (N, 4, 4) world-from-body poses;
    ``valid`` marks frames that have an estimate (default: all)."""
    if gt.shape != est.shape or gt.ndim != 3 or gt.shape[1:] != (4, 4):
        raise EvaluationError(f"expected two (N, 4, 4) pose arrays of one length, got {gt.shape} and {est.shape}")
    if step < 1:
        raise EvaluationError(f"step must be >= 1, got {step}")
    n = gt.shape[0]
    valid = np.ones(n, bool) if valid is None else np.asarray(valid, bool)
    dist = trajectory_distances(gt)
    rows: list[tuple[int, float, float, float]] = []
    for first in range(0, n, step):
        for length in lengths:
            # first frame strictly beyond dist[first] + length, as kitti-odom-eval
            last = int(np.searchsorted(dist, dist[first] + length, side="right"))
            if last >= n or not (valid[first] and valid[last]):
                continue
            delta_gt = np.linalg.inv(gt[first]) @ gt[last]
            delta_est = np.linalg.inv(est[first]) @ est[last]
            error = np.linalg.inv(delta_est) @ delta_gt
            if planar:
                t_err = float(np.hypot(error[0, 3], error[1, 3]))
                r_err = abs(float(wrap_angle(np.arctan2(error[1, 0], error[0, 0]))))
            else:
                t_err = float(np.linalg.norm(error[:3, 3]))
                cos_angle = 0.5 * (np.trace(error[:3, :3]) - 1.0)
                r_err = float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))
            rows.append((first, float(length), t_err / length, r_err / length))
    if not rows:
        return SegmentErrors(np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0))
    a = np.array(rows)
    return SegmentErrors(a[:, 0].astype(np.int64), a[:, 1], a[:, 2], a[:, 3])


def match_to_ground_truth(gt: PoseSeries, est: PoseSeries) -> tuple[PoseSeries, NDArray[np.bool_]]:
    """The estimate interpolated at the ground-truth times (with the ground
    truth's stamps), and which ground-truth frames lie in the estimate's span."""
    gt = _check_times(gt, "ground truth")
    est = _check_times(est, "estimate")
    x, y, yaw = interpolate_poses(est.t, est.x, est.y, est.yaw, gt.t)
    valid = (gt.t >= est.t[0] - _TIME_TOLERANCE) & (gt.t <= est.t[-1] + _TIME_TOLERANCE)
    if not valid.any():
        raise EvaluationError(
            f"the estimate [{est.t[0]:.3f}, {est.t[-1]:.3f}] s does not overlap the ground truth "
            f"[{gt.t[0]:.3f}, {gt.t[-1]:.3f}] s: are both in the same time base?"
        )
    return PoseSeries(gt.t.copy(), x, y, yaw, gt.stamps.copy()), valid


def anchor_to_ground_truth(gt: PoseSeries, est: PoseSeries) -> PoseSeries:
    """Move the whole estimate rigidly so that its first pose equals the ground
    truth at that time (the paper's "first pose from ground truth"); no fit."""
    est = _check_times(est, "estimate")
    gx, gy, gyaw = (float(v[0]) for v in interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, est.t[:1]))
    dyaw = gyaw - float(est.yaw[0])
    c, s = np.cos(dyaw), np.sin(dyaw)
    ex, ey = est.x - est.x[0], est.y - est.y[0]
    return PoseSeries(
        est.t.copy(), gx + c * ex - s * ey, gy + s * ex + c * ey, wrap_angle(est.yaw + dyaw), est.stamps.copy()
    )


def evaluate_trajectory(
    gt: PoseSeries,
    est: PoseSeries,
    step: int = KITTI_STEP,
    lengths: Sequence[float] = LENGTHS,
    name: str = "",
) -> Metrics:
    """2-D KITTI drift of ``est`` against ``gt`` (see the module docstring)."""
    gt = _check_times(gt, "ground truth")
    matched, valid = match_to_ground_truth(gt, est)
    g = poses_to_matrices(gt)
    errors = segment_errors(g, poses_to_matrices(matched), step, lengths, planar=True, valid=valid)
    path = float(trajectory_distances(g)[-1])
    if len(errors) == 0:
        span = float(trajectory_distances(g[valid])[-1])
        raise EvaluationError(
            f"no KITTI segment to evaluate: the ground truth path covered by the estimate is {span:.1f} m "
            f"(of {path:.1f} m in all) and the shortest segment is {min(lengths):.0f} m"
        )
    return metrics_from_segments(errors, lengths, step, path, name)


def metrics_from_segments(
    errors: SegmentErrors, lengths: Sequence[float], step: int, path_length_m: float, name: str = ""
) -> Metrics:
    """Average segment errors into a :class:`Metrics` (% and deg/100m)."""
    to_deg100 = 180.0 / np.pi * 100.0
    t_by, r_by = [], []
    for length in lengths:
        pick = errors.length == length
        t_by.append(float(errors.translation[pick].mean() * 100.0) if pick.any() else float("nan"))
        r_by.append(float(errors.rotation[pick].mean() * to_deg100) if pick.any() else float("nan"))
    return Metrics(
        translation_error_percent=float(errors.translation.mean() * 100.0),
        rotation_error_deg_per_100m=float(errors.rotation.mean() * to_deg100),
        n_segments=len(errors),
        lengths=tuple(float(v) for v in lengths),
        translation_by_length=tuple(t_by),
        rotation_by_length=tuple(r_by),
        path_length_m=path_length_m,
        step=step,
        name=name,
    )


def mean_metrics(metrics: Sequence[Metrics], name: str = "mean") -> Metrics:
    """The mean over sequences of the per-sequence figures (each sequence
    weighs the same, whatever its number of segments)."""
    if not metrics:
        raise EvaluationError("no sequence metrics to average")
    lengths = metrics[0].lengths
    if any(m.lengths != lengths for m in metrics):
        raise EvaluationError("cannot average metrics computed over different segment lengths")

    def per_length(attr: str) -> tuple[float, ...]:
        table = np.array([getattr(m, attr) for m in metrics], dtype=np.float64)
        counts = np.isfinite(table).sum(axis=0)
        sums = np.nansum(table, axis=0)
        return tuple(float(s / c) if c else float("nan") for s, c in zip(sums, counts))

    return Metrics(
        translation_error_percent=float(np.mean([m.translation_error_percent for m in metrics])),
        rotation_error_deg_per_100m=float(np.mean([m.rotation_error_deg_per_100m for m in metrics])),
        n_segments=sum(m.n_segments for m in metrics),
        lengths=lengths,
        translation_by_length=per_length("translation_by_length"),
        rotation_by_length=per_length("rotation_by_length"),
        path_length_m=float(sum(m.path_length_m for m in metrics)),
        step=metrics[0].step,
        name=name,
        n_sequences=sum(m.n_sequences for m in metrics),
    )


def _check_times(poses: PoseSeries, what: str) -> PoseSeries:
    """``poses`` with repeated times collapsed to their last pose (a log
    carries one pose per event, and an IMU sample and a scan may share a
    time); times that go backwards are an error."""
    if len(poses) < 2:
        raise EvaluationError(f"the {what} has {len(poses)} pose(s); at least 2 are needed")
    steps = np.diff(poses.t)
    bad = np.flatnonzero(steps < 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise EvaluationError(
            f"the {what}'s times must increase: pose {i} at {poses.t[i]:.6f} s follows {poses.t[i - 1]:.6f} s"
        )
    if not (steps == 0).any():
        return poses
    keep = np.append(steps > 0, True)
    stamps = poses.stamps[keep] if len(poses.stamps) == len(poses) else poses.stamps
    out = PoseSeries(poses.t[keep], poses.x[keep], poses.y[keep], poses.yaw[keep], stamps)
    if len(out) < 2:
        raise EvaluationError(f"the {what} has all its poses at one time")
    return out
