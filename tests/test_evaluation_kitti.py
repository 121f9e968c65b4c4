"""KITTI drift on hand-made trajectories whose drift is known in advance."""

from __future__ import annotations

import numpy as np
import pytest

from fdrio.datasets.base import PoseSeries
from fdrio.evaluation.kitti import (
    EvaluationError,
    anchor_to_ground_truth,
    evaluate_trajectory,
    mean_metrics,
    poses_to_matrices,
    segment_errors,
)
from fdrio.fusion.integrate import TrajectoryIntegrator


def straight(length_m: float, spacing_m: float = 0.1, speed: float = 10.0, scale: float = 1.0) -> PoseSeries:
    n = int(round(length_m / spacing_m)) + 1
    s = np.arange(n) * spacing_m
    return PoseSeries(s / speed, s * scale, np.zeros(n), np.zeros(n))


def integrated(t: np.ndarray, vx: float, wz: float, pose=(0.0, 0.0, 0.0)) -> PoseSeries:
    integ = TrajectoryIntegrator(float(t[0]), pose)
    for tk in t[1:]:
        integ.advance(float(tk), vx, 0.0, wz)
    return integ.poses()


def test_one_percent_scale_error_gives_one_percent():
    gt = straight(1000.0)
    m = evaluate_trajectory(gt, straight(1000.0, scale=1.01))
    assert round(m.translation_error_percent, 2) == 1.00
    assert m.rotation_error_deg_per_100m == pytest.approx(0.0, abs=1e-9)
    assert m.translation_by_length == pytest.approx([1.0] * 8, abs=2e-3)
    assert m.path_length_m == pytest.approx(1000.0)


def test_constant_yaw_rate_bias_gives_the_predicted_rotation_drift():
    speed, bias = 10.0, 0.001  # rad/s -> bias / speed rad per metre travelled
    gt = straight(1200.0, speed=speed)
    est = integrated(gt.t, speed, bias)
    m = evaluate_trajectory(gt, est)
    assert m.rotation_error_deg_per_100m == pytest.approx(bias / speed * 180 / np.pi * 100, rel=2e-3)
    assert m.rotation_by_length == pytest.approx([bias / speed * 18000 / np.pi] * 8, rel=2e-3)


def test_perfect_estimate_on_other_times_and_frame_gives_zero():
    t = np.linspace(0.0, 200.0, 2001)
    gt = integrated(t, 8.0, 0.02, pose=(100.0, -40.0, 1.0))
    est = integrated(np.linspace(0.0, 200.0, 8001), 8.0, 0.02)  # 4x denser, starts at the origin
    m = evaluate_trajectory(gt, est, step=4)
    assert m.translation_error_percent == pytest.approx(0.0, abs=1e-6)
    assert m.rotation_error_deg_per_100m == pytest.approx(0.0, abs=1e-6)
    assert m.n_segments > 0


def test_anchoring_the_first_pose_moves_the_plot_not_the_metrics():
    gt = integrated(np.linspace(0.0, 150.0, 1501), 10.0, 0.01, pose=(5.0, 7.0, -2.0))
    est = integrated(gt.t, 10.1, 0.012)
    anchored = anchor_to_ground_truth(gt, est)
    assert (anchored.x[0], anchored.y[0], anchored.yaw[0]) == pytest.approx((5.0, 7.0, -2.0))
    a, b = evaluate_trajectory(gt, est), evaluate_trajectory(gt, anchored)
    assert a.translation_error_percent > 0.5
    assert a.translation_error_percent == pytest.approx(b.translation_error_percent, rel=1e-9)
    assert a.rotation_error_deg_per_100m == pytest.approx(b.rotation_error_deg_per_100m, rel=1e-9)


