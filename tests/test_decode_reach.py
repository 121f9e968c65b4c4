"""Scans decoded only out to the range the registration's image reaches give
the same image, and the same errors, as scans decoded whole."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdrio.config import FdrioConfig
from fdrio.datasets.base import DatasetError
from fdrio.datasets.png import decode_gray_png, encode_gray_png
from fdrio.datasets.registry import open_sequence
from fdrio.pipeline.offline import cart_resolution
from fdrio.presets import apply_preset
from fdrio.radar.odometry import RadarFrontEnd


@pytest.mark.parametrize("layout", ["boreas", "mulran"])
@pytest.mark.parametrize("preset", ["refined", "paper"])
def test_a_scan_decoded_to_the_images_reach_renders_the_same_image(short_drives: dict[str, Path], layout: str, preset: str) -> None:
    reader = open_sequence(short_drives[layout])
    config = apply_preset(FdrioConfig(), preset)
    front_end = RadarFrontEnd(config.radar, cart_resolution(config, reader.format_name))
    path = reader.scan_paths()[3]
    whole, near = reader.read_scan(path), reader.read_scan(path, front_end.reach)
    assert 0 < near.n_bins < whole.n_bins  # the reach is inside the sweep: bins were left out
    assert np.array_equal(near.power, whole.power[:, : near.n_bins])
    assert (near.timestamp, near.range_resolution) == (whole.timestamp, whole.range_resolution)
    np.testing.assert_array_equal(near.azimuth_times, whole.azimuth_times)
    for heading in (0.0, 0.013):
        assert np.array_equal(front_end.cartesian(near, heading), front_end.cartesian(whole, heading))


def test_the_bins_kept_cover_every_bin_the_image_reads(short_drives: dict[str, Path]) -> None:
    reader = open_sequence(short_drives["boreas"])
    config = apply_preset(FdrioConfig(), "refined")
    front_end = RadarFrontEnd(config.radar, cart_resolution(config, reader.format_name))
    scan = reader.read_scan(reader.scan_paths()[0], front_end.reach)
    farthest = (front_end.reach - scan.range_offset) / scan.range_resolution
    assert scan.n_bins >= int(np.floor(farthest)) + 2  # bilinear reads floor(u) + 1 at the corner


def test_a_scan_of_the_wrong_size_names_its_whole_size_whatever_the_reach(short_drives: dict[str, Path], tmp_path: Path) -> None:
    reader = open_sequence(short_drives["boreas"])
    path = reader.scan_paths()[0]
    image = decode_gray_png(path.read_bytes(), path)
    cut = tmp_path / path.name
    cut.write_bytes(encode_gray_png(image[:, :-5]))
    with pytest.raises(DatasetError, match=rf"{cut.name}: image is 400 x {image.shape[1] - 5}, a Boreas scan is 400 x {image.shape[1]}"):
        reader.decode_scan(cut.read_bytes(), cut, 50.0)


def test_a_real_oxford_scan_decoded_to_the_reach_renders_the_same_image(oxford_tiny: Path) -> None:
    reader = open_sequence(oxford_tiny)
    config = apply_preset(FdrioConfig(), "refined")
    front_end = RadarFrontEnd(config.radar, cart_resolution(config, reader.format_name))
    path = reader.scan_paths()[0]
    whole, near = reader.read_scan(path), reader.read_scan(path, front_end.reach)
    assert 0 < near.n_bins < whole.n_bins
    assert np.array_equal(front_end.cartesian(near), front_end.cartesian(whole))
