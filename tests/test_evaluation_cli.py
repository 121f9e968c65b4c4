"""``fdrio evaluate`` end to end on files written by the formats module."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fdrio.cli import main
from fdrio.datasets.base import PoseSeries
from fdrio.datasets.boreas import BoreasReader
from fdrio.evaluation import formats


def straight(length_m: float, scale: float = 1.0, t0: float = 1628170000.0) -> PoseSeries:
    s = np.arange(int(length_m) + 1, dtype=np.float64)
    t = t0 + s / 10.0
    return PoseSeries(t, s * scale, np.zeros_like(s), np.zeros_like(s), (t * 1e6).round().astype(np.int64))


def test_run_directory_against_a_tum_ground_truth(tmp_path, capsys):
    gt = formats.write_tum(tmp_path / "gt.txt", straight(1000.0))
    run_dir = tmp_path / "run"
    formats.write_tum(run_dir / "poses_tum.txt", straight(1000.0, scale=1.02))
    out = tmp_path / "metrics.json"
    assert main(["evaluate", "--gt", str(gt), "--est", str(run_dir), "--step", "4", "--json", str(out),
                 "--plots", str(tmp_path / "plots")]) == 0
    table = capsys.readouterr().out
    assert "gt" in table and "t [%]" in table
    doc = json.loads(out.read_text())
    assert doc["translation_error_percent"] == pytest.approx(2.0, abs=0.03)
    assert doc["step"] == 4 and doc["sequences"][0]["name"] == "gt"
    assert (tmp_path / "plots" / "gt_trajectory.png").exists() and (tmp_path / "plots" / "gt_errors.png").exists()


def test_several_sequences_end_with_their_mean(tmp_path, capsys):
    args = ["evaluate"]
    for name, scale in (("a", 1.01), ("b", 1.03)):
        # Boreas benchmark ground truth, KITTI estimate with one pose per ground-truth pose
        gt = formats.write_boreas(tmp_path / f"{name}.txt", straight(900.0))
        est = formats.write_kitti(tmp_path / name / "poses_kitti.txt", straight(900.0, scale))
        args += ["--gt", str(gt), "--est", str(est)]
    out = tmp_path / "m.json"
    assert main(args + ["--json", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[2:]] == ["a", "b", "mean"]
    assert json.loads(out.read_text())["translation_error_percent"] == pytest.approx(2.0, abs=0.03)


def test_too_short_or_unpaired_inputs_fail_cleanly(tmp_path, capsys):
    gt = formats.write_tum(tmp_path / "gt.txt", straight(60.0))
    assert main(["evaluate", "--gt", str(gt), "--est", str(gt)]) == 1
    assert "no KITTI segment" in capsys.readouterr().err
    assert main(["evaluate", "--gt", str(gt), "--gt", str(gt), "--est", str(gt)]) == 2
    assert "in pairs" in capsys.readouterr().err
    assert main(["evaluate", "--gt", str(gt), "--est", str(tmp_path / "missing.txt")]) == 1
    assert "trajectory file not found" in capsys.readouterr().err


def test_mcap_run_log_is_read_through_mcaplog(tmp_path, capsys):
    from fdrio.mcaplog import RunLogWriter

    est = straight(1000.0, scale=1.01)
    with RunLogWriter(tmp_path / "run.mcap") as log:
        for t, x, y, yaw in zip(est.t, est.x, est.y, est.yaw):
            log.pose(float(t), float(x), float(y), float(yaw))
    gt = formats.write_tum(tmp_path / "gt.txt", straight(1000.0))
    assert main(["evaluate", "--gt", str(gt), "--est", str(tmp_path / "run.mcap")]) == 0
    row = capsys.readouterr().out.splitlines()[2].split()
    assert float(row[3]) == pytest.approx(1.0, abs=0.02)


def test_sequence_folder_ground_truth(tmp_path, boreas_gt, capsys):
    gt = BoreasReader(boreas_gt).ground_truth()
    est = formats.write_boreas(tmp_path / "est.txt", gt)
    assert main(["evaluate", "--gt", str(boreas_gt), "--est", str(est), "--step", "4"]) == 0
    row = capsys.readouterr().out.splitlines()[2].split()
    assert row[0] == boreas_gt.name and float(row[3]) == pytest.approx(0.0, abs=1e-3)
