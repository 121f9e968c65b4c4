"""Rotation between two radar images by Fourier-Mellin phase correlation.

The FFT magnitude of an image does not change when the image shifts but turns
with it; warped to polar coordinates (radius x angle), a turn becomes a shift
along the angle axis, which phase correlation finds (paper, Section III-B).
The magnitude is point symmetric, so only half the plane is warped: the
angle axis spans 180 degrees, is circular, and the answer lies in (-90, 90].

Steps, each a named switch in :class:`~fdrio.config.RadarConfig`:

* high-pass filter (Reddy & Chatterji: ``H = (1 - X)(2 - X)``,
  ``X = cos(pi u) cos(pi v)``) on the magnitude, ``high_pass``;
* polar warp at ``BASE_ANGLE_STEP``, then the angle axis upsampled by
  ``angular_upsample`` with linear interpolation (paper: 4);
* phase correlation, ``correlation``:

  - ``"2d"`` (the paper): the 2-D phase correlation of the two polar images
    (radius x upsampled angle): 2-D FFT, normalised cross-power, inverse,
    argmax over the whole surface; the shift along the angle axis is the
    rotation, the one along the radius (scale) is ignored.
  - ``"radial_sum"`` (the refined preset): the scale axis is dropped.
    Consecutive scans share one scale, so the cross-power is summed over the
    radii (the zero-scale row) before it is normalised, which uses every
    radius as evidence for the same shift: a 1-D correlation, a 2880-sample
    inverse FFT per pair instead of a 319 x 2880 one.

  ``rotation_whitening`` sets how far the cross-power is normalised (1 =
  phase only, the paper).

  Measured on the real Oxford pairs (``benchmarks/bench_radar.py``), the
  2-D correlation is the less robust: phase only, each of the 319 x 1441
  cross-power samples gets the same weight, the surface is nearly flat
  (peaks about 0.01) and two of the five pairs peak at a wrong radius and
  angle (errors of 78 and 81 degrees); summing over the radii first
  averages that noise out (errors within 1.4 degrees).

Both compute the upsampled polar image's spectrum from the FFT of the base
samples (:func:`linear_upsampling_spectrum`): the same numbers as
interpolating first, tested against that.

Why the plain method locks to zero for small angles (the measured trap): the
linearly upsampled angle axis holds, above ``1 / angular_upsample`` of its
band, only images of the base samples; phase correlation gives those the same
weight as the real content, and they say "a whole number of base samples",
usually zero. The polar grid's own interpolation pattern lives at the highest
angular frequencies too. ``rotation_angular_cutoff`` keeps only the lower
angular frequencies. The remaining sensor-fixed structure (square border,
near range) is removed by the window (``window="disc"``,
``near_range_mask``), before the FFT.

Measured on the real Oxford pairs (true yaws 0.35-0.66 degrees), even with
these fixes this estimate is only good to about 0.3 degrees: between two
scans the magnitude spectrum changes with the scene itself (parallax,
occlusion, what enters and leaves the image). It is therefore used as the
coarse angle of a search on the translation peak
(``rotation_refinement="translation_peak"``, in the front end), which brings
the median error to 0.08 degrees.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from .fft import RealFFT
from .phasecorr import find_peak

#: angular sampling of the polar-warped magnitude before upsampling (radians)
BASE_ANGLE_STEP = np.pi / 720.0


def reddy_chatterji_highpass(shape: tuple[int, int]) -> NDArray[np.float32]:
    """``H = (1 - X)(2 - X)``, ``X = cos(pi u) cos(pi v)`` with ``u, v`` in
    cycles/pixel, laid out as an rfft2 half spectrum of an image of ``shape``."""
    v = np.fft.fftfreq(shape[0])[:, None]
    u = np.fft.rfftfreq(shape[1])[None, :]
    x = np.cos(np.pi * u) * np.cos(np.pi * v)
    return ((1.0 - x) * (2.0 - x)).astype(np.float32)


def linear_upsampling_spectrum(n_base: int, factor: int, n_freq: int) -> tuple[NDArray[np.intp], NDArray[np.bool_], NDArray[np.float32]]:
    """How the first ``n_freq`` DFT bins of a circular signal upsampled by
    ``factor`` with linear interpolation follow from the rfft of the
    ``n_base`` base samples: bin ``k`` is base bin ``k mod n_base``
    (conjugated where that lies in the upper half, the rfft keeping only the
    lower one) times the DFT of the triangle kernel ``1 - |j| / factor``.

    Why: upsampling is zero-insertion (the spectrum repeats ``factor`` times)
    followed by that kernel, so the signature needs an FFT of the base
    samples only - a quarter of the work at the paper's x4, and the same
    numbers as interpolating first.
    """
    k = np.arange(n_freq)
    folded = k % n_base
    upper = folded > n_base // 2
    index = np.where(upper, n_base - folded, folded)
    j = np.arange(1, factor)
    kernel = 1.0 + 2.0 * ((1.0 - j / factor)[None, :] * np.cos(2.0 * np.pi * np.outer(k, j) / (n_base * factor))).sum(axis=1)
    return index.astype(np.intp), upper[None, :], kernel.astype(np.float32)[None, :]


def upsample_angles_linear(polar: NDArray[np.floating], factor: int) -> NDArray[np.float32]:
    """The polar image with its (circular, last) angle axis upsampled by
    ``factor`` by linear interpolation, as the paper describes the step:
    sample ``factor * i + j`` is ``(1 - j / factor) p[i] + (j / factor) p[i + 1]``.
    The estimator never builds it (see :func:`linear_upsampling_spectrum`);
    it is the reference the shortcut is tested against."""
    polar = np.asarray(polar, dtype=np.float32)
    following = np.roll(polar, -1, axis=-1)
    steps = [(1.0 - j / factor) * polar + (j / factor) * following for j in range(factor)]
    return np.stack(steps, axis=-1).reshape(*polar.shape[:-1], polar.shape[-1] * factor).astype(np.float32)


#: the ways of phase-correlating the polar images (see the module docstring)
CORRELATIONS = ("2d", "radial_sum")


def _normalised(cross: NDArray[np.complexfloating], whitening: float) -> NDArray[np.complexfloating]:
    """The cross-power divided by its magnitude to the power ``whitening``
    (1: phase only), in place."""
    magnitude = np.abs(cross) + 1e-30
    cross /= magnitude if whitening == 1.0 else magnitude**whitening
    return cross


class RotationEstimator:
    """Per-image signature (polar magnitude, FFT along the angle axis) and the
    angle between two signatures. One per image size and configuration."""

    def __init__(
        self,
        size: int,
        *,
        high_pass: bool = True,
        angular_upsample: int = 4,
        angular_cutoff: float = 1.0,
        whitening: float = 1.0,
        peak_refinement: str = "none",
        fft_threads: int = 1,
        correlation: str = "radial_sum",
    ) -> None:
        if correlation not in CORRELATIONS:
            raise ValueError(f"unknown rotation correlation {correlation!r} (known: {', '.join(CORRELATIONS)})")
        self.size = size
        self.peak_refinement = peak_refinement
        self.whitening = whitening
        self.correlation = correlation
        self._highpass = reddy_chatterji_highpass((size, size)) if high_pass else None
        n_base = int(round(np.pi / BASE_ANGLE_STEP))
        radii = np.arange(1, size // 2, dtype=np.float64)
        angles = -np.pi / 2.0 + np.arange(n_base) * BASE_ANGLE_STEP
        r, a = np.meshgrid(radii, angles, indexing="ij")
        # half spectrum with its rows shifted: zero frequency at row size // 2
        self._map_col = (r * np.cos(a)).astype(np.float32)
        self._map_row = (size // 2 + r * np.sin(a)).astype(np.float32)
        n_up = n_base * angular_upsample
        self.n_angles = n_up
        n_freq = n_up // 2 + 1
        self._keep = max(2, int(round(angular_cutoff * n_freq)))
        self._base_index, self._conjugate, self._kernel = linear_upsampling_spectrum(n_base, angular_upsample, self._keep)
        if correlation == "2d":
            # the 2-D spectrum of the base samples; a column of the upsampled
            # spectrum taken from the conjugate half is, for a real image, the
            # conjugate of the base column at the negated radial frequency
            self._fft = RealFFT((radii.size, n_base), axes=(-2, -1), threads=fft_threads)
            mirrored = (-np.arange(radii.size)) % radii.size
            self._rows = np.where(self._conjugate, mirrored[:, None], np.arange(radii.size)[:, None])
            self._surface_fft = RealFFT((radii.size, n_up), axes=(-2, -1), threads=fft_threads)
        else:
            self._fft = RealFFT((radii.size, n_base), axes=(-1,), threads=fft_threads)
            self._line_fft = RealFFT((n_up,), axes=(-1,), threads=fft_threads)

    def polar(self, image_spectrum: NDArray[np.complexfloating]) -> NDArray[np.float32]:
        """The polar-warped (high-passed) FFT magnitude of an image (radius x
        base angle), given the image's rfft2 half spectrum."""
        magnitude = np.abs(image_spectrum).astype(np.float32)
        if self._highpass is not None:
            magnitude *= self._highpass
        shifted = np.fft.fftshift(magnitude, axes=0)
        return cv2.remap(shifted, self._map_col, self._map_row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def signature(self, image_spectrum: NDArray[np.complexfloating]) -> NDArray[np.complex64]:
        """The spectrum of the angle-upsampled polar image (computed once per
        scan): with ``"2d"`` its 2-D FFT, with ``"radial_sum"`` the FFT along
        the angle axis of every radius, the mean over the angles removed."""
        return self.polar_spectrum(self.polar(image_spectrum))

    def polar_spectrum(self, polar: NDArray[np.float32]) -> NDArray[np.complex64]:
        """:meth:`signature` of a ready polar image (radius x base angle)."""
        if self.correlation == "2d":
            spectrum = self._fft.forward(polar)[self._rows, self._base_index[None, :]]
        else:
            spectrum = self._fft.forward(polar)[:, self._base_index]
        np.conjugate(spectrum, out=spectrum, where=self._conjugate)
        spectrum *= self._kernel
        if self.correlation == "radial_sum":
            spectrum[:, 0] = 0.0  # the mean over the angles removed
        return spectrum

    def estimate(self, earlier: NDArray[np.complexfloating], later: NDArray[np.complexfloating]) -> tuple[float, float]:
        """(rotation in radians, counter-clockwise positive = the sensor turned
        left, in (-pi/2, pi/2]; peak height 0..1) from two signatures."""
        if self.correlation == "2d":
            cross = _normalised(later * np.conj(earlier), self.whitening)
            buffer = self._surface_fft.inverse_buffer
            buffer[...] = 0.0
            buffer[:, : self._keep] = cross
            peak = find_peak(self._surface_fft.inverse_view(), self.peak_refinement)
            angle_shift, column_magnitude = peak.shift[1], np.abs(cross).sum(axis=0)
            samples = cross.shape[0] * self.n_angles
        else:
            summed = _normalised((later * np.conj(earlier)).sum(axis=0), self.whitening)
            spectrum = np.zeros(self.n_angles // 2 + 1, np.complex64)
            spectrum[: self._keep] = summed
            peak = find_peak(self._line_fft.inverse(spectrum), self.peak_refinement)
            angle_shift, column_magnitude, samples = peak.shift[0], np.abs(summed), self.n_angles
        angle = angle_shift * np.pi / self.n_angles
        if angle <= -np.pi / 2.0:
            angle += np.pi
        return float(angle), _height(column_magnitude, peak.height, samples)


def _height(column_magnitude: NDArray[np.floating], raw_height: float, samples: int) -> float:
    """Peak height relative to that of a perfect match of the same spectrum
    (every component in phase): 1 = identical, about 0 = unrelated.
    ``column_magnitude`` is the cross-power magnitude per angular frequency
    (summed over the radial ones), ``samples`` the correlation surface's size."""
    perfect = (column_magnitude[0] + 2.0 * column_magnitude[1:].sum()) / samples
    return float(raw_height / perfect) if perfect > 0 else 0.0
