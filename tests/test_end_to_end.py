"""End to end on a simulated sequence: simulate, `fdrio run`, evaluate, ablate.

One short simulated Boreas drive (module fixture) serves every test here; it
is long enough for the 100-300 m KITTI segments. The accuracy bounds are the
issue's (below 2 % and 0.5 deg/100m with the IMU), checked with the refined
preset; the paper preset must keep the paper's ordering (fusion beats either
sensor alone).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fdrio.cli import main
from fdrio.config import FdrioConfig
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.ablation import run_ablation, static_gyro_bias
from fdrio.evaluation.formats import read_boreas, read_tum
from fdrio.presets import apply_preset
from fdrio.sim.config import SimConfig
from fdrio.sim.sequence import simulate_sequence

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("e2e")
    return simulate_sequence(SimConfig(seed=21, seconds=70.0), out, "boreas", progress=False)


@pytest.fixture(scope="module")
def refined_run(drive: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    assert main(["run", str(drive), "--out", str(out)]) == 0  # the default preset
    return out


def test_run_writes_every_output_the_issue_names(drive: Path, refined_run: Path) -> None:
    for name in ("poses_kitti.txt", "times.txt", "poses_tum.txt", "metrics.json", "trajectory.png", "errors.png", "registration.png"):
        assert (refined_run / name).stat().st_size > 0, name
    doc = json.loads((refined_run / "metrics.json").read_text())
    for key in ("translation_error_percent", "rotation_error_deg_per_100m", "scans", "imu_samples", "radar_hz"):
        assert key in doc, key
    reader = open_sequence(drive)
    assert doc["scans"] == len(reader.scan_paths())
    assert doc["imu_samples"] > 150 * 60  # 200 Hz over the radar span
    # the Boreas benchmark file: one row per radar_poses.csv row, first row identity, devkit stamps
    benchmark = read_boreas(refined_run / f"{drive.name}.txt")
    gt = reader.ground_truth()
    assert len(benchmark) == len(gt)
    np.testing.assert_array_equal(benchmark.stamps, gt.stamps)
    assert (benchmark.x[0], benchmark.y[0], benchmark.yaw[0]) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    # the TUM file holds a pose at every fused event, starting at the ground truth
    tum = read_tum(refined_run / "poses_tum.txt")
    assert len(tum) > doc["imu_samples"]
    assert (tum.x[0], tum.y[0]) == pytest.approx((np.interp(tum.t[0], gt.t, gt.x), np.interp(tum.t[0], gt.t, gt.y)), abs=1e-3)


def test_refined_run_meets_the_accuracy_target(refined_run: Path) -> None:
    doc = json.loads((refined_run / "metrics.json").read_text())
    assert doc["translation_error_percent"] < 2.0
    assert doc["rotation_error_deg_per_100m"] < 0.5


def test_evaluate_reproduces_the_run_metrics(drive: Path, refined_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--gt", str(drive), "--est", str(refined_run), "--step", "4", "--json", str(out)]) == 0
    run_doc = json.loads((refined_run / "metrics.json").read_text())
    eval_doc = json.loads(out.read_text())
    assert eval_doc["translation_error_percent"] == pytest.approx(run_doc["translation_error_percent"], rel=1e-6)


def test_ablation_keeps_the_papers_ordering(drive: Path) -> None:
    reader = open_sequence(drive)
    rows, bias = run_ablation(reader, apply_preset(FdrioConfig(), "paper"), step=4, progress=False)
    t = {row.number: row.metrics.translation_error_percent for row in rows}
    r = {row.number: row.metrics.rotation_error_deg_per_100m for row in rows}
    # fusion beats either sensor alone
    assert t[7] < t[1] and t[7] < t[2]
    assert t[4] < t[1] and t[4] < t[2]
    # the gyro bias helps the rotation, and the tuned bias is the simulator's
    assert r[7] < r[6] and r[5] < r[4]
    assert bias == pytest.approx(SimConfig().imu.gyro_bias, abs=5e-4)


def test_default_fusion_beats_its_own_sensors_and_the_baseline(drive: Path, refined_run: Path) -> None:
    """The issue's relative test: the default preset's fused drift is below,
    on both numbers, IMU dead reckoning, the radar alone (its own rotation,
    no IMU, no filter) and the gyro + radar baseline (no filter)."""
    import dataclasses

    from fdrio.baselines.dead_reckoning import run_dead_reckoning
    from fdrio.baselines.gyro_radar import run_gyro_radar
    from fdrio.evaluation.kitti import evaluate_trajectory
    from fdrio.pipeline import run_offline
    from fdrio.presets import DEFAULT_PRESET

    doc = json.loads((refined_run / "metrics.json").read_text())
    fused = (doc["translation_error_percent"], doc["rotation_error_deg_per_100m"])
    reader = open_sequence(drive)
    gt = reader.ground_truth()
    radar_only = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    radar_only.kalman = dataclasses.replace(radar_only.kalman, enabled=False, use_imu=False)
    others = {
        "IMU dead reckoning": run_dead_reckoning(open_sequence(drive)).poses,
        "radar only": run_offline(open_sequence(drive), radar_only, progress=False).trajectory,
        "gyro + radar baseline": run_gyro_radar(open_sequence(drive)).poses,
    }
    for name, poses in others.items():
        metrics = evaluate_trajectory(gt, poses, step=4, name=name)
        assert fused[0] < metrics.translation_error_percent, name
        assert fused[1] < metrics.rotation_error_deg_per_100m, name


def test_static_gyro_bias_needs_a_standstill() -> None:
    from fdrio.datasets.base import ImuSeries, PoseSeries

    t = np.linspace(0.0, 10.0, 101)
    moving = PoseSeries(t, 5.0 * t, 0.0 * t, 0.0 * t)
    imu = ImuSeries(t, 0.01 + 0.0 * t, 0.0 * t, 0.0 * t)
    with pytest.raises(ValueError, match="never stands still"):
        static_gyro_bias(imu, moving)
    still = PoseSeries(t, 0.0 * t, 0.0 * t, 0.0 * t)
    assert static_gyro_bias(imu, still) == pytest.approx(0.01)


def test_a_drive_that_starts_moving_is_steered_by_the_radars_own_yaw_until_its_first_stop(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With no standstill at the start, the default fuses the radar's own
    de-skewed yaw until a stop teaches it the gyro bias
    (``KalmanConfig.radar_yaw_until_stop``): both drifts below the same
    default without it. The registration's workers measure it while they
    hold the scans, so no second pass runs; a run whose workers measured none
    (a second pass over all of them) gives the same outputs, and so do the
    serial and the parallel runs."""
    import dataclasses

    from fdrio.evaluation.kitti import evaluate_trajectory
    from fdrio.pipeline import offline, run_offline
    from fdrio.pipeline.registration import OwnYawHorizon
    from fdrio.presets import DEFAULT_PRESET
    from fdrio.sim.config import RouteConfig

    config = SimConfig(seed=16, seconds=60.0, route_config=RouteConfig(initial_rest=0.0))
    reader = open_sequence(simulate_sequence(config, tmp_path_factory.mktemp("moving"), "boreas", progress=False))
    default = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    without = dataclasses.replace(default, kalman=dataclasses.replace(default.kalman, radar_yaw_until_stop=False))
    second_passes: list[int] = []
    measure = offline.measure_own_yaw
    monkeypatch.setattr(offline, "measure_own_yaw", lambda *args, **kw: (second_passes.append(len(args[3])), measure(*args, **kw))[1])
    serial = run_offline(reader, default, workers=1, progress=False)
    parallel = run_offline(reader, default, workers=2, progress=False)
    assert second_passes == []

    class ClosedHorizon(OwnYawHorizon):
        def __init__(self) -> None:
            super().__init__()
            self.close_at(-np.inf)

    monkeypatch.setattr(offline, "OwnYawHorizon", ClosedHorizon)
    second_pass = run_offline(reader, default, workers=2, progress=False)
    assert len(second_passes) == 1 and second_passes[0] > 0
    for run in (parallel, second_pass):
        np.testing.assert_allclose(np.c_[run.trajectory.x, run.trajectory.y, run.trajectory.yaw],
                                   np.c_[serial.trajectory.x, serial.trajectory.y, serial.trajectory.yaw], rtol=0, atol=1e-9)
        assert [m.own_wz for m in run.measurements] == [m.own_wz for m in serial.measurements]
    own = [m.own_wz is not None for m in serial.measurements]
    assert any(own) and not any(own[k] for k in range(len(own)) if (k + 1) % default.radar.own_yaw_every)  # measurement k ends at scan k + 1
    gt = reader.ground_truth()
    fused = evaluate_trajectory(gt, serial.trajectory, step=4)
    alone = evaluate_trajectory(gt, run_offline(reader, without, progress=False).trajectory, step=4)
    assert fused.translation_error_percent < alone.translation_error_percent
    assert fused.rotation_error_deg_per_100m < alone.rotation_error_deg_per_100m
