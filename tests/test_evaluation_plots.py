"""Plots: what each figure draws, the files it writes, and the registration overlay."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fdrio.datasets.base import PoseSeries
from fdrio.evaluation import plots
from fdrio.evaluation.kitti import evaluate_trajectory

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def blobs(size: int = 128, seed: int = 3) -> np.ndarray:
    """A sparse radar-like scene: a few bright returns on dark speckle."""
    rng = np.random.default_rng(seed)
    img = rng.uniform(0.0, 0.05, (size, size))
    for r, c in rng.integers(8, size - 8, (40, 2)):
        img[r - 2 : r + 3, c - 2 : c + 3] = rng.uniform(0.5, 1.0)
    return img


def overlap(rgb: np.ndarray) -> float:
    return float(np.minimum(rgb[..., 0], rgb[..., 1]).sum())


def test_overlay_is_yellow_where_the_scans_agree():
    a = blobs()
    moved = np.roll(a, (9, -6), axis=(0, 1))
    assert overlap(plots.overlay(a, a)) > 3 * overlap(plots.overlay(a, moved))
    rgb = plots.overlay(a, moved)
    assert rgb.shape == a.shape + (3,) and rgb.min() >= 0.0 and rgb.max() <= 1.0
    assert not rgb[..., 2].any()


def test_overlay_refuses_mismatched_images():
    with pytest.raises(ValueError, match="one shape"):
        plots.overlay(np.zeros((4, 4)), np.zeros((4, 5)))


@pytest.fixture()
def circle():
    """A circular drive and an estimate 1 % too large, with its metrics."""
    t = np.linspace(0.0, 120.0, 1201)
    gt = PoseSeries(t, 200.0 * np.cos(t / 20), 200.0 * np.sin(t / 20), t / 20 + np.pi / 2)
    est = PoseSeries(t, gt.x * 1.01, gt.y * 1.01, gt.yaw)
    return gt, est, evaluate_trajectory(gt, est, name="circle")


def _lines(ax) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {line.get_label(): (np.asarray(line.get_xdata()), np.asarray(line.get_ydata())) for line in ax.get_lines()}


def test_trajectory_figure_draws_the_estimate_the_ground_truth_and_the_start(circle):
    gt, est, _ = circle
    (ax,) = plots.trajectory_figure(est, gt, title="circle").axes
    lines = _lines(ax)
    assert set(lines) == {"ground truth", "estimate", "start"}
    np.testing.assert_array_equal(lines["ground truth"][0], gt.x)
    np.testing.assert_array_equal(lines["ground truth"][1], gt.y)
    np.testing.assert_array_equal(lines["estimate"][0], est.x)
    np.testing.assert_array_equal(lines["estimate"][1], est.y)
    assert (lines["start"][0][0], lines["start"][1][0]) == (gt.x[0], gt.y[0])
    assert ax.get_title() == "circle" and ax.get_xlabel() == "x [m]"
    # without ground truth: the estimate alone, its own start marked
    (alone,) = plots.trajectory_figure(est).axes
    assert set(_lines(alone)) == {"estimate", "start"} and _lines(alone)["start"][0][0] == est.x[0]


def test_segment_errors_figure_draws_the_per_length_errors(circle):
    _, _, metrics = circle
    fig = plots.segment_errors_figure(metrics)
    translation, rotation = fig.axes
    (t_line,) = translation.get_lines()
    (r_line,) = rotation.get_lines()
    np.testing.assert_array_equal(t_line.get_xdata(), metrics.lengths)
    np.testing.assert_array_equal(t_line.get_ydata(), metrics.translation_by_length)
    np.testing.assert_array_equal(r_line.get_ydata(), metrics.rotation_by_length)
    # the 1 % scale error: 1 % over the shortest (nearly straight) segments of the 200 m circle
    assert t_line.get_ydata()[0] == pytest.approx(1.0, abs=0.01)
    assert translation.get_title() == f"mean {metrics.translation_error_percent:.3f} %"
    assert fig.get_suptitle() == "circle"


def test_registration_figure_shows_both_overlays():
    a = blobs()
    moved = np.roll(a, (9, -6), axis=(0, 1))
    before, after = plots.registration_figure(a, moved, a, title="pair").axes
    np.testing.assert_array_equal(before.get_images()[0].get_array(), plots.overlay(a, moved))
    np.testing.assert_array_equal(after.get_images()[0].get_array(), plots.overlay(a, a))
    assert before.get_title().startswith("before") and after.get_title().startswith("after")


def test_every_plot_writes_a_png_that_shows_its_figure(tmp_path, circle):
    """The files decode as images of the figure's size (within the tight
    bounding box) that are not blank: the estimate's blue and the ground
    truth's red are in the trajectory, red and green in the overlays."""
    gt, est, metrics = circle
    a = blobs()
    written = {
        "trajectory": plots.plot_trajectory(est, tmp_path / "trajectory.png", gt=gt, title="circle"),
        "errors": plots.plot_segment_errors(metrics, tmp_path / "errors.png"),
        "registration": plots.plot_registration(a, np.roll(a, (9, -6), axis=(0, 1)), a, tmp_path / "sub" / "registration.png"),
    }
    inches = {"trajectory": (6, 6), "errors": (3.5, 10), "registration": (5.5, 11)}
    for name, path in written.items():
        assert path.read_bytes()[:8] == PNG_MAGIC
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        assert bgr is not None, path
        height, width = bgr.shape[:2]
        full_h, full_w = (120 * v for v in inches[name])
        assert 0.5 * full_h < height < 1.2 * full_h and 0.5 * full_w < width < 1.2 * full_w, (name, bgr.shape)
        b, g, r = (bgr[..., i].astype(int) for i in range(3))
        blue = (b > 150) & (r < 100) & (g < 100)
        red = (r > 150) & (b < 100) & (g < 100)
        green = (g > 150) & (r < 100) & (b < 100)
        if name == "trajectory":
            assert blue.sum() > 500 and red.sum() > 200, name
        elif name == "errors":
            assert blue.sum() > 200, name
        else:
            assert red.sum() > 50 and green.sum() > 50, name
