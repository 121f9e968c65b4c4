"""The offline commands on real data: fdrio register, fdrio run, and the demo's cache."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fdrio.cli import demo, main


def test_register_prints_the_motion_of_a_real_oxford_pair(oxford_tiny: Path, capsys) -> None:
    scans = sorted((oxford_tiny / "radar").glob("*.png"))
    assert main(["register", str(scans[0]), str(scans[1]), "--preset", "refined"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"dx", "dy", "dyaw", "quality"}
    # ground truth (radar_odometry.csv, first pair): 2.403 m forward, 0.66 deg to the left
    assert out["dx"] == pytest.approx(2.403, rel=0.07)
    assert out["dyaw"] == pytest.approx(0.011546, abs=0.15 * 3.1416 / 180)  # the median bound (0.1) is in test_radar_odometry
    assert abs(out["dy"]) < 0.15


def test_run_on_real_oxford_scans_without_imu(oxford_tiny: Path, tmp_path: Path, capsys) -> None:
    assert main(["run", str(oxford_tiny), "--out", str(tmp_path), "--no-plots", "--workers", "1"]) == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["scans"] == 6 and doc["imu_samples"] == 0
    # 6 scans cover 12 m: too short for a 100 m KITTI segment, and it says so
    assert "translation_error_percent" not in doc
    assert "100 m" in doc["evaluation_error"]
    assert len((tmp_path / "poses_kitti.txt").read_text().splitlines()) == 6
    assert not (tmp_path / f"{oxford_tiny.name}.txt").exists()  # the Boreas file is for Boreas input only


def test_run_on_a_missing_folder_names_it(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "no-such-sequence"
    assert main(["run", str(missing)]) == 1
    assert str(missing) in capsys.readouterr().err


def test_run_rejects_a_bad_config_file_naming_the_key(oxford_tiny: Path, tmp_path: Path, capsys) -> None:
    config = tmp_path / "bad.toml"
    config.write_text("[radar]\nangular_upsampel = 4\n")
    assert main(["run", str(oxford_tiny), "--config", str(config)]) == 1
    assert "angular_upsampel" in capsys.readouterr().err


def test_demo_sequence_is_simulated_once_and_never_half_cached(tmp_path: Path, monkeypatch) -> None:
    calls = []

    def fake_simulate(config, out_dir, format_name, progress=True):
        calls.append(format_name)
        if len(calls) == 1:
            Path(out_dir).mkdir(parents=True)
            raise KeyboardInterrupt  # interrupted half way
        seq = Path(out_dir) / "boreas-2021-08-05-13-34"
        seq.mkdir(parents=True)
        return seq

    monkeypatch.setenv("FDRIO_CACHE", str(tmp_path))
    monkeypatch.setattr("fdrio.sim.sequence.simulate_sequence", fake_simulate)
    with pytest.raises(KeyboardInterrupt):
        demo.demo_sequence_path(progress=False)
    assert not any(p.is_dir() for p in tmp_path.rglob("boreas-*"))
    first = demo.demo_sequence_path(progress=False)
    second = demo.demo_sequence_path(progress=False)
    assert first == second and first.is_dir() and len(calls) == 2


def _oxford_with_a_truncated_scan(oxford_tiny: Path, tmp_path: Path) -> tuple[Path, Path]:
    import shutil

    seq = tmp_path / "oxford-bad"
    shutil.copytree(oxford_tiny, seq)
    bad = sorted((seq / "radar").glob("*.png"))[3]
    bad.write_bytes(bad.read_bytes()[:5000])
    return seq, bad


def test_run_skips_a_truncated_scan_counts_it_and_keeps_the_rest(oxford_tiny: Path, tmp_path: Path, capsys) -> None:
    seq, bad = _oxford_with_a_truncated_scan(oxford_tiny, tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(seq), "--out", str(out), "--no-plots", "--workers", "2"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert len(doc["skipped_inputs"]) == 1 and bad.name in doc["skipped_inputs"][0]
    assert "truncated" in doc["skipped_inputs"][0]
    # the five good scans still give five scan poses, the pair across the gap registered directly
    assert len((out / "poses_kitti.txt").read_text().splitlines()) == 5
    assert doc["scans"] == 5
    assert bad.name in capsys.readouterr().err


def test_strict_run_stops_at_a_truncated_scan_naming_it(oxford_tiny: Path, tmp_path: Path, capsys) -> None:
    seq, bad = _oxford_with_a_truncated_scan(oxford_tiny, tmp_path)
    assert main(["run", str(seq), "--strict", "--out", str(tmp_path / "out"), "--no-plots", "--workers", "1"]) == 1
    assert bad.name in capsys.readouterr().err
