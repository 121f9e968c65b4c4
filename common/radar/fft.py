"""Real 2-D / 1-D FFTs with pyfftw plans that are planned once and reused.

Why pyfftw and cached plans: every radar scan needs a forward FFT of its
image, and every pair an inverse one, on the same shapes for the whole run.
Planning once per shape (and keeping FFTW's wisdom process-wide) makes each
call a plain execution. One thread is the default: the scan pipeline gets its
parallelism from worker processes, not from threads inside one FFT.

An :class:`RealFFT` object owns its aligned buffers and is not thread-safe;
each worker process builds its own (plans do not pickle). Data is always
copied into the plans' own input arrays: calling a pyfftw plan with an array
of the right alignment would make that array the plan's input from then on
(and the inverse real FFT destroys its input), so a later copy-free call
would overwrite the caller's data.
"""

from __future__ import annotations

import numpy as np
import pyfftw
import pyfftw.builders
from numpy.typing import NDArray

#: FFTW planning effort. Measured here (640 x 640 and 319 x 2880 real FFTs):
#: FFTW_MEASURE took 2-3 s to plan each shape and ran no faster than
#: FFTW_ESTIMATE, which plans in milliseconds (a one-shot ``fdrio register``
#: must not wait seconds for plans)
PLANNER_EFFORT = "FFTW_ESTIMATE"


class RealFFT:
    """Forward and inverse real FFT over the last ``ndim`` axes of one fixed shape."""

    def __init__(self, shape: tuple[int, ...], axes: tuple[int, ...] = (-2, -1), threads: int = 1) -> None:
        self.shape = tuple(shape)
        self.axes = axes
        real = pyfftw.empty_aligned(self.shape, dtype="float32")
        self._forward = pyfftw.builders.rfftn(
            real, axes=axes, threads=threads, planner_effort=PLANNER_EFFORT, auto_align_input=True
        )
        spectrum = pyfftw.empty_aligned(self._forward.output_shape, dtype="complex64")
        self._inverse = pyfftw.builders.irfftn(
            spectrum,
            s=[self.shape[a] for a in axes],
            axes=axes,
            threads=threads,
            planner_effort=PLANNER_EFFORT,
            auto_align_input=True,
        )

    @property
    def spectrum_shape(self) -> tuple[int, ...]:
        return tuple(self._forward.output_shape)

    def forward(self, data: NDArray[np.floating]) -> NDArray[np.complex64]:
        """Half spectrum (last transformed axis 0..n/2) of ``data``; a new array."""
        if data.shape != self.shape:
            raise ValueError(f"FFT planned for shape {self.shape}, got {data.shape}")
        self._forward.input_array[...] = data
        return self._forward().copy()

    def forward_view(self, data: NDArray[np.floating], window: NDArray[np.floating] | None = None) -> NDArray[np.complex64]:
        """Half spectrum of ``data * window`` without copies: the product is
        written straight into the plan's input and the result is the plan's
        own output buffer, overwritten by the next call. The hot path of the
        angle search, which correlates several turned images per pair."""
        if data.shape != self.shape:
            raise ValueError(f"FFT planned for shape {self.shape}, got {data.shape}")
        if window is None:
            self._forward.input_array[...] = data
        else:
            np.multiply(data, window, out=self._forward.input_array)
        return self._forward()

    @property
    def inverse_buffer(self) -> NDArray[np.complex64]:
        """The inverse plan's input: fill it, then call :meth:`inverse_view`."""
        return self._inverse.input_array

    def inverse_view(self) -> NDArray[np.float32]:
        """Inverse FFT of :attr:`inverse_buffer` (which it destroys), as the
        plan's own output buffer, overwritten by the next call."""
        return self._inverse()

    def inverse(self, spectrum: NDArray[np.complexfloating]) -> NDArray[np.float32]:
        """Real signal of a half spectrum (normalised as numpy's irfftn); a new array."""
        if spectrum.shape != self.spectrum_shape:
            raise ValueError(f"inverse FFT planned for spectrum shape {self.spectrum_shape}, got {spectrum.shape}")
        self._inverse.input_array[...] = spectrum
        return self._inverse().copy()
