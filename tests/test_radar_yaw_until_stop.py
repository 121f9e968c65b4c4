"""The radar's own yaw before the first stop (``KalmanConfig.radar_yaw_until_stop``).

A drive that starts moving has no stop to learn the gyro bias from; the
default then fuses the radar's own de-skewed yaw (``own_wz``) on every
moving pair until a stop has taught the bias, and never after. Synthetic
streams: a gyro with a bias of 0.004 rad/s on a straight road, a radar whose
own yaw is the truth (0) or, after the stop, wildly wrong.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fdrio.config import FdrioConfig
from fdrio.fusion.kf import FusionFilter
from fdrio.presets import apply_preset

BIAS = 0.004
IMU_HZ = 100
PAIR_S = 0.25


def _default(**changes: object) -> FusionFilter:
    kalman = apply_preset(FdrioConfig(), "refined").kalman
    return FusionFilter(dataclasses.replace(kalman, **changes), 0.0)


def _drive(kf: FusionFilter, stops: list[tuple[float, float]], seconds: float, own_wz: float | None, after_stop_own_wz: float | None = None) -> None:
    """Straight road at 10 m/s, standing still over each (start, end) of
    ``stops``; the radar's own yaw ``own_wz`` on every pair (``after_stop_own_wz``
    once the first stop has ended), the gyro reading the bias plus noise."""
    rng = np.random.default_rng(5)
    n_pairs = int(seconds / PAIR_S)
    for k in range(1, n_pairs + 1):
        t_end = k * PAIR_S
        for i in range(int(PAIR_S * IMU_HZ)):
            t = t_end - PAIR_S + (i + 1) / IMU_HZ
            kf.process_imu(t, BIAS + rng.normal(0, 0.002), rng.normal(0, 0.05), rng.normal(0, 0.05))
        middle = t_end - PAIR_S / 2
        speed = 0.0 if any(a <= middle < b for a, b in stops) else 10.0
        own = own_wz if not stops or t_end < stops[0][1] else after_stop_own_wz
        turn_rate = BIAS  # the gyro's turn over the pair, bias and all
        kf.process_radar(t_end, speed, 0.0, turn_rate, 1.0, yaw_measured=False, pair_dt=PAIR_S, own_wz=own if speed > 0 else None)


def test_a_drive_that_starts_moving_learns_the_bias_from_the_radars_own_yaw() -> None:
    with_yaw, without = _default(), _default(radar_yaw_until_stop=False)
    for kf in (with_yaw, without):
        _drive(kf, [], 60.0, own_wz=0.0)
    assert abs(with_yaw.gyro_bias - BIAS) < 3e-4
    assert abs(without.gyro_bias) < 1e-4  # unobservable without a stop: it keeps its start, 0
    assert with_yaw.radar_yaw_until == float("inf") and not with_yaw.bias_learned


def test_fused_as_the_bias_each_pairs_own_yaw_teaches_it_as_much_as_its_noise_allows() -> None:
    """``radar_yaw_as_bias``: after 5 s (20 pairs) the bias's standard
    deviation is the radar yaw noise over the square root of 20, as for
    20 independent measurements of it (measured: 5.93e-4 against 5.81e-4;
    the random walk adds the rest); fused as the yaw rate instead, at the
    same noise (``radar_noise[2]``, 0.0026 rad/s), the filter's rate
    follows the gyro's samples and each pair taught the bias against one
    sample's noise: 2.0e-3 (measured), over three times as wide, and the
    estimate is farther off too."""
    same = apply_preset(FdrioConfig(), "refined").kalman.radar_noise[2]
    as_bias, as_rate = _default(radar_yaw_noise=same), _default(radar_yaw_as_bias=False)
    for kf in (as_bias, as_rate):
        _drive(kf, [], 5.0, own_wz=0.0)
    independent = as_bias._config.radar_yaw_noise / np.sqrt(5.0 / PAIR_S)
    assert np.sqrt(as_bias.gyro_bias_variance) == pytest.approx(independent, rel=0.05)
    assert np.sqrt(as_rate.gyro_bias_variance) > 3.0 * independent
    assert abs(as_bias.gyro_bias - BIAS) < 0.5 * abs(as_rate.gyro_bias - BIAS)


def test_after_the_first_stop_the_radars_own_yaw_is_ignored() -> None:
    """Moving, then a 3 s stop at 20 s: the bias is learned there, and a
    radar yaw 0.05 rad/s off afterwards changes nothing at all."""
    stops = [(20.0, 23.0)]
    wrong, none = _default(), _default()
    _drive(wrong, stops, 60.0, own_wz=0.0, after_stop_own_wz=0.05)
    _drive(none, stops, 60.0, own_wz=0.0, after_stop_own_wz=None)
    assert wrong.gyro_bias == none.gyro_bias and np.array_equal(wrong.state, none.state)
    assert abs(wrong.gyro_bias - BIAS) < 3e-4
    assert wrong.bias_learned and wrong.radar_yaw_until == pytest.approx(21.5, abs=PAIR_S)  # the stop counts after 1.5 s


def test_a_drive_that_starts_parked_never_wants_the_radars_own_yaw() -> None:
    kf = _default()
    _drive(kf, [(0.0, 3.0)], 20.0, own_wz=None)
    assert kf.bias_learned and kf.radar_yaw_until is None and not kf.wants_radar_yaw


def test_a_resumed_fusion_keeps_whether_the_bias_was_learned() -> None:
    kf = _default()
    kf.resume(10.0, np.zeros(5), gyro_bias=BIAS, gyro_bias_variance=1e-8, bias_learned=True)
    assert kf.bias_learned and not kf.wants_radar_yaw
    fresh = _default()
    fresh.resume(10.0, np.zeros(5), gyro_bias=0.0, gyro_bias_variance=1e-4)
    assert fresh.wants_radar_yaw
