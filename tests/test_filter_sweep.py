"""benchmarks/filter_sweep.py: a value equal to the default's gives the default's
own drift (only the filter reruns), and a name that is no float setting is refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmark_scripts import load_benchmark
from fdrio.config import FdrioConfig
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.kitti import default_step, evaluate_trajectory
from fdrio.pipeline.offline import run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset


@pytest.fixture(scope="module")
def filter_sweep():
    return load_benchmark("filter_sweep")


def test_the_default_value_reproduces_the_default_run_and_another_value_moves_it(filter_sweep, short_drives: dict[str, Path]) -> None:
    path = short_drives["boreas"]
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    reader = open_sequence(path)
    own = evaluate_trajectory(reader.ground_truth(), run_offline(reader, config, progress=False).trajectory, step=default_step(reader.format_name))
    default = config.kalman.gyro_bias_noise
    drift = filter_sweep.sweep(str(path), "gyro_bias_noise", [default, default * 1e4])
    assert drift[f"{default:g}"] == (own.translation_error_percent, own.rotation_error_deg_per_100m)
    assert drift[f"{default * 1e4:g}"] != drift[f"{default:g}"]
    assert set(drift) == {f"{default:g}", f"{default * 1e4:g}", filter_sweep.BASELINE}


def test_a_name_that_is_no_float_or_true_false_setting_or_a_wrong_value_is_refused(filter_sweep, short_drives: dict[str, Path]) -> None:
    with pytest.raises(SystemExit, match="kalman.integration is not a float or true/false setting"):
        filter_sweep.sweep(str(short_drives["boreas"]), "integration", [1.0])
    with pytest.raises(SystemExit, match="takes bool values"):
        filter_sweep.sweep(str(short_drives["boreas"]), "stationary_hold_at_start", [1.0])
    with pytest.raises(SystemExit, match="must be true or false"):
        filter_sweep.parse_values("true,yes", bool)
    assert filter_sweep.parse_values("false,True", bool) == [False, True]


def test_one_element_of_a_tuple_setting_can_be_swept(filter_sweep) -> None:
    assert filter_sweep.setting_type("radar_noise[2]") is float
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    swept = filter_sweep.with_setting(config, "radar_noise[2]", 0.01)
    assert swept.kalman.radar_noise == (*config.kalman.radar_noise[:2], 0.01) and swept.radar == config.radar
    assert filter_sweep.with_setting(config, "gyro_bias_noise", 2e-8).kalman.gyro_bias_noise == 2e-8
    for wrong in ("radar_noise[3]", "integration[0]", "radar_noise[x]"):
        with pytest.raises(SystemExit, match="is not a float or true/false setting"):
            filter_sweep.setting_type(wrong)
