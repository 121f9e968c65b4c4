"""Simulated results are labelled: every table ``fdrio run``, ``evaluate``,
``ablation`` and ``demo`` prints says "(simulated)" next to a simulated
sequence's name, and the JSON files they write say ``"simulated": true``;
a real sequence is never so labelled."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fdrio.cli import main
from fdrio.datasets.base import SIMULATED_MARKER, PoseSeries
from fdrio.evaluation import formats
from fdrio.sim.config import RouteConfig, SimConfig
from fdrio.sim.sequence import simulate_sequence

#: a drive just long enough for one 100 m KITTI segment, so the drift tables
#: print (simulating it is most of the slow tests' time)
DRIVE = SimConfig(seed=2, seconds=16.0, workers=2, route_config=RouteConfig(initial_rest=0.5))


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate_sequence(DRIVE, tmp_path_factory.mktemp("drive"), "boreas", progress=False)


@pytest.fixture(scope="module")
def small_images(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small image keeps the runs quick (the labels do not depend on it)."""
    path = tmp_path_factory.mktemp("cfg") / "small.toml"
    path.write_text("[radar]\nimage_size = 256\nresolution = 0.5\n")
    return path


@pytest.mark.slow
def test_run_labels_a_simulated_sequence(drive: Path, small_images: Path, tmp_path: Path, capsys) -> None:
    assert main(["run", str(drive), "--config", str(small_images), "--out", str(tmp_path), "--no-plots", "--workers", "1"]) == 0
    summary = capsys.readouterr().out.splitlines()[0]
    assert summary.startswith(f"{drive.name} (simulated) (boreas): ")
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["simulated"] is True and "translation_error_percent" in doc


def test_run_on_real_data_is_not_labelled(oxford_tiny: Path, small_images: Path, tmp_path: Path, capsys) -> None:
    assert main(["run", str(oxford_tiny), "--config", str(small_images), "--out", str(tmp_path), "--no-plots", "--workers", "1"]) == 0
    assert "simulated" not in capsys.readouterr().out
    assert json.loads((tmp_path / "metrics.json").read_text())["simulated"] is False


@pytest.mark.slow
def test_demo_labels_its_table(drive: Path, small_images: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr("fdrio.cli.demo.demo_sequence_path", lambda: drive)
    assert main(["demo", "--config", str(small_images), "--out", str(tmp_path), "--workers", "1"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith(drive.name)]
    assert rows and all(line.startswith(f"{drive.name} (simulated) ") for line in rows)
    assert json.loads((tmp_path / "metrics.json").read_text())["simulated"] is True


@pytest.mark.slow
def test_ablation_labels_its_table(drive: Path, small_images: Path, tmp_path: Path, capsys) -> None:
    """(7 runs of the 64-scan drive.)"""
    args = ["ablation", str(drive), "--config", str(small_images), "--out", str(tmp_path), "--workers", "1", "--gyro-bias", "0.004"]
    assert main(args) == 0
    header = capsys.readouterr().out.splitlines()[0]
    assert header == f"| Test | {drive.name} (simulated) (t% / deg/100m) |"
    assert json.loads((tmp_path / "ablation.json").read_text())["simulated"] is True


def _straight(length_m: float, scale: float = 1.0) -> PoseSeries:
    s = np.arange(int(length_m) + 1, dtype=np.float64)
    t = 1628170000.0 + s / 10.0
    return PoseSeries(t, s * scale, np.zeros_like(s), np.zeros_like(s))


def test_evaluate_labels_simulated_rows_and_their_mean(tmp_path: Path, capsys) -> None:
    """A ground truth inside a simulated sequence's folder (its marker in the
    root) is labelled; one outside is not; the mean over them counts as
    simulated because part of it is."""
    simulated_root = tmp_path / "sim-boreas-seed0"
    simulated_root.mkdir()
    (simulated_root / SIMULATED_MARKER).write_text("{}\n")
    sim_gt = formats.write_tum(simulated_root / "applanix" / "gt.txt", _straight(300.0))
    real_gt = formats.write_tum(tmp_path / "real" / "gt.txt", _straight(300.0))
    est = formats.write_tum(tmp_path / "est.txt", _straight(300.0, 1.01))
    out = tmp_path / "m.json"
    assert main(["evaluate", "--gt", str(sim_gt), "--est", str(est), "--gt", str(real_gt), "--est", str(est), "--json", str(out)]) == 0
    rows = capsys.readouterr().out.splitlines()[2:]
    assert [row.split("  ")[0].strip() for row in rows] == ["gt (simulated)", "gt", "mean (simulated)"]
    doc = json.loads(out.read_text())
    assert [s["simulated"] for s in doc["sequences"]] == [True, False] and doc["simulated"] is True
