"""Polar -> cartesian: the pyboreas image convention, each scan's own azimuths,
the range offset, the crossover, and errors for malformed scans."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fdrio.datasets.base import RadarScan
from fdrio.radar.polar import PolarToCartesian, azimuth_row_lookup, pixel_coordinates

N_AZ, N_BINS, RANGE_RES = 400, 500, 0.2


def make_scan(azimuths: np.ndarray, power: np.ndarray, offset: float = 0.0) -> RadarScan:
    times = np.linspace(0.0, 0.25, azimuths.size)
    return RadarScan(0.125, times, azimuths, power, RANGE_RES, offset, "synthetic.png")


def uniform_azimuths(start: float = 0.0) -> np.ndarray:
    return start + np.arange(N_AZ) * 2.0 * np.pi / N_AZ


def bright_spot(row: int, bin_index: int) -> np.ndarray:
    power = np.zeros((N_AZ, N_BINS), np.uint8)
    power[row, bin_index] = 255
    return power


def brightest_pixel_metric(image: np.ndarray, size: int, resolution: float) -> tuple[float, float]:
    x, y_right = pixel_coordinates(size, resolution)
    i = np.unravel_index(np.argmax(image), image.shape)
    return float(x[i]), float(y_right[i])


def test_pixel_grid_is_pyboreas_layout():
    x, y_right = pixel_coordinates(4, 1.0)
    assert x[0, 0] == pytest.approx(1.5) and x[-1, 0] == pytest.approx(-1.5)  # up = forward
    assert y_right[0, 0] == pytest.approx(-1.5) and y_right[0, -1] == pytest.approx(1.5)  # right = right


@pytest.mark.parametrize("row, expect", [(0, (1.0, 0.0)), (100, (0.0, 1.0)), (200, (-1.0, 0.0)), (300, (0.0, -1.0))])
def test_azimuth_runs_clockwise_from_forward(row, expect):
    """Azimuth 0 is forward (image up), 90 degrees is the radar's right."""
    to_cart = PolarToCartesian(201, 0.2)
    image = to_cart(make_scan(uniform_azimuths(), bright_spot(row, 75)))
    x, y = brightest_pixel_metric(image, 201, 0.2)
    assert (x / 15.0, y / 15.0) == pytest.approx(expect, abs=0.02)


def test_range_offset_moves_returns_outwards():
    to_cart = PolarToCartesian(201, 0.2)
    plain = to_cart(make_scan(uniform_azimuths(), bright_spot(0, 50)))
    shifted = to_cart(make_scan(uniform_azimuths(), bright_spot(0, 50), offset=2.0))
    assert brightest_pixel_metric(plain, 201, 0.2)[0] == pytest.approx(10.0, abs=0.2)
    assert brightest_pixel_metric(shifted, 201, 0.2)[0] == pytest.approx(12.0, abs=0.2)


def test_each_scans_own_azimuths_are_used():
    """A scan whose azimuths start 9 degrees later shows the same return 9
    degrees further clockwise (and the cached lookup follows the change)."""
    to_cart = PolarToCartesian(201, 0.2)
    first = to_cart(make_scan(uniform_azimuths(), bright_spot(0, 75)))
    turned = to_cart(make_scan(uniform_azimuths(np.radians(9.0)), bright_spot(0, 75)))
    x0, y0 = brightest_pixel_metric(first, 201, 0.2)
    x1, y1 = brightest_pixel_metric(turned, 201, 0.2)
    assert np.degrees(np.arctan2(y0, x0)) == pytest.approx(0.0, abs=1.0)
    assert np.degrees(np.arctan2(y1, x1)) == pytest.approx(9.0, abs=1.0)


def test_crossover_interpolates_between_last_and_first_azimuth():
    az = uniform_azimuths(np.radians(0.45))  # no beam exactly at 0: 0 lies in the crossover
    rows = np.array([0.0, np.radians(0.225), 2.0 * np.pi - np.radians(0.225)])
    v = azimuth_row_lookup(az, rows)
    # padded rows N_AZ and N_AZ + 1 hold the last and the first azimuth again
    assert v[0] == pytest.approx(N_AZ + 0.5, abs=1e-4)
    assert v[1] == pytest.approx(N_AZ + 0.75, abs=1e-4)
    assert v[2] == pytest.approx(N_AZ + 0.25, abs=1e-4)


def test_azimuths_wrapping_through_zero_are_accepted():
    az = np.mod(uniform_azimuths(np.radians(200.0)), 2.0 * np.pi)
    v = azimuth_row_lookup(az, np.array([np.radians(200.0), np.radians(0.0)]))
    assert v[0] == pytest.approx(1.0, abs=1e-6)
    assert v[1] == pytest.approx(1.0 + 160.0 / 0.9, abs=1e-3)


