"""``fdrio ablation --steps``: the steps from the first refined preset to the
default, each a change on top of the one before, the last equal to the
default preset; scored on the session's short Boreas drive."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from fdrio.cli import main
from fdrio.config import FdrioConfig
from fdrio.evaluation.steps import STEPS, step_configs
from fdrio.presets import DEFAULT_PRESET, apply_preset


def _differences(a: FdrioConfig, b: FdrioConfig) -> set[str]:
    return {f"{section}.{k}" for section in ("radar", "kalman") for k, v in dataclasses.asdict(getattr(a, section)).items()
            if dataclasses.asdict(getattr(b, section))[k] != v}


def test_the_last_step_is_the_default_and_each_step_changes_one_switch() -> None:
    configs = [config for _, config in step_configs()]
    assert configs[-1] == apply_preset(FdrioConfig(), DEFAULT_PRESET)
    changed = [_differences(before, after) for before, after in zip(configs, configs[1:])]
    assert changed == [{"radar.gyro_prior"}, {"kalman.stationary_hold"}, {"kalman.radar_mean_velocity"}, {"kalman.integration"},
                       {"kalman.radar_noise"}, {"kalman.stationary_hold_after_s"}, {"kalman.stationary_rollback"},
                       {"kalman.stationary_hold_at_start"}, {"kalman.radar_yaw_until_stop"},
                       {"radar.own_yaw_scan_velocities"}, {"kalman.radar_yaw_as_bias"}]


def test_ablation_steps_scores_every_step(short_drives: dict[str, Path], tmp_path: Path, capsys) -> None:
    args = ["ablation", str(short_drives["boreas"]), "--preset", "paper", "--gyro-bias", "0.0", "--out", str(tmp_path), "--steps"]
    assert main(args) == 0
    assert "Steps to the default preset" in capsys.readouterr().out
    steps = json.loads((tmp_path / "ablation.json").read_text())["steps"]
    assert [s["name"] for s in steps] == [name for name, _ in STEPS]
    assert [s["number"] for s in steps] == list(range(10, 10 + len(STEPS)))
    for s in steps:
        assert all(math.isfinite(s["metrics"][k]) for k in ("translation_error_percent", "rotation_error_deg_per_100m")), s


def test_ablation_rows_without_the_imu_take_the_radars_own_rotation(short_drives: dict[str, Path], monkeypatch) -> None:
    """On a base with the gyro's turn (the default), radar only and radar +
    KF must not get their rotations from the gyro: their radar pass runs
    without the turn; the IMU rows keep it. (The passes are recorded, not run.)"""
    from types import SimpleNamespace

    from fdrio.datasets.registry import open_sequence
    from fdrio.evaluation import ablation

    reader = open_sequence(short_drives["boreas"])
    passes: list[tuple[bool, bool]] = []
    rows_fused: list[bool] = []

    def fake_run(reader, config, **kwargs):
        passes.append((config.radar.high_pass, config.radar.gyro_prior))
        return SimpleNamespace(radar_outputs=[])

    def fake_refuse(reader, config, radar_outputs):
        rows_fused.append(config.radar.gyro_prior)
        return SimpleNamespace(trajectory=reader.ground_truth)

    monkeypatch.setattr(ablation, "run_offline", fake_run)
    monkeypatch.setattr(ablation, "refuse", fake_refuse)
    monkeypatch.setattr(ablation, "_yardstick_rows", lambda *args, **kwargs: [])
    ablation.run_ablation(reader, apply_preset(FdrioConfig(), DEFAULT_PRESET), step=4, gyro_bias=0.0, progress=False)
    assert passes == [(True, False), (True, True), (False, True)]  # one pass per distinct radar configuration
    assert rows_fused == [False, True, False, True, True, True, True]  # rows 1 and 3 have no IMU
