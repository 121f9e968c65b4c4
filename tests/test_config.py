"""The typed configuration: paper defaults, TOML files, presets, the resolved file."""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path

import pytest

from fdrio.config import ConfigError, FdrioConfig, config_from_dict, load_config, to_toml, validate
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
        ("[kalman]\nstationary_hold_after_s = -1.0\n", "stationary_hold_after_s"),
        ("[stream]\ncredit_runs = 0\n", "credit_runs must be >= 1"),
        ("[radar]\nown_yaw_every = 0\n", "own_yaw_every must be at least 1"),
        ("[radar]\nown_yaw_max_rate = 0.0\n", "own_yaw_max_rate must be positive"),
        ("[radar]\nown_yaw_centrings = 0\n", "own_yaw_centrings must be at least 1"),
        ("[radar]\nown_yaw_span = 0\n", "own_yaw_span must be at least 1"),
        ("[radar]\ndoppler_beta = -0.049\n", r"doppler_beta must be in \[0, 1\) seconds"),
        ("[radar]\ndoppler_beta = nan\n", r"doppler_beta must be in \[0, 1\) seconds"),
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


# --- precedence: defaults < preset (the file's, else --preset, else the command's) < file keys < flags ---


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "f.toml"
    path.write_text(text)
    return path


def test_a_preset_in_the_file_replaces_the_base_it_is_read_over(tmp_path: Path) -> None:
    """The bug this pins: ``preset = "paper"`` over a refined base kept the
    refined settings (the paper preset changes nothing, so it was a no-op)."""
    refined = apply_preset(FdrioConfig(), "refined")
    assert load_config(_write(tmp_path, 'preset = "paper"\n'), base=refined) == FdrioConfig()
    over_paper = load_config(_write(tmp_path, 'preset = "refined"\n[radar]\nskip = 2\n'), base=FdrioConfig())
    assert over_paper.radar == dataclasses.replace(refined.radar, skip=2) and over_paper.kalman == refined.kalman
    # without a preset line the file's keys go over the base
    kept = load_config(_write(tmp_path, "[radar]\nskip = 2\n"), base=refined)
    assert kept.radar == dataclasses.replace(refined.radar, skip=2)


def _args(argv: list[str]):
    from fdrio.cli import build_parser

    return build_parser().parse_args(argv)


def test_demo_style_file_preset_replaces_the_commands_default_preset(tmp_path: Path) -> None:
    """``fdrio demo --config f.toml`` (demo defaults to refined) with
    ``preset = "paper"`` in the file runs the paper's configuration and says so."""
    from fdrio.cli._common import config_from_args

    args = _args(["demo", "--config", str(_write(tmp_path, 'preset = "paper"\n[kalman]\ngyro_bias = 0.004\n'))])
    config = config_from_args(args)
    expected = FdrioConfig()
    expected.kalman.gyro_bias = 0.004
    assert config == expected and args.preset == "paper"
    plain = _args(["demo"])
    assert config_from_args(plain) == apply_preset(FdrioConfig(), "refined") and plain.preset == "refined"


def test_run_with_a_preset_flag_and_a_file(tmp_path: Path) -> None:
    """``fdrio run --preset X --config f.toml``: a file without a preset goes
    over X; a file naming X too is fine; a file naming another preset is an
    error naming both (never a silent choice); --skip beats the file."""
    from fdrio.cli._common import config_from_args

    keys = _write(tmp_path, "[radar]\nskip = 3\n")
    config = config_from_args(_args(["run", "seq", "--preset", "refined", "--config", str(keys)]))
    assert config.radar == dataclasses.replace(apply_preset(FdrioConfig(), "refined").radar, skip=3)
    assert config_from_args(_args(["run", "seq", "--preset", "refined", "--config", str(keys), "--skip", "2"])).radar.skip == 2
    same = _write(tmp_path, 'preset = "refined"\n')
    assert config_from_args(_args(["run", "seq", "--preset", "refined", "--config", str(same)])) == apply_preset(FdrioConfig(), "refined")
    with pytest.raises(ConfigError, match=r"--preset refined contradicts preset = 'paper'"):
        config_from_args(_args(["run", "seq", "--preset", "refined", "--config", str(_write(tmp_path, 'preset = "paper"\n'))]))
    args = _args(["run", "seq", "--config", str(_write(tmp_path, 'preset = "fastest"\n'))])
    with pytest.raises(ConfigError, match="fastest"):
        config_from_args(args)


# --- types: checked from the dataclass annotations, every field ---


