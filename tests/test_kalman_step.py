"""The compiled IMU-rate step (fdrio.fusion.kalman_step) against filterpy's
own predict and update, and the filter that uses it against one driven
through filterpy alone."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from fdrio.config import FdrioConfig
from fdrio.fusion.kalman_step import compile_step
from fdrio.fusion.model import WZ, process_noise, transition_matrix
from fdrio.presets import DEFAULT_PRESET, apply_preset


def _random_system(rng: np.random.Generator, n: int, m: int):
    def spd(size: int, scale: float) -> np.ndarray:
        a = rng.standard_normal((size, size))
        return scale * (a @ a.T) + 0.01 * np.eye(size)

    x = rng.standard_normal((n, 1))
    q1, q2, q3 = spd(n, 1e-2), spd(n, 1e-3), spd(n, 1e-4)
    h = rng.standard_normal((m, n))
    z = rng.standard_normal((m, 1))
    return x, spd(n, 1.0), q1, q2, q3, z, h, spd(m, 0.1)


def _filterpy_step(x, p, dt, rotating, q1, q2, q3, z, h, r):
    """The step's arguments through filterpy's own predict and update."""
    kf = KalmanFilter(dim_x=x.shape[0], dim_z=z.shape[0])
    kf.x, kf.P = x.copy(), p.copy()
    kf.predict(F=transition_matrix(x.shape[0], dt, x[WZ, 0] if rotating else 0.0), Q=process_noise(q1, q2, q3, dt))
    kf.update(z, R=r, H=h)
    return kf.x, kf.P


@pytest.mark.parametrize(("n", "m"), [(5, 3), (6, 3), (6, 4), (6, 1), (5, 2)])
@pytest.mark.parametrize("rotating", [False, True])
def test_step_equals_filterpy_predict_then_update(n, m, rotating):
    rng = np.random.default_rng(n * 10 + m)
    step = compile_step()
    for _ in range(20):
        x, p, q1, q2, q3, z, h, r = _random_system(rng, n, m)
        dt = float(rng.uniform(1e-3, 0.3))
        x_ref, p_ref = _filterpy_step(x, p, dt, rotating, q1, q2, q3, z, h, r)
        x_step, p_step = step(x, p, dt, rotating, q1, q2, q3, z, h, r)
        assert np.allclose(x_step, x_ref, rtol=1e-10, atol=1e-12)
        assert np.allclose(p_step, p_ref, rtol=1e-10, atol=1e-12)


def test_a_step_of_no_time_is_the_update_alone():
    """dt = 0 (the filter's first measurement): filterpy's update without a predict."""
    x, p, q1, q2, q3, z, h, r = _random_system(np.random.default_rng(5), 6, 4)
    kf = KalmanFilter(dim_x=6, dim_z=4)
    kf.x, kf.P = x.copy(), p.copy()
    kf.update(z, R=r, H=h)
    x_step, p_step = compile_step()(x, p, 0.0, True, q1, q2, q3, z, h, r)
    assert np.allclose(x_step, kf.x, rtol=1e-10, atol=1e-12)
    assert np.allclose(p_step, kf.P, rtol=1e-10, atol=1e-12)


def test_step_leaves_its_inputs_alone():
    arrays = _random_system(np.random.default_rng(3), 6, 3)
    copies = [a.copy() for a in arrays]
    x, p, q1, q2, q3, z, h, r = arrays
    compile_step()(x, p, 0.005, True, q1, q2, q3, z, h, r)
    assert all(np.array_equal(a, b) for a, b in zip(arrays, copies))


def test_inverse_pivots_where_the_leading_entry_is_zero():
    # S with a zero in its top-left corner: elimination without pivoting divides by zero
    zero = np.zeros((2, 2))
    r = np.array([[0.0, 1.0], [1.0, 0.0]])
    x_step, _ = compile_step()(np.zeros((2, 1)), zero, 0.0, False, zero, zero, zero, np.array([[1.0], [2.0]]), np.eye(2), r)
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

    reference_filter = kf_module.FusionFilter(config, 0.0)
    reference_filter._imu_step = _filterpy_step  # noqa: SLF001 - the step under test, swapped for filterpy's
    reference = drive(reference_filter)
    assert np.allclose(compiled, reference, rtol=1e-9, atol=1e-12)


def test_a_cached_step_that_disagrees_with_the_model_is_compiled_afresh(monkeypatch):
    """What a cache older than an edit of fdrio.fusion.model loads (numba sees
    edits to kalman_step.py only): a step that differs from the Python one."""
    from fdrio.fusion import kalman_step

    def stale(x, p, dt, rotating, q1, q2, q3, z, h, r):
        fresh_x, fresh_p = kalman_step._predict_update(x, p, dt, rotating, q1, q2, q3, z, h, r)
        return fresh_x + 1e-6, fresh_p

    monkeypatch.setattr(kalman_step, "compile_cached", lambda function, what, *args: stale)
    kalman_step.compile_step.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="differs from fdrio.fusion.model"):
            step = kalman_step.compile_step()
        probe = kalman_step._probe()
        assert step is not stale
        assert all(np.allclose(a, b, rtol=1e-12) for a, b in zip(step(*probe), kalman_step._predict_update(*probe)))
    finally:
        kalman_step.compile_step.cache_clear()  # later tests get the cached step again
