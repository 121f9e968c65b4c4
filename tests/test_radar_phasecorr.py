"""Phase-correlation primitives, the FFT wrapper, the high-pass filter, the
rotation estimator and the image turn, on small synthetic signals."""

from __future__ import annotations

import numpy as np
import pyfftw
import pytest

from fdrio.radar.fft import RealFFT
from fdrio.radar.phasecorr import cross_power, disc_window, find_peak, gaussian_lowpass, spectrum_weight_norm
from fdrio.radar.rotation import RotationEstimator, linear_upsampling_spectrum, reddy_chatterji_highpass
from fdrio.radar.translation import TranslationEstimator, turn_image


def smooth_random_image(size: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    spectrum = np.fft.rfft2(rng.random((size, size)))
    spectrum *= gaussian_lowpass((size, size), 0.2)
    return np.fft.irfft2(spectrum, s=(size, size)).astype(np.float32)


def test_real_fft_matches_numpy_and_inverts():
    fft = RealFFT((32, 48))
    x = np.random.default_rng(1).random((32, 48)).astype(np.float32)
    spectrum = fft.forward(x)
    assert spectrum.shape == (32, 25)
    assert np.allclose(spectrum, np.fft.rfft2(x), atol=1e-3)
    assert np.allclose(fft.inverse(spectrum), x, atol=1e-5)
    with pytest.raises(ValueError, match="planned for shape"):
        fft.forward(np.zeros((32, 32), np.float32))


def test_copy_free_fft_path_matches_the_copying_one():
    """forward_view / inverse_buffer / inverse_view (the angle search's hot
    path) give what forward / inverse give; the views are the plans' own
    buffers, overwritten by the next call."""
    fft = RealFFT((32, 48))
    rng = np.random.default_rng(5)
    x, w = rng.random((32, 48)).astype(np.float32), rng.random((32, 48)).astype(np.float32)
    reference = fft.forward(x)
    expected_spectrum = fft.forward(x * w)
    expected_surface = fft.inverse(cross_power(reference, expected_spectrum))
    view = fft.forward_view(x, w)
    assert np.allclose(view, expected_spectrum, atol=1e-4)
    cp = cross_power(reference, view, out=fft.inverse_buffer)
    assert cp is fft.inverse_buffer
    assert np.allclose(fft.inverse_view(), expected_surface, atol=1e-5)
    assert fft.forward_view(w) is view
    assert not np.allclose(view, expected_spectrum, atol=1e-4)


def test_fft_never_writes_into_the_callers_arrays():
    """A pyfftw plan called with an aligned array adopts it as its input; a
    later copy-free call must still not overwrite the caller's data, and the
    inverse (which destroys its input) must not destroy the caller's spectrum."""
    fft = RealFFT((32, 48))
    aligned = pyfftw.empty_aligned((32, 48), dtype="float32")
    aligned[...] = np.random.default_rng(7).random((32, 48))
    keep = aligned.copy()
    spectrum = fft.forward(aligned)
    fft.forward_view(np.ones((32, 48), np.float32))
    assert np.array_equal(aligned, keep)
    spectrum_copy = spectrum.copy()
    fft.inverse(spectrum)
    assert np.array_equal(spectrum, spectrum_copy)


@pytest.mark.parametrize("shift", [(3, -5), (-7, 2), (0, 11)])
def test_cross_power_peak_is_the_shift_of_b_against_a(shift):
    a = smooth_random_image(64, 2)
    b = np.roll(a, shift, axis=(0, 1))
    surface = np.fft.irfft2(cross_power(np.fft.rfft2(a), np.fft.rfft2(b)), s=a.shape)
    peak = find_peak(surface)
    assert peak.shift == shift
    assert peak.height == pytest.approx(1.0, abs=1e-3)


def test_weighted_cross_power_keeps_a_perfect_peak_at_one():
    a = smooth_random_image(64, 3)
    b = np.roll(a, (4, 4), axis=(0, 1))
    weight = gaussian_lowpass((64, 64), 0.15)
    surface = np.fft.irfft2(cross_power(np.fft.rfft2(a), np.fft.rfft2(b), weight), s=a.shape)
    assert find_peak(surface).height / spectrum_weight_norm(weight, 64) == pytest.approx(1.0, abs=1e-3)


def test_peak_refinement_finds_a_sub_sample_peak():
    n = np.arange(64)
    true = 20.3
    line = np.exp(-0.5 * ((n - true) / 1.5) ** 2)
    assert find_peak(line).shift[0] == 20.0
    assert find_peak(line, "parabolic").shift[0] == pytest.approx(true, abs=0.05)
    assert find_peak(line, "gaussian").shift[0] == pytest.approx(true, abs=1e-6)  # exact for a Gaussian
    wrapped = np.roll(line, -30)  # peak at -9.7 after wrapping
    assert find_peak(wrapped, "parabolic").shift[0] == pytest.approx(true - 30, abs=0.05)
    with pytest.raises(ValueError, match="unknown peak refinement"):
        find_peak(line, "sinc")


def test_reddy_chatterji_filter_is_zero_at_dc_and_largest_at_the_corner():
    h = reddy_chatterji_highpass((16, 16))
    assert h[0, 0] == pytest.approx(0.0)
    assert h[8, 8] == pytest.approx(2.0)  # X = cos(pi/2)^2 = 0: (1)(2)
    assert h.max() == h[8, 8]


def test_disc_window_is_rotation_symmetric_and_masks_the_centre():
    w = disc_window(65, 8.0, 30.0, 4.0)
    assert w[32, 32] == 0.0 and w[32, 52] == pytest.approx(1.0)
    assert w[32, 32 + 20] == pytest.approx(w[32 + 20, 32]) == pytest.approx(w[32 - 20, 32])
    assert w[0, 0] == 0.0


def test_turn_image_is_counter_clockwise_on_screen():
    image = np.zeros((65, 65), np.float32)
    image[2, 32] = 1.0  # top centre ("forward")
    turned = turn_image(image, np.radians(90.0))
    assert np.unravel_index(np.argmax(turned), turned.shape) == (32, 2)  # moved to the left edge


def test_rotation_estimator_finds_a_large_turn_with_its_sign():
    """A left (counter-clockwise) sensor turn turns the scene clockwise on
    screen; the estimator reports it as a positive angle, in (-90, 90]."""
    size = 128
    image = smooth_random_image(size, 4) * disc_window(size, 0.0, size / 2 - 1, 8.0)
    later = turn_image(image, np.radians(-12.0))
    estimator = RotationEstimator(size, angular_cutoff=1.0)
    fft = TranslationEstimator(size, None).fft
    angle, height = estimator.estimate(estimator.signature(fft.forward(image)), estimator.signature(fft.forward(later)))
    assert np.degrees(angle) == pytest.approx(12.0, abs=0.5)
    assert 0.0 < height <= 1.0 + 1e-6


@pytest.mark.parametrize("factor, n_freq", [(4, 41), (4, 8), (1, 11), (3, 31)])
def test_upsampling_in_the_spectrum_equals_interpolating_first(factor, n_freq):
    """The signature's shortcut: the DFT of a circular signal upsampled by
    linear interpolation, from the rfft of its base samples."""
    n_base = 20
    base = np.random.default_rng(6).random((3, n_base))
    fine = np.arange(n_base * factor) / factor
    upsampled = np.stack([np.interp(fine, np.arange(n_base + 1), np.append(row, row[0])) for row in base])
    expected = np.fft.rfft(upsampled, axis=1)[:, :n_freq]
    index, conjugate, kernel = linear_upsampling_spectrum(n_base, factor, n_freq)
    folded = np.fft.rfft(base, axis=1)[:, index]
    folded = np.where(conjugate, np.conj(folded), folded) * kernel
    assert np.allclose(folded, expected, atol=1e-5)