def test_returns_beyond_the_last_bin_are_zero():
    to_cart = PolarToCartesian(301, 0.5)  # +-75 m, the scan reaches 100 m
    power = np.full((N_AZ, N_BINS), 255, np.uint8)
    image = to_cart(make_scan(uniform_azimuths(), power))
    assert image[150, 150] == pytest.approx(1.0)
    short = make_scan(uniform_azimuths(), power[:, :200])  # 40 m
    image = to_cart(short)
    assert image[0, 150] == 0.0 and image[150, 150] == pytest.approx(1.0)


def _full_width_reference(to_cart: PolarToCartesian, scan: RadarScan) -> np.ndarray:
    """The warp over every range bin (what the converter did before it
    stopped converting the bins no pixel reads)."""
    power = scan.power.astype(np.float32) * np.float32(1.0 / 255.0)
    padded = np.concatenate((power[-1:], power, power[:1]), axis=0)
    u = to_cart._range_map(scan.range_resolution, scan.range_offset)
    v = to_cart._azimuth_map(scan.azimuths, scan.source)
    return cv2.remap(padded, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)


def test_bins_beyond_the_image_corner_are_skipped_without_changing_a_pixel():
    rng = np.random.default_rng(5)
    to_cart = PolarToCartesian(101, 0.5)  # corner at 35.36 m = bin 176.8: bins 0..177 of 500 are read
    for n_bins in (N_BINS, 150, N_BINS):  # a short scan in between resizes the kept buffer
        scan = make_scan(uniform_azimuths(0.01), rng.integers(0, 256, (N_AZ, n_bins), dtype=np.uint8))
        image = to_cart(scan)
        assert np.array_equal(image, _full_width_reference(to_cart, scan))
    assert to_cart._buffer is not None and to_cart._buffer.shape == (N_AZ + 3, 178)


def test_non_increasing_azimuths_are_an_error_naming_the_scan():
    az = uniform_azimuths()
    az[10] = az[9]
    with pytest.raises(ValueError, match="synthetic.png: azimuths must increase"):
        PolarToCartesian(64, 1.0)(make_scan(az, np.zeros((N_AZ, N_BINS), np.uint8)))


def test_power_not_matching_azimuths_is_an_error():
    with pytest.raises(ValueError, match="synthetic.png: power of shape"):
        PolarToCartesian(64, 1.0)(make_scan(uniform_azimuths(), np.zeros((N_AZ - 1, N_BINS), np.uint8)))


@pytest.mark.parametrize("heading", [3 * 2.0 * np.pi / N_AZ, 0.01, -0.4, 2.0, 7.0])
def test_a_turned_rendering_is_the_sweep_seen_by_the_sensor_turned_the_other_way(heading):
    """Rendered at ``heading``, the pixel at clockwise angle a shows azimuth a +
    heading: the image of the same power with every azimuth ``heading``
    smaller, to float rounding of the lookup (whole rows, fractions, more
    than a turn)."""
    rng = np.random.default_rng(9)
    scan = make_scan(uniform_azimuths(0.01), rng.integers(0, 256, (N_AZ, N_BINS), dtype=np.uint8))
    to_cart = PolarToCartesian(201, 0.2)
    assert to_cart.turns(scan)
    turned = to_cart(scan, heading)
    expected = to_cart(make_scan(scan.azimuths - heading, scan.power))
    np.testing.assert_allclose(turned, expected, rtol=0, atol=2e-4)
    assert np.abs(turned - to_cart(scan)).mean() > 0.05  # it did turn


def test_a_sweep_of_uneven_azimuths_is_not_turned():
    az = uniform_azimuths()
    az[10] += 0.003
    power = np.zeros((N_AZ, N_BINS), np.uint8)
    power[:, 50:60] = 255  # a ring at 10-12 m
    scan = make_scan(az, power)
    to_cart = PolarToCartesian(64, 1.0)
    assert not to_cart.turns(scan)
    assert to_cart(scan).max() == pytest.approx(1.0)  # it still renders unturned
    with pytest.raises(ValueError, match="synthetic.png: a turned image needs azimuths uniform"):
        to_cart(scan, 0.1)


@pytest.mark.parametrize("heading", [0.0, 0.3])
def test_the_8bit_warp_is_the_float_warp_rounded_to_a_level(heading):
    rng = np.random.default_rng(4)
    scan = make_scan(uniform_azimuths(0.01), rng.integers(0, 256, (N_AZ, N_BINS), dtype=np.uint8))
    exact = PolarToCartesian(201, 0.2)(scan, heading)
    levels = PolarToCartesian(201, 0.2, "8bit")(scan, heading)
    assert levels.dtype == np.float32
    np.testing.assert_allclose(levels, exact, rtol=0, atol=0.5 / 255 + 1e-4)  # bilinear weights in 1/32 steps
    np.testing.assert_allclose(levels * 255, np.round(levels * 255), rtol=0, atol=1e-3)  # whole levels
    with pytest.raises(ValueError, match="unknown cartesian levels"):
        PolarToCartesian(201, 0.2, "16bit")