@pytest.mark.parametrize(
    ("section", "key", "value", "expected"),
    [
        ("radar", "resolution", "abc", "a number or none"),
        ("radar", "skip", 1.5, "an integer"),
        ("radar", "angular_upsample", 2.5, "an integer"),
        ("radar", "skip", True, "an integer"),
        ("radar", "high_pass", 1, "true or false"),
        ("radar", "window", 3, "a string"),
        ("stream", "vehicle", 5, "a string"),
        ("stream", "rate", "fast", "a number"),
        ("kalman", "gyro_bias", False, "a number"),
        ("kalman", "radar_noise", [0.1, 0.1], "a list of 3 values, each a number"),
        ("kalman", "radar_noise", [0.1, 0.1, "x"], "a list of 3 values, each a number"),
        ("kalman", "imu_noise", 0.1, "a list of 3 values"),
    ],
)
def test_a_value_of_the_wrong_type_names_the_key_and_the_type(section, key, value, expected) -> None:
    with pytest.raises(ConfigError, match=rf"\[{section}\]\.{key}: expected {expected}.*got"):
        config_from_dict({section: {key: value}})


def test_values_that_fit_their_type_are_converted_to_it() -> None:
    c = config_from_dict({"radar": {"skip": 2.0, "resolution": 1}, "kalman": {"gyro_bias": 0, "radar_noise": [1, 2, 3]}})
    assert c.radar.skip == 2 and type(c.radar.skip) is int
    assert c.radar.resolution == 1.0 and type(c.radar.resolution) is float
    assert type(c.kalman.gyro_bias) is float
    assert c.kalman.radar_noise == (1.0, 2.0, 3.0) and all(type(v) is float for v in c.kalman.radar_noise)
    assert config_from_dict({"radar": {"resolution": None}}).radar.resolution is None


def test_validate_checks_the_types_of_values_set_in_code() -> None:
    config = FdrioConfig()
    config.radar.skip = 1.5  # type: ignore[assignment]
    with pytest.raises(ConfigError, match=r"radar\.skip: expected an integer, got 1.5"):
        validate(config)


def _perturbed(value, hint):
    """A value of the annotated type other than ``value`` (or None: no rule)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return _perturbed(value, next(a for a in args if a is not type(None))) if value is None else None
    if origin is tuple:
        return tuple(0.5 * v + 0.25 for v in value)
    if hint is bool:
        return not value
    if hint is int:
        return 2 * value if value else 1
    if hint is float:
        return 0.5 * value if value else 0.5
    if hint is str:
        return 'x "y" \\ z'
    return None


SECTION_FIELDS = [
    (section.name, f.name)
    for section in dataclasses.fields(FdrioConfig)
    for f in dataclasses.fields(section.default_factory())  # type: ignore[misc]
]


@pytest.mark.parametrize(("section", "key"), SECTION_FIELDS, ids=[f"{s}.{k}" for s, k in SECTION_FIELDS])
def test_every_field_round_trips_through_the_resolved_file(tmp_path: Path, section: str, key: str) -> None:
    """Each field set to a value other than the default (a generic one from
    its type, else the refined preset's, whichever the validation accepts)
    reads back from ``to_toml`` equal and of its annotated type."""
    hint = typing.get_type_hints(type(getattr(FdrioConfig(), section)))[key]
    default = getattr(getattr(FdrioConfig(), section), key)
    candidates = [_perturbed(default, hint), getattr(getattr(apply_preset(FdrioConfig(), "refined"), section), key)]
    config = FdrioConfig()
    for candidate in candidates:
        if candidate is None or candidate == default:
            continue
        trial = FdrioConfig()
        setattr(getattr(trial, section), key, candidate)
        try:
            validate(trial)
        except ConfigError:
            continue
        config = trial
        break
    path = tmp_path / "resolved.toml"
    path.write_text(to_toml(config))
    back = getattr(getattr(load_config(path), section), key)
    value = getattr(getattr(config, section), key)
    assert back == value and type(back) is type(value)
    if isinstance(value, tuple):
        assert [type(v) for v in back] == [type(v) for v in value]


@pytest.mark.parametrize(
    "mode, compression, used",
    [("lossless", "auto", "none"), ("live", "auto", "zstd"), ("live", "lz4", "lz4"), ("lossless", "zstd", "zstd")],
)
def test_the_logs_compression_follows_the_mode_unless_named(mode: str, compression: str, used: str) -> None:
    config = config_from_dict({"stream": {"mode": mode, "mcap_compression": compression}})
    assert config.stream.log_compression == used


def test_an_unknown_compression_is_refused_naming_the_choices() -> None:
    with pytest.raises(ConfigError, match="'auto', 'zstd', 'lz4' or 'none'"):
        config_from_dict({"stream": {"mcap_compression": "gzip"}})


def test_the_replays_credit_window_is_credit_runs_runs_per_worker() -> None:
    from fdrio.pipeline.stream_registration import STREAM_RUN_LENGTH, credit_window

    config = config_from_dict({"stream": {"workers": 3, "credit_runs": 2}})
    assert credit_window(config.stream.workers, config.stream.credit_runs) == 2 * 3 * STREAM_RUN_LENGTH
    assert credit_window(FdrioConfig().stream.workers, FdrioConfig().stream.credit_runs) == 4 * 2 * STREAM_RUN_LENGTH
