"""The Kalman filter's IMU-rate step (predict, then update), compiled.

Why: the filter takes an IMU sample 200 times a second, 50 times per radar
scan. filterpy's ``predict`` and ``update`` spend 60 to 85 us a call pair on
these 6 x 6 matrices in Python overhead (argument checks, a ``deepcopy`` of
``z``, copies of the prior and posterior), an eighth of the default's whole CPU
per scan. This module runs the same equations, in the same order, as
filterpy's ``KalmanFilter.predict`` (``x = F x``, ``P = F P F^T + Q``) and
``update`` (``K = P H^T S^-1``, Joseph form ``P = (I - K H) P (I - K H)^T +
K R K^T``) in one compiled call of a few microseconds, the transition and
the process noise built inside it from :mod:`fdrio.fusion.model`. The products are
plain loops: on matrices this small numba's BLAS and LAPACK calls cost more
in their set-up than in their arithmetic. filterpy still holds the state and
does every other update (radar pairs, stops, the bias from a stop); a test
pins this step to filterpy's on random systems.

Imported only where a filter is built: it imports numba (about 0.5 s of CPU).
"""

from __future__ import annotations

import functools
import warnings
from typing import Callable

import numpy as np
from numba.extending import register_jitable
from numpy.typing import NDArray

from ..compiled import compile_cached, compile_uncached
from .model import WZ, process_noise, transition_matrix

FloatArray = NDArray[np.float64]


@register_jitable
def _product(a: FloatArray, b: FloatArray, b_transposed: bool) -> FloatArray:
    """``a @ b``, or ``a @ b.T`` when ``b_transposed``."""
    rows, inner = a.shape
    cols = b.shape[0] if b_transposed else b.shape[1]
    out = np.zeros((rows, cols))
    for i in range(rows):
        for j in range(cols):
            total = 0.0
            for k in range(inner):
                total += a[i, k] * (b[j, k] if b_transposed else b[k, j])
            out[i, j] = total
    return out


@register_jitable
def _inverse(m: FloatArray) -> FloatArray:
    """Inverse by Gauss-Jordan elimination with partial pivoting (the
    innovation covariance: at most 4 x 4)."""
    n = m.shape[0]
    a = m.copy()
    out = np.eye(n)
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(a[row, col]) > abs(a[pivot, col]):
                pivot = row
        if pivot != col:
            for j in range(n):
                a[col, j], a[pivot, j] = a[pivot, j], a[col, j]
                out[col, j], out[pivot, j] = out[pivot, j], out[col, j]
        scale = 1.0 / a[col, col]
        for j in range(n):
            a[col, j] *= scale
            out[col, j] *= scale
        for row in range(n):
            if row != col:
                factor = a[row, col]
                for j in range(n):
                    a[row, j] -= factor * a[col, j]
                    out[row, j] -= factor * out[col, j]
    return out


_transition = register_jitable(transition_matrix)
_process_noise = register_jitable(process_noise)


def _predict_update(
    x: FloatArray, p: FloatArray, dt: float, rotating: bool, q1: FloatArray, q2: FloatArray, q3: FloatArray,
    z: FloatArray, h: FloatArray, r: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The posterior ``(x, P)`` after predicting over ``dt`` (the model of
    :mod:`fdrio.fusion.model`: rotating frame at the prior's yaw rate when
    ``rotating``, process noise from its coefficient matrices ``q1..q3``) and
    then updating with ``z = H x + v``, ``v ~ N(0, R)``; new arrays, the
    inputs are left as they were."""
    f = _transition(x.shape[0], dt, x[WZ, 0] if rotating else 0.0)
    x = _product(f, x, False)
    p = _product(_product(f, p, False), f, True) + _process_noise(q1, q2, q3, dt)
    pht = _product(p, h, True)
    k = _product(pht, _inverse(_product(h, pht, False) + r), False)
    x = x + _product(k, z - _product(h, x, False), False)
    i_kh = np.eye(x.shape[0]) - _product(k, h, False)
    p = _product(_product(i_kh, p, False), i_kh, True) + _product(_product(k, r, False), k, True)
    return x, p


def _probe() -> tuple:
    """Arguments of one typical call with distinct values (C-ordered float64
    matrices, the 6-state filter in the rotating frame): the warm-up, and
    the check of the compiled step against this module's Python."""
    n = 6
    ramp = np.arange(1.0, n * n + 1.0).reshape(n, n) / (n * n)
    spd = ramp @ ramp.T + np.eye(n)
    h = np.eye(3, n)
    h[0, n - 1] = 1.0
    return (np.linspace(0.5, 1.5, n).reshape(n, 1), spd, 0.01, True, 0.1 * spd, 0.01 * spd, 0.001 * spd,
            np.array([[0.2], [-0.3], [0.4]]), h, np.diag([1e-4, 0.09, 0.09]))


@functools.cache
def compile_step() -> Callable[..., tuple[FloatArray, FloatArray]]:
    """:func:`_predict_update` compiled (:func:`fdrio.compiled.compile_cached`),
    then checked against the same function run as Python on :func:`_probe`.
    Why: numba's cache notices edits to this file only, not to
    :mod:`fdrio.fusion.model`, whose formulas the step compiles in; a step
    loaded from a cache older than the model would silently differ from the
    filter's Python predicts, so a disagreement compiles it afresh, in
    memory, with a warning that says how to clear the cache."""
    probe = _probe()
    kernel = compile_cached(_predict_update, "Kalman IMU step", *probe)
    if _agrees(kernel, probe):
        return kernel
    warnings.warn(
        "the cached Kalman IMU step differs from fdrio.fusion.model (a cache older than an edit of it): "
        f"compiled afresh in memory; touch {__file__} or clear NUMBA_CACHE_DIR to refresh the cache",
        RuntimeWarning, stacklevel=2,
    )
    return compile_uncached(_predict_update, *probe)


def _agrees(kernel: Callable[..., tuple[FloatArray, FloatArray]], probe: tuple) -> bool:
    """Whether ``kernel`` gives what :func:`_predict_update` gives as Python."""
    compiled, python = kernel(*probe), _predict_update(*probe)
    return all(np.allclose(a, b, rtol=1e-12, atol=1e-15) for a, b in zip(compiled, python))
