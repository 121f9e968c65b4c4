"""The compiled IMU-rate step (fdrio.fusion.kalman_step) against filterpy's
own predict and update, and the filter that uses it against one driven
through filterpy alone."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from fdrio.config import FdrioConfig
from fdrio.fusion.kalman_step import compile_step
from fdrio.presets import DEFAULT_PRESET, apply_preset


def _random_system(rng: np.random.Generator, n: int, m: int):
    a, b = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    x = rng.standard_normal((n, 1))
    p = a @ a.T + 0.1 * np.eye(n)
    f = np.eye(n) + 0.05 * rng.standard_normal((n, n))
    q = 1e-3 * (b @ b.T)
    h = rng.standard_normal((m, n))
    c = rng.standard_normal((m, m))
    r = c @ c.T + 0.01 * np.eye(m)
    z = rng.standard_normal((m, 1))
    return x, p, f, q, z, h, r


@pytest.mark.parametrize(("n", "m"), [(5, 3), (6, 3), (6, 4), (6, 1), (2, 2)])
def test_step_equals_filterpy_predict_then_update(n, m):
    rng = np.random.default_rng(n * 10 + m)
    step = compile_step()
    for _ in range(20):
        x, p, f, q, z, h, r = _random_system(rng, n, m)
        kf = KalmanFilter(dim_x=n, dim_z=m)
        kf.x, kf.P = x.copy(), p.copy()
        kf.predict(F=f, Q=q)
        kf.update(z, R=r, H=h)
        x_step, p_step = step(x, p, f, q, z, h, r)
        assert np.allclose(x_step, kf.x, rtol=1e-10, atol=1e-12)
        assert np.allclose(p_step, kf.P, rtol=1e-10, atol=1e-12)


def test_step_leaves_its_inputs_alone():
    x, p, f, q, z, h, r = _random_system(np.random.default_rng(3), 6, 3)
    copies = [a.copy() for a in (x, p, f, q, z, h, r)]
    compile_step()(x, p, f, q, z, h, r)
    assert all(np.array_equal(a, b) for a, b in zip((x, p, f, q, z, h, r), copies))


def test_inverse_pivots_where_the_leading_entry_is_zero():
    # S with a zero in its top-left corner: elimination without pivoting divides by zero
    h = np.eye(2)
    r = np.array([[0.0, 1.0], [1.0, 0.0]])
    x, p = np.zeros((2, 1)), np.zeros((2, 2))
    x_step, _ = compile_step()(x, p, np.eye(2), np.zeros((2, 2)), np.array([[1.0], [2.0]]), h, r)
    assert np.all(np.isfinite(x_step))


def test_filter_with_the_compiled_step_follows_a_filterpy_only_filter():
    """The default filter over a drive with a stop, once with the compiled step
    and once with filterpy's predict and update at every IMU sample."""
    from fdrio.fusion import kf as kf_module

    config = apply_preset(FdrioConfig(), DEFAULT_PRESET).kalman
    rng = np.random.default_rng(7)

    def drive(filt: kf_module.FusionFilter) -> np.ndarray:
        states, held = [], False
        for k in range(1, 2001):
            t = k * 0.005
            moving = not 800 <= k < 1400  # a 3 s stop
            filt.process_imu(t, 0.004 + (0.1 if moving else 0.0) + 1e-3 * rng.standard_normal(),
                             0.05 * rng.standard_normal(), 0.05 * rng.standard_normal())
            if k % 50 == 0:
                speed = 5.0 if moving else 0.0
                filt.process_radar(t, speed, 0.0, 0.1 if moving else 0.0, 1.0, pair_dt=0.25)
            states.append(np.concatenate([filt.state, [filt.gyro_bias]]))
            held |= filt.stationary
        assert held, "the drive's stop must exercise the held zero-rate update"
        return np.array(states)

    compiled = drive(kf_module.FusionFilter(config, 0.0))
    rng = np.random.default_rng(7)

    def filterpy_step(x, p, f, q, z, h, r):
        kf = KalmanFilter(dim_x=x.shape[0], dim_z=z.shape[0])
        kf.x, kf.P = x, p
        kf.predict(F=f, Q=q)
        kf.update(z, R=r, H=h)
        return kf.x, kf.P

    reference_filter = kf_module.FusionFilter(config, 0.0)
    reference_filter._imu_step = filterpy_step  # noqa: SLF001 - the step under test, swapped for filterpy's
    reference = drive(reference_filter)
    assert np.allclose(compiled, reference, rtol=1e-9, atol=1e-12)
