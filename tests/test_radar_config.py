"""The radar switches: paper defaults off, refined preset on, bad values named."""

from __future__ import annotations

import pytest

from fdrio.config import ConfigError, RadarConfig, config_from_dict
from fdrio.radar.odometry import refined_radar_config


def test_paper_defaults_leave_every_refinement_off():
    r = RadarConfig()
    assert (r.window, r.near_range_mask, r.rotation_angular_cutoff, r.rotation_whitening) == ("none", 0.0, 1.0, 1.0)
    assert (r.rotation_refinement, r.correlation_lowpass, r.peak_refinement, r.turn_interpolation) == ("none", 0.0, "none", "linear")
    assert r.high_pass and r.angular_upsample == 4 and r.image_size == 640
    assert r.rotation_correlation == "2d"  # the paper's 2-D phase correlation of the polar images


def test_refined_config_keeps_the_base_geometry():
    base = RadarConfig(image_size=512, skip=2, min_quality=0.05)
    r = refined_radar_config(base)
    assert (r.image_size, r.skip, r.min_quality) == (512, 2, 0.05)
    assert r.rotation_refinement == "translation_peak" and r.window == "disc"
    assert r.rotation_correlation == "radial_sum"
    assert base.rotation_refinement == "none"  # the base is not changed


@pytest.mark.parametrize(
    "key, value",
    [
        ("window", "tukey"),
        ("rotation_correlation", "3d"),
        ("rotation_refinement", "icp"),
        ("rotation_angular_cutoff", 0.0),
        ("rotation_whitening", 2.0),
        ("rotation_search_step", 0.0),
        ("rotation_search_downsample", 0),
        ("rotation_search_downsample", 3),  # does not divide 640
        ("turn_interpolation", "nearest"),
        ("cartesian_levels", "16bit"),
        ("peak_refinement", "sinc"),
    ],
)
def test_bad_radar_values_are_rejected_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=f"radar.{key}"):
        config_from_dict({"radar": {key: value}})
