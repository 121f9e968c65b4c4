"""Translation between two radar images once their rotation is known.

The later image is turned back by the rotation in the spatial domain
(cv2.warpAffine about the sensor, the image centre), windowed, and phase
correlated against the earlier one, whose spectrum was computed once when the
scan was prepared. The peak gives the shift in pixels.

Geometry (image up = +x forward, right = the radar's right = -y left): when
the sensor moves by ``(dx, dy)`` (FLU, metres) between the scans, the scene
of the turned-back later image is the earlier one moved by ``(+dx, +dy) /
resolution`` pixels along (rows, columns): driving forward moves the scene
down the image, moving left moves it right. So ``dx = row_shift *
resolution`` and ``dy = column_shift * resolution``.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from .fft import RealFFT
from .phasecorr import Peak, cross_power, find_peak, gaussian_lowpass, spectrum_weight_norm


#: the cv2 flags of the interpolations offered for turning (and de-skewing) images
INTERPOLATION = {"linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


def turn_image(image: NDArray[np.float32], angle: float, interpolation: str = "linear") -> NDArray[np.float32]:
    """The image turned counter-clockwise on screen by ``angle`` radians about
    its centre (the sensor): undoes a counter-clockwise (left) turn of the
    sensor, which turns the scene clockwise in the image. ``interpolation``
    is "linear" or "cubic"."""
    if interpolation not in INTERPOLATION:
        raise ValueError(f"unknown interpolation {interpolation!r} (known: {', '.join(INTERPOLATION)})")
    size = image.shape[0]
    c = (size - 1) / 2.0
    m = cv2.getRotationMatrix2D((c, c), float(np.degrees(angle)), 1.0)
    return cv2.warpAffine(
        image, m, (image.shape[1], size), flags=INTERPOLATION[interpolation], borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
    )


class TranslationEstimator:
    """Windowed spectra of images and the shift between two of them."""

    def __init__(self, size: int, window: NDArray[np.float32] | None, *, lowpass: float = 0.0, peak_refinement: str = "none", fft_threads: int = 1) -> None:
        self.size = size
        self.window = window
        self.peak_refinement = peak_refinement
        self.fft = RealFFT((size, size), threads=fft_threads)
        if lowpass > 0:
            self._weight: NDArray[np.float32] | None = gaussian_lowpass((size, size), lowpass)
            self._norm = spectrum_weight_norm(self._weight, size)
        else:
            self._weight = None
            self._norm = 1.0

    def spectrum(self, image: NDArray[np.float32]) -> NDArray[np.complex64]:
        """rfft2 of the windowed image (a new array: it is kept with the scan)."""
        return self.fft.forward_view(image, self.window).copy()

    def correlate(self, earlier_spectrum: NDArray[np.complexfloating], later_turned: NDArray[np.float32], refinement: str | None = None) -> Peak:
        """Peak of the phase correlation of the (turned-back) later image against
        the earlier spectrum: shift (rows, columns) in pixels and height, where
        1 means the two windowed images are the same up to the shift."""
        return self.correlate_spectra(earlier_spectrum, self.fft.forward_view(later_turned, self.window), refinement)

    def correlate_spectra(self, earlier_spectrum: NDArray[np.complexfloating], later_spectrum: NDArray[np.complexfloating], refinement: str | None = None) -> Peak:
        """As :meth:`correlate`, for a later image whose windowed spectrum is
        made already (:meth:`spectrum`): an image rendered at the turn the
        pair needs."""
        cross_power(earlier_spectrum, later_spectrum, self._weight, out=self.fft.inverse_buffer)
        surface = self.fft.inverse_view()
        peak = find_peak(surface, self.peak_refinement if refinement is None else refinement)
        return Peak(peak.shift, peak.height / self._norm)
