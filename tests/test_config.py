"""The typed configuration: paper defaults, TOML files, presets, the resolved file."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdrio.config import ConfigError, FdrioConfig, load_config, to_toml
from fdrio.presets import apply_preset


def test_defaults_are_the_papers() -> None:
    c = FdrioConfig()
    assert (c.radar.image_size, c.radar.angular_upsample, c.radar.high_pass) == (640, 4, True)
    assert c.radar.window == "none" and c.radar.peak_refinement == "none"
    assert not (c.kalman.estimate_gyro_bias or c.kalman.adaptive_radar_noise or c.kalman.rotating_frame)
    assert c.kalman.stationary_speed == 0.0


def test_a_file_overrides_the_preset_it_names(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('preset = "refined"\n[kalman]\nrotating_frame = false\n')
    c = load_config(path)
    refined = apply_preset(FdrioConfig(), "refined")
    assert c.radar == refined.radar
    assert c.kalman.estimate_gyro_bias and not c.kalman.rotating_frame


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ('preset = "fastest"\n', "fastest"),
        ("[radar]\nimage_sise = 640\n", "image_sise"),
        ("[radar]\nhigh_pass = 1\n", "high_pass"),
        ("[kalman]\nradar_noise = [0.1, 0.1]\n", "radar_noise"),
        ("[lidar]\nx = 1\n", "lidar"),
        ("[radar\n", "not valid TOML"),
    ],
)
def test_bad_files_name_the_key(tmp_path: Path, text: str, named: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=named):
        load_config(path)


def test_resolved_file_reads_back_to_the_same_configuration(tmp_path: Path) -> None:
    config = apply_preset(FdrioConfig(), "refined")
    config.stream.vehicle = 'truck "7"'
    config.kalman.gyro_bias = 0.0041
    path = tmp_path / "resolved.toml"
    path.write_text(to_toml(config))
    assert load_config(path) == config
