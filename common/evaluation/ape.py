"""Absolute pose error (APE, translation part) computed exactly as evo computes it.

Why a second metric beside the KITTI drift: APE is what most tools and papers
outside the KITTI tradition report, and evo (``evo_ape``) is the field's
standard implementation. ``fdrio run`` writes ``gt_tum.txt`` beside
``poses_tum.txt`` so that ``evo_ape tum gt_tum.txt poses_tum.txt`` works on any
result folder; this module gives the same figure without evo, and the test
suite checks that both agree on the same files.

What evo does, and so what this does:

* **Association** (``evo_ape tum``): the trajectory with fewer poses (here the
  ground truth) is walked in order and each of its poses is paired with the
  other trajectory's pose nearest in time, if that is within ``max_diff``
  (evo's ``--t_max_diff``, 0.01 s); unpaired poses are dropped
  (``--sync_method nearest_time``, the default). With ``interpolate=True``
  (``--sync_method interpolation``) the denser trajectory is instead
  interpolated at the paired times of the sparser one (linear position,
  SLERP), as the KITTI evaluation here matches an estimate to its ground truth.
* **Alignment** (``-a``): none by default. With ``align=True``, the rigid
  motion that best maps the estimate's positions onto the ground truth's
  (Umeyama 1991, no scale) is applied first. Positions are taken in 3-D with
  z = 0, as evo reads our TUM files, so a degenerate case (a straight drive)
  is refused as evo refuses it.
* **Error**: the distance between paired positions, summarised by evo's
  statistics (rmse, mean, median, std, min, max, sse).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from ..datasets.base import PoseSeries
from ..geometry import interpolate_poses
from .kitti import EvaluationError

FloatArray = NDArray[np.float64]

#: evo's default ``--t_max_diff``: the largest time difference of an associated pair, s
EVO_MAX_DIFF = 0.01


@dataclass(frozen=True)
class ApeStatistics:
    """evo's statistics of the per-pose errors (metres), and the number of pairs."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float
    pairs: int

    @classmethod
    def of(cls, errors: FloatArray) -> "ApeStatistics":
        squared = errors**2
        return cls(
            rmse=math.sqrt(float(np.mean(squared))),
            mean=float(np.mean(errors)),
            median=float(np.median(errors)),
            std=float(np.std(errors)),
            min=float(np.min(errors)),
            max=float(np.max(errors)),
            sse=float(np.sum(squared)),
            pairs=int(errors.shape[0]),
        )

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def nearest_time_pairs(short: FloatArray, long: FloatArray, max_diff: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Indices of the pairs evo's ``matching_time_indices`` forms: every time
    of ``short`` with the nearest time of ``long`` (``long`` sorted), kept when
    they are at most ``max_diff`` apart; on a tie the earlier time wins."""
    after = np.clip(np.searchsorted(long, short, side="right"), 0, len(long) - 1)
    diff_after = long[after] - short
    diff_before = np.where(after > 0, short - long[after - 1], np.inf)
    take_after = (diff_after <= max_diff) & (diff_after < diff_before)
    take_before = ~take_after & (diff_before <= max_diff) & (diff_before <= diff_after)
    inside = (short >= long[0] - max_diff) & (short <= long[-1] + max_diff)
    keep = inside & (take_after | take_before)
    partner = np.where(take_after, after, after - 1)
    return np.flatnonzero(keep), partner[keep].astype(np.int64)


def associate(
    ref: PoseSeries, est: PoseSeries, *, max_diff: float = EVO_MAX_DIFF, interpolate: bool = False
) -> tuple[PoseSeries, PoseSeries]:
    """The two trajectories reduced to their time-associated pairs, in the
    sparser one's order (see the module docstring)."""
    for what, poses in (("reference", ref), ("estimate", est)):
        if len(poses) < 2 or np.any(np.diff(poses.t) < 0):
            raise EvaluationError(f"the {what} needs at least 2 poses in time order for APE, got {len(poses)}")
    est_longer = len(est) > len(ref)
    short, long = (ref, est) if est_longer else (est, ref)
    i_short, i_long = nearest_time_pairs(short.t, long.t, max_diff)
    if i_short.size == 0:
        raise EvaluationError(
            f"no pose of the estimate [{est.t[0]:.3f}, {est.t[-1]:.3f}] s is within {max_diff} s of one of the "
            f"reference [{ref.t[0]:.3f}, {ref.t[-1]:.3f}] s: are both in the same time base?"
        )
    short_pairs = _take(short, i_short)
    if interpolate:
        x, y, yaw = interpolate_poses(long.t, long.x, long.y, long.yaw, short_pairs.t)
        long_pairs = PoseSeries(short_pairs.t.copy(), x, y, yaw)
    else:
        long_pairs = _take(long, i_long)
    return (short_pairs, long_pairs) if est_longer else (long_pairs, short_pairs)


def umeyama_rigid(source: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rotation ``R`` and translation ``t`` minimising ``sum |R s + t - g|^2``
    over paired (N, d) points (Umeyama 1991 without scale, as evo's
    ``umeyama_alignment``); refuses a rank-deficient covariance as evo does."""
    mean_s, mean_t = source.mean(axis=0), target.mean(axis=0)
    covariance = (target - mean_t).T @ (source - mean_s) / source.shape[0]
    u, singular, vt = np.linalg.svd(covariance)
    dim = source.shape[1]
    if np.count_nonzero(singular > np.finfo(singular.dtype).eps) < dim - 1:
        raise EvaluationError(
            "APE alignment is not possible: the positions do not span a plane (a straight drive); "
            "evaluate without alignment"
        )
    s = np.eye(dim)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        s[-1, -1] = -1.0  # a proper rotation, not a reflection (Kabsch)
    rotation = u @ s @ vt
    return rotation, mean_t - rotation @ mean_s


def position_errors(ref: PoseSeries, est: PoseSeries, *, align: bool = False) -> FloatArray:
    """Distance between the positions of already associated poses, after the
    best rigid alignment of the estimate when ``align``."""
    if len(ref) != len(est):
        raise EvaluationError(f"APE needs paired poses: {len(ref)} reference poses, {len(est)} estimated")
    g = _positions_3d(ref)
    p = _positions_3d(est)
    if align:
        rotation, translation = umeyama_rigid(p, g)
        p = p @ rotation.T + translation
    return np.linalg.norm(p - g, axis=1)


def absolute_pose_error(
    ref: PoseSeries,
    est: PoseSeries,
    *,
    align: bool = False,
    max_diff: float = EVO_MAX_DIFF,
    interpolate: bool = False,
) -> ApeStatistics:
    """``evo_ape tum REF EST`` (translation part, metres): associate, align
    when asked (``-a``), and summarise the position errors."""
    ref_pairs, est_pairs = associate(ref, est, max_diff=max_diff, interpolate=interpolate)
    return ApeStatistics.of(position_errors(ref_pairs, est_pairs, align=align))


def _positions_3d(poses: PoseSeries) -> FloatArray:
    return np.column_stack([poses.x, poses.y, np.zeros(len(poses))])


def _take(poses: PoseSeries, index: NDArray[np.int64]) -> PoseSeries:
    stamps = poses.stamps[index] if len(poses.stamps) == len(poses) else poses.stamps
    return PoseSeries(poses.t[index], poses.x[index], poses.y[index], poses.yaw[index], stamps)
