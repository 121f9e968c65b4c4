"""Figures a person looks at: trajectory, drift vs segment length, registration.

Drawn on ``matplotlib.figure.Figure`` objects saved directly (Agg for PNG), so
importing this module never touches pyplot's global backend or opens a window,
whatever process (a service, a test, a notebook) calls it. Each figure has a
``*_figure`` function that builds it and a ``plot_*`` one that saves it: the
figure's axes hold the plotted data, so tests check what is drawn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from ..datasets.base import PoseSeries
from .kitti import Metrics

#: percentile of the radar intensities mapped to full brightness in overlays
#: (a few bright returns would otherwise leave the scene black)
_OVERLAY_PERCENTILE = 99.5


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def plot_trajectory(est: PoseSeries, path: str | Path, gt: PoseSeries | None = None, title: str = "") -> Path:
    """Save :func:`trajectory_figure` as ``path``."""
    return _save(trajectory_figure(est, gt, title), path)


def trajectory_figure(est: PoseSeries, gt: PoseSeries | None = None, title: str = "") -> Figure:
    """Estimated (and ground-truth) path, x/y in metres, equal axes, start marked.

    Pass the estimate already anchored on the ground truth
    (:func:`fdrio.evaluation.kitti.anchor_to_ground_truth`) to compare them.
    """
    fig = Figure(figsize=(6, 6))
    ax = fig.add_subplot()
    if gt is not None:
        ax.plot(gt.x, gt.y, "--r", linewidth=1.0, label="ground truth")
    ax.plot(est.x, est.y, "b", linewidth=1.0, label="estimate")
    start = gt if gt is not None else est
    ax.plot(start.x[0], start.y[0], "ks", markerfacecolor="none", markersize=9, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.ticklabel_format(useOffset=False, style="plain")  # map coordinates, not 1e6 offsets
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best")
    ax.set_title(title or "trajectory")
    return fig


def plot_segment_errors(metrics: Metrics, path: str | Path) -> Path:
    """Save :func:`segment_errors_figure` as ``path``."""
    return _save(segment_errors_figure(metrics), path)


def segment_errors_figure(metrics: Metrics) -> Figure:
    """Translation (%) and rotation (deg/100m) error against segment length,
    blue squares joined by a line, as the KITTI devkit draws them."""
    fig = Figure(figsize=(10, 3.5))
    lengths = np.asarray(metrics.lengths)
    panels = (
        (metrics.translation_by_length, "Translation Error [%]", metrics.translation_error_percent, "%"),
        (metrics.rotation_by_length, "Rotation Error [deg/100m]", metrics.rotation_error_deg_per_100m, "deg/100m"),
    )
    for i, (values, label, mean, unit) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        ax.plot(lengths, values, "b-s", markerfacecolor="none")
        ax.set_xlabel("Path Length [m]")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0.0)
        ax.grid(True, linewidth=0.3)
        ax.set_title(f"mean {mean:.3f} {unit}")
    if metrics.name:
        fig.suptitle(metrics.name)
    return fig


def overlay(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """RGB composite of two same-size grayscale images: ``a`` red, ``b``
    green, so where they agree the scene turns yellow."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or a.shape != b.shape:
        raise ValueError(f"overlay needs two grayscale images of one shape, got {a.shape} and {b.shape}")
    rgb = np.zeros(a.shape + (3,))
    rgb[..., 0], rgb[..., 1] = _normalised(a), _normalised(b)
    return rgb


def _normalised(img: NDArray[np.float64]) -> NDArray[np.float64]:
    low = float(img.min())
    high = float(np.percentile(img, _OVERLAY_PERCENTILE))
    if high <= low:
        high = float(img.max())
    if high <= low:
        return np.zeros_like(img)
    return np.clip((img - low) / (high - low), 0.0, 1.0)


def plot_registration(img_a: ArrayLike, img_b: ArrayLike, img_b_aligned: ArrayLike, path: str | Path,
                      title: str = "") -> Path:
    """Save :func:`registration_figure` as ``path``."""
    return _save(registration_figure(img_a, img_b, img_b_aligned, title), path)


def registration_figure(img_a: ArrayLike, img_b: ArrayLike, img_b_aligned: ArrayLike, title: str = "") -> Figure:
    """Two cartesian scans overlaid before and after applying the estimated
    motion to the second (the paper's Fig. 5): scan A red, scan B green."""
    before, after = overlay(img_a, img_b), overlay(img_a, img_b_aligned)
    fig = Figure(figsize=(11, 5.5))
    for i, (rgb, name) in enumerate(((before, "before registration"), (after, "after registration"))):
        ax = fig.add_subplot(1, 2, i + 1)
        ax.imshow(rgb, interpolation="nearest")
        ax.set_title(f"{name} (A red, B green, overlap yellow)")
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title)
    return fig
