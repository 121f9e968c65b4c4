"""The realism check: a real Oxford scan and a simulated one, side by side.

Why a figure and not a number: "hard to tell apart at a glance" is a visual
claim (texture of facades, speckle, clutter, the near-sensor glow), checked
together with the one number that is easy to get wrong, the distribution of
8-bit levels, drawn as histograms on a log axis.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..datasets.base import DatasetError, RadarScan
from ..datasets.constants import OXFORD
from ..datasets.navtech_png import decode_rows
from ..datasets.png import read_gray_png

OXFORD_CREDIT = "Oxford Radar RobotCar Dataset (Barnes et al. 2020), CC BY-NC-SA 4.0"


def default_oxford_scan() -> Path | None:
    """The first real scan of the shared ``oxford-tiny`` data (``FDRIO_SHARED_DATA``
    or ``../shared/data`` beside the repository), if it is there."""
    shared = Path(os.environ.get("FDRIO_SHARED_DATA", Path(__file__).resolve().parents[2].parent / "shared" / "data"))
    scans = sorted((shared / "oxford-tiny" / "radar").glob("*.png"))
    return scans[0] if scans else None


def simulated_scan(sequence: Path | None, seed: int = 0) -> RadarScan:
    """The middle scan of a simulated sequence folder, or (no folder) a scan
    20 s into a fresh in-memory simulation of a Boreas drive."""
    if sequence is not None:
        from ..datasets.registry import open_sequence

        reader = open_sequence(sequence, strict=True)
        paths = reader.scan_paths()
        if not paths:
            raise DatasetError(f"{sequence}: no radar scans")
        return reader.read_scan(paths[len(paths) // 2])
    from .config import SimConfig
    from .sequence import Simulation

    sim = Simulation(SimConfig(seed=seed, seconds=25.0), "boreas")
    return sim.scan(min(80, sim.n_scans - 1))


def read_oxford_png(path: Path) -> RadarScan:
    """A raw Oxford radar PNG as a scan (only what the figure needs)."""
    rows = decode_rows(read_gray_png(path), path)
    t = rows.timestamps_us.astype(np.float64) * 1e-6
    return RadarScan(float(t[t.size // 2 - 1]), t, rows.azimuths, rows.power, OXFORD.range_resolution, OXFORD.range_offset, str(path))


def to_cartesian(scan: RadarScan, half_width_m: float, pixels: int) -> NDArray[np.uint8]:
    """Nearest-neighbour polar -> cartesian, up = forward, right = the radar's right."""
    c = (np.arange(pixels) - (pixels - 1) / 2) * (2 * half_width_m / pixels)
    right, fwd = np.meshgrid(c, -c)
    r = np.hypot(fwd, right)
    phi = np.mod(np.arctan2(right, fwd), 2 * np.pi)  # clockwise from forward
    step = 2 * np.pi / scan.n_azimuths
    row = np.round(np.mod(phi - scan.azimuths[0], 2 * np.pi) / step).astype(int) % scan.n_azimuths
    col = np.round((r - scan.range_offset) / scan.range_resolution).astype(int)
    ok = (col >= 0) & (col < scan.n_bins)
    out = np.zeros((pixels, pixels), np.uint8)
    out[ok] = scan.power[row[ok], col[ok]]
    return out


def realism_figure(real: RadarScan, sim: RadarScan, out: Path, half_width_m: float = 60.0, pixels: int = 600) -> Path:
    """Write the side-by-side figure (cartesian views + level histograms)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 11.5), gridspec_kw={"height_ratios": [3, 1.2]})
    for col, (scan, title) in enumerate(((real, "real: Oxford Radar RobotCar"), (sim, "simulated: fdrio simulate"))):
        img = to_cartesian(scan, half_width_m, pixels)
        ax = axes[0, col]
        ax.imshow(img, cmap="gray", vmin=0, vmax=110, extent=(-half_width_m, half_width_m, -half_width_m, half_width_m))
        ax.set_title(f"{title}\n{scan.n_bins} bins x {scan.range_resolution:.4f} m")
        ax.set_xlabel("right (m)")
        ax.set_ylabel("forward (m)")
        hist = np.bincount(scan.power.ravel(), minlength=256) / scan.power.size
        axes[1, col].bar(np.arange(256), hist, width=1.0, color="k")
        axes[1, col].set_yscale("log")
        axes[1, col].set_ylim(1e-6, 1)
        axes[1, col].set_xlim(0, 160)
        axes[1, col].set_xlabel("8-bit level")
        axes[1, col].set_ylabel("fraction of cells")
        axes[1, col].set_title(f"levels: mean {scan.power.mean():.1f}, zero {np.mean(scan.power == 0):.0%}")
    fig.text(0.5, 0.005, OXFORD_CREDIT, ha="center", fontsize=9)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out
