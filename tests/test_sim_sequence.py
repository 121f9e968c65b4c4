"""Whole sequences: determinism, the sweep's timing, and the written folder read back by the readers."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from fdrio.cli import main
from fdrio.datasets.base import SIMULATED_MARKER, is_simulated
from fdrio.datasets.registry import open_sequence
from fdrio.sim.config import SimConfig
from fdrio.sim.sequence import Simulation, simulate_sequence

SHORT = SimConfig(seconds=3.6, workers=1)  # 3 s at rest, then driving off


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_scans_depend_on_the_seed_only() -> None:
    a, b = Simulation(SHORT, "boreas"), Simulation(SHORT, "boreas")
    other = Simulation(dataclasses.replace(SHORT, seed=1), "boreas")
    assert np.array_equal(a.scan(3).power, b.scan(3).power)
    assert not np.array_equal(a.scan(3).power, other.scan(3).power)
    assert not np.array_equal(a.scan(3).power, a.scan(4).power)


def test_azimuth_stamps_span_the_sweep() -> None:
    sim = Simulation(SHORT, "boreas")
    g = sim.spec.geometry
    scan = sim.scan(1)
    dt = np.diff(scan.azimuth_times)
    assert np.all(dt > 0)
    assert scan.azimuth_times[-1] - scan.azimuth_times[0] == pytest.approx(g.sweep_period * (1 - 1 / g.n_azimuths), abs=2e-6)
    assert scan.timestamp == scan.azimuth_times[g.n_azimuths // 2 - 1]
    assert scan.azimuth_times[0] == pytest.approx(sim.scan(0).azimuth_times[0] + g.sweep_period, abs=1e-6)
    np.testing.assert_array_equal(scan.azimuth_times, np.round(scan.azimuth_times * 1e6) / 1e6)  # whole µs
    assert np.all(np.diff(scan.azimuths) > 0) and scan.azimuths[-1] < 2 * np.pi


def test_same_seed_same_bytes_whatever_the_process_count(tmp_path: Path) -> None:
    one = simulate_sequence(SHORT, tmp_path / "a", "boreas", progress=False)
    two = simulate_sequence(dataclasses.replace(SHORT, workers=2), tmp_path / "b", "boreas", progress=False)
    other = simulate_sequence(dataclasses.replace(SHORT, seed=9), tmp_path / "c", "boreas", progress=False)
    files_one = _files(one)
    assert any(name.startswith("radar/") for name in files_one)
    assert files_one == _files(two)
    assert files_one != _files(other)


@pytest.mark.parametrize("fmt", ["boreas", "mulran"])
def test_written_sequence_reads_back_with_its_route(tmp_path: Path, fmt: str) -> None:
    root = simulate_sequence(SHORT, tmp_path, fmt, progress=False)
    sim = Simulation(SHORT, fmt)
    reader = open_sequence(root, strict=True)
    assert reader.format_name == fmt
    scans = list(reader.scans())
    assert len(scans) == sim.n_scans
    for k in (0, len(scans) - 1):
        np.testing.assert_array_equal(scans[k].power, sim.scan(k).power)
        assert scans[k].timestamp == pytest.approx(sim.scan(k).timestamp, abs=1e-5)
    gt = reader.ground_truth()
    x, y, yaw = sim.route.pose(gt.t)
    np.testing.assert_allclose(gt.x, x, atol=1e-3)
    np.testing.assert_allclose(gt.y, y, atol=1e-3)
    np.testing.assert_allclose(np.angle(np.exp(1j * (gt.yaw - yaw))), 0.0, atol=1e-4)
    imu = reader.imu()
    truth = sim.imu()
    assert len(imu) == len(truth)
    np.testing.assert_allclose(imu.wz, truth.wz, atol=1e-5)
    np.testing.assert_allclose(imu.ax, truth.ax, atol=1e-4)


def test_cli_writes_a_named_boreas_sequence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--format", "boreas", "--out", str(tmp_path), "--seconds", "1", "--seed", "4", "--workers", "1"]) == 0
    root = Path(capsys.readouterr().out.strip().splitlines()[-1])
    assert root.parent == tmp_path and root.name == "sim-boreas-seed4"  # never a real sequence's name
    assert len(list((root / "radar").glob("*.png"))) == 4  # 1 s of 0.25 s sweeps
    # --out naming the sequence itself writes there, not into a sub-folder
    again = simulate_sequence(dataclasses.replace(SHORT, seconds=0.5, seed=4), root, "boreas", progress=False)
    assert again == root


def test_cli_initial_rest_makes_a_drive_that_starts_moving(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "--format", "boreas", "--seconds", "1", "--seed", "4", "--workers", "1"]
    assert main([*args, "--out", str(tmp_path / "moving"), "--initial-rest", "0"]) == 0
    moving = open_sequence(capsys.readouterr().out.strip().splitlines()[-1]).ground_truth()
    assert main([*args, "--out", str(tmp_path / "parked")]) == 0
    parked = open_sequence(capsys.readouterr().out.strip().splitlines()[-1]).ground_truth()
    assert np.hypot(np.diff(moving.x), np.diff(moving.y)).sum() > 0.5  # under way from the first pose
    assert np.hypot(np.diff(parked.x), np.diff(parked.y)).sum() < 1e-6  # the 3 s standstill
    assert main([*args, "--out", str(tmp_path / "bad"), "--initial-rest", "-1"]) != 0
    assert "--initial-rest must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ["boreas", "mulran"])
def test_a_simulated_sequence_is_marked_in_its_name_and_its_folder(tmp_path: Path, fmt: str) -> None:
    """The marker file records the seed and the configuration (not the worker
    count, so the bytes stay the same), and the reader reports it."""
    config = dataclasses.replace(SHORT, seconds=0.5, seed=5)
    root = simulate_sequence(config, tmp_path, fmt, progress=False)
    assert root.name == f"sim-{fmt}-seed5"
    record = json.loads((root / SIMULATED_MARKER).read_text())
    assert record["seed"] == 5 and record["format"] == fmt and record["sequence"] == root.name
    assert record["config"]["seconds"] == 0.5 and "workers" not in record["config"]
    assert record["config"]["imu"]["gyro_bias"] == config.imu.gyro_bias
    reader = open_sequence(root, strict=True)
    assert reader.simulated and is_simulated(root) and is_simulated(reader.scan_paths()[0])
    assert len(list(reader.scans())) == Simulation(config, fmt).n_scans


def test_a_real_sequence_with_an_extra_file_reads_as_before_and_is_not_simulated(tmp_path: Path, oxford_tiny: Path) -> None:
    """The marker is one more file in the root: no reader's layout rules mind
    it (Boreas and MulRan read it back above), and its absence means real."""
    real = open_sequence(oxford_tiny, strict=True)
    assert not real.simulated and not is_simulated(oxford_tiny)
    copy = tmp_path / oxford_tiny.name
    shutil.copytree(oxford_tiny, copy)
    (copy / SIMULATED_MARKER).write_text("{}\n")
    marked = open_sequence(copy, strict=True)
    assert marked.format_name == "oxford" and marked.simulated
    assert [s.timestamp for s in marked.scans()] == [s.timestamp for s in real.scans()]


def test_cli_rejects_a_non_positive_duration(tmp_path: Path) -> None:
    assert main(["simulate", "--format", "mulran", "--out", str(tmp_path), "--seconds", "0"]) == 1


def test_compare_scans_writes_the_figure(tmp_path: Path, oxford_tiny: Path) -> None:
    out = tmp_path / "realism.png"
    png = sorted((oxford_tiny / "radar").glob("*.png"))[0]
    assert main(["compare-scans", "--oxford", str(png), "--out", str(out)]) == 0
    assert out.read_bytes().startswith(b"\x89PNG") and out.stat().st_size > 50_000


def test_a_drive_along_a_real_trajectory_names_it_and_keeps_its_firmware(boreas_gt: Path) -> None:
    config = dataclasses.replace(SHORT, route=str(boreas_gt / "applanix" / "radar_poses.csv"), seconds=1.0)
    sim = Simulation(config, "boreas")
    assert sim.name == "sim-boreas-2021-08-05-13-34-seed0"
    assert sim.spec.geometry.n_bins == 3360  # before the 2021-09-21 firmware switch
    assert sim.n_scans == 4
    assert sim.scan(0).power.shape == (400, 3360)


def test_boreas_drives_after_the_firmware_switch_get_the_finer_range_bins() -> None:
    from fdrio.datasets.constants import BOREAS_NEW, BOREAS_OLD, BOREAS_RESOLUTION_SWITCH_UNIX

    late = Simulation(dataclasses.replace(SHORT, seconds=0.5, start_time=BOREAS_RESOLUTION_SWITCH_UNIX + 3600.0), "boreas")
    assert late.spec.geometry == BOREAS_NEW
    scan = late.scan(0)
    assert scan.power.shape == (BOREAS_NEW.n_azimuths, BOREAS_NEW.n_bins)
    assert scan.range_resolution == BOREAS_NEW.range_resolution
    assert Simulation(dataclasses.replace(SHORT, seconds=0.5), "boreas").spec.geometry == BOREAS_OLD
