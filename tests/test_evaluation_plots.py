"""Plots: files are written, and the registration overlay shows alignment."""

from __future__ import annotations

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


def test_every_plot_writes_a_png(tmp_path):
    t = np.linspace(0.0, 120.0, 1201)
    gt = PoseSeries(t, 10.0 * np.cos(t / 20) * 20, 10.0 * np.sin(t / 20) * 20, t / 20 + np.pi / 2)
    est = PoseSeries(t, gt.x * 1.01, gt.y * 1.01, gt.yaw)
    metrics = evaluate_trajectory(gt, est, name="circle")
    a = blobs()
    written = [
        plots.plot_trajectory(est, tmp_path / "trajectory.png", gt=gt, title="circle"),
        plots.plot_segment_errors(metrics, tmp_path / "errors.png"),
        plots.plot_registration(a, np.roll(a, (9, -6), axis=(0, 1)), a, tmp_path / "sub" / "registration.png"),
    ]
    for path in written:
        assert path.read_bytes()[:8] == PNG_MAGIC
        assert path.stat().st_size > 5000
