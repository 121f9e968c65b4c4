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
* phase correlation along the angle axis. The scale axis of the paper's 2-D
  correlation is dropped: consecutive scans share one scale, so the
  cross-power is summed over the radii (the zero-scale row) before it is
  normalised, which uses every radius as evidence for the same shift;
  ``rotation_whitening`` sets how far it is normalised (1 = phase only).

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
    ) -> None:
        self.size = size
        self.peak_refinement = peak_refinement
        self.whitening = whitening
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
        self._fft = RealFFT((radii.size, n_base), axes=(-1,), threads=fft_threads)
        self._line_fft = RealFFT((n_up,), axes=(-1,), threads=fft_threads)
        n_freq = n_up // 2 + 1
        self._keep = max(2, int(round(angular_cutoff * n_freq)))
        self._base_index, self._conjugate, self._kernel = linear_upsampling_spectrum(n_base, angular_upsample, self._keep)

    def signature(self, image_spectrum: NDArray[np.complexfloating]) -> NDArray[np.complex64]:
        """FFT along the angle axis of the polar-warped (high-passed) magnitude of
        an image, given the image's rfft2 half spectrum (computed once per scan)."""
        magnitude = np.abs(image_spectrum).astype(np.float32)
        if self._highpass is not None:
            magnitude *= self._highpass
        shifted = np.fft.fftshift(magnitude, axes=0)
        polar = cv2.remap(shifted, self._map_col, self._map_row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        base = self._fft.forward(polar)[:, self._base_index]
        np.conjugate(base, out=base, where=self._conjugate)
        base *= self._kernel
        base[:, 0] = 0.0  # the mean over the angles removed
        return base

    def estimate(self, earlier: NDArray[np.complexfloating], later: NDArray[np.complexfloating]) -> tuple[float, float]:
        """(rotation in radians, counter-clockwise positive = the sensor turned
        left, in (-pi/2, pi/2]; peak height 0..1) from two signatures."""
        summed = (later * np.conj(earlier)).sum(axis=0)
        summed /= (np.abs(summed) + 1e-30) ** self.whitening
        spectrum = np.zeros(self.n_angles // 2 + 1, np.complex64)
        spectrum[: self._keep] = summed
        line = self._line_fft.inverse(spectrum)
        peak = find_peak(line, self.peak_refinement)
        angle = peak.shift[0] * np.pi / self.n_angles
        if angle <= -np.pi / 2.0:
            angle += np.pi
        return float(angle), self._height(summed, peak.height)

    def _height(self, summed: NDArray[np.complexfloating], raw_height: float) -> float:
        """Peak height relative to that of a perfect match of the same spectrum
        (every component in phase): 1 = identical, about 0 = unrelated."""
        magnitude = np.abs(summed)
        perfect = (magnitude[0] + 2.0 * magnitude[1:].sum()) / self.n_angles
        return float(raw_height / perfect) if perfect > 0 else 0.0
