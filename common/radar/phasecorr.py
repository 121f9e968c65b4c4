"""Phase correlation primitives: normalised cross-power, peak location, windows.

Why separate from the rotation and translation steps: both steps are the same
operation (``PC = Fb Fa* / |Fb Fa*|``, shift = argmax of its inverse FFT) on
different signals, and the details that decide accuracy - how the cross-power
is weighted, how the peak is refined below one sample, what "quality" means -
must be the same, tested once.

Sign convention: for ``b(n) = a(n - s)`` (b is a shifted by ``s`` samples),
the peak of ``irfft(cross_power(Fa, Fb))`` sits at ``+s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating]
ComplexArray = NDArray[np.complexfloating]

_EPS = 1e-12


def cross_power(
    fa: ComplexArray, fb: ComplexArray, weight: FloatArray | None = None, out: NDArray[np.complex64] | None = None
) -> NDArray[np.complex64]:
    """Phase-only cross-power spectrum of ``b`` against ``a``, optionally weighted.

    A weight that sums to the number of spectrum samples keeps the peak of a
    perfect match at 1 (see :func:`spectrum_weight_norm`). ``out`` (complex64,
    the spectra's shape) receives the result in place, e.g. an inverse FFT
    plan's input buffer.
    """
    if out is None:
        out = np.empty(np.broadcast_shapes(fa.shape, fb.shape), np.complex64)
    np.multiply(fb, np.conj(fa), out=out)
    # one real factor per sample, weight / magnitude: dividing the complex
    # array by the magnitude instead took three times as long
    factor = np.abs(out)
    factor += _EPS
    if weight is None:
        np.reciprocal(factor, out=factor)
    else:
        np.divide(weight, factor, out=factor)
    np.multiply(out, factor, out=out)
    return out


def spectrum_weight_norm(weight: FloatArray, full_last_axis: int) -> float:
    """Sum of a half-spectrum (rfft layout) weight over the FULL spectrum.

    The inverse real FFT of a unit-magnitude spectrum that is a pure shift has
    a peak of exactly 1; a weighted one has ``sum(weight) / size`` over the full
    spectrum. Dividing by this makes the quality of a perfect match 1 whatever
    the weighting. The half spectrum holds the columns 1..n/2-1 twice in the
    full one.
    """
    n = full_last_axis
    inner_end = n // 2 if n % 2 == 0 else n // 2 + 1
    doubled = weight[..., 1:inner_end].sum()
    total = weight.sum() + doubled
    return float(total / (np.prod(weight.shape[:-1]) * n))


@dataclass(frozen=True)
class Peak:
    """The location of a correlation peak, in samples, signed (wrapped to
    ``(-n/2, n/2]``), and its height."""

    shift: tuple[float, ...]
    height: float


def parabola_vertex(left: float, centre: float, right: float, limit: float = 0.5) -> float:
    """Vertex of the parabola through three equally spaced samples, in sample
    steps from the centre, clamped to ``+-limit`` (a flat or non-peaked triple
    gives 0). ``limit`` 0.5 suits a centre that is the highest sample; a
    wider one lets a triple around a predicted peak move further."""
    denom = left - 2.0 * centre + right
    if denom >= 0.0:
        return 0.0
    return float(np.clip(0.5 * (left - right) / denom, -limit, limit))


def _gaussian_offset(left: float, centre: float, right: float) -> float:
    """Vertex of the parabola through the logs of three samples (exact for a
    Gaussian peak); falls back to the plain parabola when a sample is not
    positive."""
    if min(left, centre, right) <= 0.0:
        return parabola_vertex(left, centre, right)
    return parabola_vertex(float(np.log(left)), float(np.log(centre)), float(np.log(right)))


_REFINERS = {"parabolic": parabola_vertex, "gaussian": _gaussian_offset}


def find_peak(surface: FloatArray, refinement: str = "none") -> Peak:
    """Highest sample of a circular correlation surface (1-D or 2-D).

    ``refinement`` ("parabolic" or "gaussian") fits the peak and its two
    neighbours along each axis (circularly), independently per axis.
    """
    if refinement != "none" and refinement not in _REFINERS:
        raise ValueError(f"unknown peak refinement {refinement!r} (known: none, {', '.join(_REFINERS)})")
    index = np.unravel_index(int(np.argmax(surface)), surface.shape)
    height = float(surface[index])
    shift = []
    for axis, i in enumerate(index):
        n = surface.shape[axis]
        offset = 0.0
        if refinement != "none":
            lo = list(index)
            hi = list(index)
            lo[axis] = (i - 1) % n
            hi[axis] = (i + 1) % n
            offset = _REFINERS[refinement](float(surface[tuple(lo)]), height, float(surface[tuple(hi)]))
        s = i + offset
        if s > n / 2.0:
            s -= n
        shift.append(float(s))
    return Peak(tuple(shift), height)


def gaussian_lowpass(shape: tuple[int, int], sigma: float) -> NDArray[np.float32]:
    """Gaussian weight over a 2-D half spectrum (rfft2 layout) of an image of
    ``shape``; ``sigma`` in cycles per pixel."""
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.rfftfreq(shape[1])[None, :]
    return np.exp(-(fx * fx + fy * fy) / (2.0 * sigma * sigma)).astype(np.float32)


def disc_window(size: int, inner_px: float, outer_px: float, taper_px: float) -> NDArray[np.float32]:
    """Raised-cosine annulus around the image centre: 1 between ``inner_px +
    taper_px`` and ``outer_px - taper_px``, falling smoothly to 0 at both radii.

    Rotation invariant, unlike a separable Hann window, so the window itself
    does not prefer zero rotation.
    """
    c = (size - 1) / 2.0
    yy, xx = np.mgrid[:size, :size]
    r = np.hypot(yy - c, xx - c)
    ramp = np.clip((outer_px - r) / taper_px, 0.0, 1.0) * np.clip((r - inner_px) / taper_px, 0.0, 1.0)
    return (0.5 - 0.5 * np.cos(np.pi * ramp)).astype(np.float32)


def hann_window(size: int) -> NDArray[np.float32]:
    """Separable 2-D Hann window."""
    w = np.hanning(size)
    return np.outer(w, w).astype(np.float32)
