"""The 5-state Kalman filter: equations against hand-computed numbers, bias
handling, covariance health and tracking of known motions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdrio.config import KalmanConfig
from fdrio.fusion.kf import FusionFilter, quality_noise_scale, small_inverse


def run_constant_motion(kf: FusionFilter, seconds: float, radar: tuple[float, float, float],
                        imu: tuple[float, float, float], imu_hz: int = 100, radar_hz: int = 4) -> None:
    """Feed noise-free measurements of one constant motion in time order."""
    n = int(seconds * imu_hz)
    per_scan = imu_hz // radar_hz
    for k in range(1, n + 1):
        t = k / imu_hz
        kf.process_imu(t, *imu)
        if k % per_scan == 0:
            kf.process_radar(t, *radar, quality=1.0)


def test_first_imu_update_matches_hand_numbers():
    # P0 diagonal, so each channel is a scalar update: K = p / (p + r).
    kf = FusionFilter(KalmanConfig(), t0=0.0)
    kf.process_imu(0.0, wz=0.1, ax=1.0, ay=0.0)
    k_wz = 0.01 / (0.01 + 1e-4)
    k_ax = 1.0 / (1.0 + 0.09)
    assert kf.state == pytest.approx([0.0, 0.0, 0.1 * k_wz, k_ax, 0.0], abs=1e-12)
    assert np.diag(kf.covariance) == pytest.approx(
        [1.0, 1.0, 0.01 * (1 - k_wz), 1.0 * (1 - k_ax), 1.0 * (1 - k_ax)], abs=1e-12)
    assert kf.time == 0.0


def test_transition_and_process_noise_match_hand_numbers():
    kf = FusionFilter(KalmanConfig(process_noise=(0.5, 0.4, 0.05, 2.0, 3.0)))
    f = kf.transition(0.1)
    assert f[0, 3] == f[1, 4] == pytest.approx(0.1)
    assert np.count_nonzero(f - np.eye(5)) == 2
    q = kf.process_covariance(0.1)
    assert q[0, 0] == pytest.approx(0.5 * 0.1 + 2.0 * 0.1**3 / 3)
    assert q[1, 1] == pytest.approx(0.4 * 0.1 + 3.0 * 0.1**3 / 3)
    assert q[2, 2] == pytest.approx(0.05 * 0.1)
    assert q[0, 3] == q[3, 0] == pytest.approx(2.0 * 0.1**2 / 2)
    assert q[4, 4] == pytest.approx(3.0 * 0.1)
    assert q[0, 1] == q[2, 3] == 0.0


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_small_inverse_is_numpys(n):
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))
    m = a @ a.T + n * np.eye(n)  # an innovation covariance: symmetric positive definite
    np.testing.assert_allclose(small_inverse(m), np.linalg.inv(m), rtol=1e-12, atol=1e-14)
    skew = rng.normal(size=(n, n)) + 3 * np.eye(n)  # and not only symmetric ones
    np.testing.assert_allclose(small_inverse(skew) @ skew, np.eye(n), rtol=0, atol=1e-12)


def test_predict_then_radar_update_matches_textbook_equations():
    cfg = KalmanConfig()
    kf = FusionFilter(cfg, t0=0.0)
    kf.process_imu(0.0, 0.1, 1.0, 0.0)
    x, p = kf.state.copy(), kf.covariance.copy()
    kf.process_radar(0.1, 2.0, 0.5, 0.2, quality=1.0)
    # the standard equations, written out independently of filterpy
    f = np.eye(5)
    f[0, 3] = f[1, 4] = 0.1
    q = kf.process_covariance(0.1)
    x_pred, p_pred = f @ x, f @ p @ f.T + q
    assert x_pred[0] == pytest.approx(0.1 * x[3])  # vx gained ax * dt
    h = np.zeros((3, 5))
    h[0, 0] = h[1, 1] = h[2, 2] = 1.0
    r = np.diag(np.square(cfg.radar_noise))
    k = p_pred @ h.T @ np.linalg.inv(h @ p_pred @ h.T + r)
    x_post = x_pred + k @ (np.array([2.0, 0.5, 0.2]) - h @ x_pred)
    p_post = (np.eye(5) - k @ h) @ p_pred
    assert kf.state == pytest.approx(x_post, abs=1e-12)
    # Joseph form (the filter's) and the simple (I-KH)P agree when well conditioned
    assert kf.covariance == pytest.approx(p_post, abs=1e-12)
    assert kf.time == 0.1


def test_configured_gyro_bias_is_removed_exactly():
    bias, true_wz = 0.02, 0.05
    kf = FusionFilter(KalmanConfig(gyro_bias=bias), t0=0.0)
    plain = FusionFilter(KalmanConfig(), t0=0.0)
    for k in range(1, 1001):
        kf.process_imu(k / 100, true_wz + bias, 0.0, 0.0)
        plain.process_imu(k / 100, true_wz + bias, 0.0, 0.0)
    assert kf.state[2] == pytest.approx(true_wz, abs=1e-9)
    assert plain.state[2] == pytest.approx(true_wz + bias, abs=1e-9)
    assert kf.gyro_bias == bias


def test_estimated_gyro_bias_converges_from_radar_yaw_rate():
    bias, true_wz = 0.02, 0.05
    cfg = KalmanConfig(estimate_gyro_bias=True, gyro_bias_initial_std=0.05)
    kf = FusionFilter(cfg, t0=0.0)
    run_constant_motion(kf, 120.0, radar=(5.0, 0.0, true_wz), imu=(true_wz + bias, 0.0, 0.0))
    assert kf.gyro_bias == pytest.approx(bias, abs=5e-4)
    assert kf.state[2] == pytest.approx(true_wz, abs=5e-4)
    assert kf.state.shape == (5,) and kf.covariance.shape == (5, 5)


def test_covariance_stays_symmetric_positive_definite():
    rng = np.random.default_rng(7)
    kf = FusionFilter(KalmanConfig(estimate_gyro_bias=True, adaptive_radar_noise=True, rotating_frame=True), 0.0)
    t = 0.0
    for k in range(2000):
        t += rng.uniform(0.001, 0.02)
        if k % 25 == 0:
            kf.process_radar(t, *rng.normal(5.0, 1.0, 3), quality=rng.uniform(0.05, 1.0))
        else:
            kf.process_imu(t, *rng.normal(0.0, 0.5, 3))
        p = kf.covariance
        assert np.allclose(p, p.T, rtol=0, atol=1e-12)
        assert np.linalg.eigvalsh(p).min() > 0.0


def test_constant_velocity_and_turn_rate_are_tracked():
    kf = FusionFilter(KalmanConfig(), t0=0.0)
    run_constant_motion(kf, 10.0, radar=(10.0, -0.5, 0.1), imu=(0.1, 0.0, 0.0))
    assert kf.state == pytest.approx([10.0, -0.5, 0.1, 0.0, 0.0], abs=1e-3)


def test_rotating_frame_keeps_centripetal_acceleration_out_of_vy():
    # A real accelerometer in a steady turn reads ay = wz * vx.
    motion = dict(radar=(10.0, 0.0, 0.2), imu=(0.2, 0.0, 2.0))
    paper = FusionFilter(KalmanConfig(), t0=0.0)
    body = FusionFilter(KalmanConfig(rotating_frame=True), t0=0.0)
    run_constant_motion(paper, 10.0, **motion)
    run_constant_motion(body, 10.0, **motion)
    assert abs(body.state[1]) < 0.01
    assert abs(paper.state[1]) > 10 * abs(body.state[1])


def test_quality_noise_scale_mapping():
    assert quality_noise_scale(0.5, 0.5) == 1.0
    assert quality_noise_scale(0.25, 0.5) == pytest.approx(4.0)
    assert quality_noise_scale(1.0, 0.5) == pytest.approx(0.25)
    assert quality_noise_scale(0.001, 0.5) == 100.0
    assert quality_noise_scale(0.0, 0.5) == 100.0
    assert quality_noise_scale(float("nan"), 0.5) == 100.0


def test_adaptive_radar_noise_trusts_a_weak_peak_less():
    def step(adaptive: bool, last_quality: float) -> float:
        # a noisy radar, so that the gain has room to fall with the quality
        kf = FusionFilter(KalmanConfig(adaptive_radar_noise=adaptive, radar_noise=(0.25, 0.25, 0.05)), t0=0.0)
        for k in range(4):
            kf.process_radar(0.25 * k, 5.0, 0.0, 0.0, quality=0.8)
        before = kf.state[0]
        kf.process_radar(1.0, 8.0, 0.0, 0.0, quality=last_quality)
        return kf.state[0] - before

    plain = step(False, 0.2)
    assert step(True, 0.8) == pytest.approx(plain, rel=1e-12)  # typical quality: paper noise
    assert 0 < step(True, 0.2) < 0.5 * plain


def test_out_of_order_measurement_is_refused():
    kf = FusionFilter(KalmanConfig(), t0=1.0)
    kf.process_imu(2.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="older than the filter time"):
        kf.process_radar(1.5, 1.0, 0.0, 0.0, quality=1.0)


def test_paper_configuration_keeps_five_states():
    kf = FusionFilter(KalmanConfig())
    assert kf._kf.dim_x == 5  # noqa: SLF001 - the paper's filter, not a 6-state one
    assert np.isnan(kf.time)
    assert dataclasses.asdict(KalmanConfig())["rotating_frame"] is False


def test_zero_rate_update_learns_the_gyro_bias_at_a_stop_despite_a_biased_radar_yaw():
    """Standing still, the radar's yaw rate is ignored in favour of the exact
    zero: the bias comes out right even when the radar's yaw reading is off."""
    bias = 0.004
    radar_yaw_error = 0.01
    base = KalmanConfig(estimate_gyro_bias=True, gyro_bias_initial_std=0.01)
    with_stop = FusionFilter(dataclasses.replace(base, stationary_speed=0.05), t0=0.0)
    without = FusionFilter(base, t0=0.0)
    for kf in (with_stop, without):
        run_constant_motion(kf, 10.0, radar=(0.0, 0.0, radar_yaw_error), imu=(bias, 0.0, 0.0))
    assert with_stop.gyro_bias == pytest.approx(bias, abs=2e-4)
    assert abs(without.gyro_bias - bias) > 3e-3  # pulled by the radar's error
    assert abs(with_stop.state[2]) < 2e-4


def test_zero_rate_update_stays_out_of_the_way_while_moving():
    moving = FusionFilter(KalmanConfig(stationary_speed=0.05), t0=0.0)
    plain = FusionFilter(KalmanConfig(), t0=0.0)
    for kf in (moving, plain):
        run_constant_motion(kf, 5.0, radar=(5.0, 0.0, 0.1), imu=(0.1, 0.0, 0.0))
    np.testing.assert_array_equal(moving.state, plain.state)
