"""benchmarks/own_yaw_sweep.py: each setting is the default preset with only its own ``radar`` fields changed."""

from __future__ import annotations

import dataclasses

from benchmark_scripts import load_benchmark
from fdrio.config import FdrioConfig
from fdrio.presets import DEFAULT_PRESET, apply_preset


def test_a_setting_is_the_default_with_its_radar_fields_changed_and_prints_as_toml_would_set_them() -> None:
    module = load_benchmark("own_yaw_sweep")
    setting = (("own_yaw_every", 2), ("own_yaw_max_rate", 0.05))
    config = module.configured(setting)
    default = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    assert (config.radar.own_yaw_every, config.radar.own_yaw_max_rate) == (2, 0.05)
    assert dataclasses.replace(config.radar, own_yaw_every=default.radar.own_yaw_every, own_yaw_max_rate=default.radar.own_yaw_max_rate) == default.radar
    assert config.kalman == default.kalman  # the filter is the default's: only the pairs measured change
    assert module.label(setting) == "own_yaw_every = 2, own_yaw_max_rate = 0.05"
    assert module.configured((("own_yaw_span", 2),)).radar.own_yaw_span == 2