def test_step_sets_the_number_of_start_frames():
    gt = straight(1000.0, spacing_m=1.0)
    est = straight(1000.0, spacing_m=1.0, scale=1.02)
    m10, m4 = evaluate_trajectory(gt, est, step=10), evaluate_trajectory(gt, est, step=4)
    # the last frame is the first one strictly beyond L metres (f + L + 1 <= 999)
    assert m10.n_segments == sum((998 - L) // 10 + 1 for L in range(100, 900, 100))
    assert m4.n_segments == sum((998 - L) // 4 + 1 for L in range(100, 900, 100))


def test_too_short_trajectory_says_so():
    gt = straight(50.0)
    with pytest.raises(EvaluationError, match=r"no KITTI segment.*50\.0 m.*shortest segment is 100 m"):
        evaluate_trajectory(gt, gt)


def test_estimate_outside_the_ground_truth_times_is_refused():
    gt = straight(500.0)
    late = PoseSeries(gt.t + 1e6, gt.x, gt.y, gt.yaw)
    with pytest.raises(EvaluationError, match="does not overlap"):
        evaluate_trajectory(gt, late)


def test_repeated_times_collapse_and_backward_times_are_refused():
    gt = straight(500.0)
    est = straight(500.0, scale=1.01)
    doubled = PoseSeries(np.repeat(est.t, 2), np.repeat(est.x, 2), np.repeat(est.y, 2), np.repeat(est.yaw, 2))
    assert evaluate_trajectory(gt, doubled).to_dict() == evaluate_trajectory(gt, est).to_dict()
    backwards = PoseSeries(est.t[::-1], est.x, est.y, est.yaw)
    with pytest.raises(EvaluationError, match=r"estimate's times must increase: pose 1 at"):
        evaluate_trajectory(gt, backwards)


def test_partial_estimate_only_scores_covered_segments():
    gt = straight(1000.0, spacing_m=1.0)
    est = straight(1000.0, spacing_m=1.0, scale=1.01)
    half = PoseSeries(est.t[:501], est.x[:501], est.y[:501], est.yaw[:501])
    m = evaluate_trajectory(gt, half, step=10)
    assert m.translation_by_length[5:] == (pytest.approx(float("nan"), nan_ok=True),) * 3
    assert m.n_segments == sum((499 - L) // 10 + 1 for L in range(100, 500, 100))


def test_mean_over_sequences_weighs_each_sequence_once():
    a = evaluate_trajectory(straight(1000.0), straight(1000.0, scale=1.01))
    b = evaluate_trajectory(straight(450.0), straight(450.0, scale=1.03))
    mean = mean_metrics([a, b])
    assert mean.translation_error_percent == pytest.approx((a.translation_error_percent + b.translation_error_percent) / 2)
    assert mean.n_segments == a.n_segments + b.n_segments
    assert mean.translation_by_length[7] == pytest.approx(a.translation_by_length[7])  # only a reaches 800 m
    assert mean.to_dict()["n_sequences"] == 2


def test_planar_variant_ignores_height_drift():
    gt = poses_to_matrices(straight(600.0))
    est = gt.copy()
    est[:, 2, 3] = 0.05 * gt[:, 0, 3]  # climbing 5% in the estimate only
    assert segment_errors(gt, est, planar=True).translation.max() == pytest.approx(0.0, abs=1e-12)
    assert segment_errors(gt, est, planar=False).translation.mean() == pytest.approx(0.05, rel=2e-3)


def test_real_boreas_drive_with_a_scaled_estimate(boreas_gt):
    """The real 19-minute Boreas route: chaining its own relative motions
    stretched by 1% gives at most 1% (less on curved segments, whose chord is
    shorter than the path) and no rotation drift. The segment count, 8392 at
    step 4, was cross-checked against a line-by-line loop transcription of
    kitti-odom-eval's calc_sequence_errors (same count, errors equal to 1e-12)."""
    from fdrio.datasets.boreas import BoreasReader
    from fdrio.geometry import compose, relative

    gt = BoreasReader(boreas_gt).ground_truth()
    pose = (0.0, 0.0, 0.0)
    x, y, yaw = [0.0], [0.0], [0.0]
    for k in range(1, len(gt)):
        dx, dy, dyaw = relative((gt.x[k - 1], gt.y[k - 1], gt.yaw[k - 1]), (gt.x[k], gt.y[k], gt.yaw[k]))
        pose = compose(pose, (1.01 * dx, 1.01 * dy, dyaw))
        x.append(pose[0]), y.append(pose[1]), yaw.append(pose[2])
    est = PoseSeries(gt.t, np.array(x), np.array(y), np.array(yaw))
    m = evaluate_trajectory(gt, est, step=4)
    assert m.n_segments == 8392
    assert 0.8 < m.translation_error_percent <= 1.0 + 1e-9  # 0.887 on this route
    assert m.rotation_error_deg_per_100m == pytest.approx(0.0, abs=1e-6)
