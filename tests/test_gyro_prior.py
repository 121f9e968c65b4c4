"""The gyro as the rotation prior of the registration, and the filter and
integration changes that go with it: the gyro's integrated turn, a pair
registered at a known turn, the radar velocity as a mean over its pair, the
zero-rate update held through a stop, trapezoid integration, and radar-only
intervals integrated without a scan of lag."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fdrio.config import FdrioConfig, KalmanConfig
from fdrio.datasets.oxford import OxfordReader
from fdrio.evaluation.report import aligned_later_image
from fdrio.fusion.gyro import GyroIntegral
from fdrio.fusion.kf import FusionFilter
from fdrio.pipeline import Fusion, ImuEvent
from fdrio.radar.odometry import RadarFrontEnd, RadarMeasurement, Registration, refined_radar_config
from test_radar_odometry import RES, render_moved


# --- the gyro's integrated turn -------------------------------------------------
def test_turn_of_a_linear_rate_is_exact_between_any_two_instants() -> None:
    t = np.arange(0.0, 2.0, 0.005)
    wz = 0.1 + 0.2 * t
    whole = GyroIntegral.of(t, wz)
    pieces = GyroIntegral.of(t[:77], wz[:77])
    pieces.extend(t[77:], wz[77:])
    expected = 0.1 * (1.7 - 0.3123) + 0.1 * (1.7**2 - 0.3123**2)
    assert whole.turn(0.3123, 1.7) == pytest.approx(expected, abs=1e-12)
    assert pieces.turn(0.3123, 1.7) == pytest.approx(expected, abs=1e-12)


def test_turn_is_none_where_the_imu_does_not_cover_the_pair() -> None:
    t = np.r_[np.arange(0.0, 0.5, 0.005), np.arange(0.7, 2.0, 0.005)]  # a 0.2 s dropout
    gyro = GyroIntegral.of(t, np.ones_like(t))
    assert gyro.turn(0.1, 0.4) == pytest.approx(0.3)
    assert gyro.turn(0.4, 0.8) is None  # across the dropout
    assert gyro.turn(-0.1, 0.3) is None  # more than max_gap (0.05 s) before the first sample
    assert gyro.turn(1.9, 2.1) is None  # and after the last


def test_a_pair_just_beyond_the_clipped_imu_holds_the_edge_rate() -> None:
    # the IMU is clipped to the radar span: the first scan lies up to an IMU
    # period before the first sample, the last one after the last sample
    t = np.arange(0.004, 1.0, 0.01)
    wz = 0.3 + 0.1 * t
    gyro = GyroIntegral.of(t, wz)
    expected_inside = 0.3 * (0.5 - t[0]) + 0.05 * (0.5**2 - t[0] ** 2)
    assert gyro.turn(0.0, 0.5) == pytest.approx(wz[0] * t[0] + expected_inside, abs=1e-12)
    expected_end = 0.3 * (t[-1] - 0.5) + 0.05 * (t[-1] ** 2 - 0.25) + wz[-1] * (1.0 - t[-1])
    assert gyro.turn(0.5, 1.0) == pytest.approx(expected_end, abs=1e-12)
    assert gyro.turn(-0.05, 0.5) is None and gyro.turn(0.5, t[-1] + 0.051) is None


def test_samples_out_of_order_or_not_finite_are_dropped() -> None:
    gyro = GyroIntegral.of([0.0, 0.01, 0.02], [1.0, 1.0, 1.0])
    gyro.extend([0.015, 0.03, np.nan, 0.04], [50.0, 1.0, 1.0, np.nan])
    assert len(gyro) == 4
    assert gyro.turn(0.0, 0.03) == pytest.approx(0.03)


def test_forgetting_old_samples_keeps_the_newer_turns() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    gyro = GyroIntegral.of(t, np.sin(t))
    before = gyro.turn(6.0, 6.25)
    gyro.forget_before(5.0)
    assert len(gyro) < 600
    assert gyro.turn(6.0, 6.25) == pytest.approx(before, abs=1e-12)
    assert gyro.turn(4.0, 6.0) is None


# --- a pair registered at the gyro's turn ------------------------------------------
@pytest.fixture(scope="module")
def oxford_scan(oxford_tiny: Path):
    return next(OxfordReader(oxford_tiny).scans())


@pytest.mark.parametrize("motion", [(2.3, 0.15, 0.4), (-1.2, 0.6, -2.0), (4.0, 0.0, 0.0)])
def test_gyro_prior_pair_takes_the_turn_and_measures_the_translation(oxford_scan, motion) -> None:
    config = dataclasses.replace(refined_radar_config(), gyro_prior=True)
    front_end = RadarFrontEnd(config, RES)
    dx, dy, dyaw_deg = motion
    a = front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, 0.0), 0.0, 0.0, rotation=False)
    b = front_end.prepare_image(render_moved(oxford_scan, dx, dy, np.radians(dyaw_deg)), 0.25, 0.25, rotation=False)
    assert a.signature is None  # no rotation step was prepared for
    registration = front_end.register(a, b, turn=np.radians(dyaw_deg))
    assert registration.rotation_source == "gyro"
    assert registration.dyaw == np.radians(dyaw_deg)
    # the same sub-pixel translation accuracy as the radar's own rotation path
    assert registration.dx == pytest.approx(dx, abs=0.015 * RES)
    assert registration.dy == pytest.approx(dy, abs=0.015 * RES)


@pytest.mark.parametrize("heading", [0.3, -1.1])
@pytest.mark.parametrize("motion", [(2.3, 0.15, 0.4), (-1.2, 0.6, -2.0)])
def test_a_pair_rendered_at_its_headings_measures_the_translation_in_the_earlier_frame(oxford_scan, motion, heading) -> None:
    """Images turned by their headings (the earlier's, and the earlier's plus
    the gyro's turn: the views of sensors turned the other way) need no turn
    in the registration, and the shift comes back in the earlier scan's
    frame, as accurate as the unturned pair's above."""
    config = dataclasses.replace(refined_radar_config(), gyro_prior=True)
    front_end = RadarFrontEnd(config, RES)
    dx, dy, dyaw_deg = motion
    turn = np.radians(dyaw_deg)
    a = front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, -heading), 0.0, 0.0, rotation=False, heading=heading)
    b = front_end.prepare_image(render_moved(oxford_scan, dx, dy, -heading), 0.25, 0.25, rotation=False, heading=heading + turn)
    registration = front_end.register(a, b, turn=turn)
    assert registration.dyaw == turn and registration.rotation_source == "gyro"
    assert registration.dx == pytest.approx(dx, abs=0.015 * RES)
    assert registration.dy == pytest.approx(dy, abs=0.015 * RES)


def test_a_later_scan_rendered_at_another_heading_is_turned_by_what_is_left(oxford_scan) -> None:
    """A sweep that could not be rendered turned (uneven azimuths) is
    prepared unturned; the registration turns it by the gyro's turn less
    the headings' difference, and the result is the unturned pair's."""
    config = dataclasses.replace(refined_radar_config(), gyro_prior=True)
    front_end = RadarFrontEnd(config, RES)
    turn = np.radians(0.8)
    plain = front_end.register(
        front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, 0.0), 0.0, 0.0, rotation=False),
        front_end.prepare_image(render_moved(oxford_scan, 1.5, 0.2, turn), 0.25, 0.25, rotation=False),
        turn=turn,
    )
    a = front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, -0.2), 0.0, 0.0, rotation=False, heading=0.2)
    b = front_end.prepare_image(render_moved(oxford_scan, 1.5, 0.2, turn), 0.25, 0.25, rotation=False)
    mixed = front_end.register(a, b, turn=turn)
    assert mixed.dx == pytest.approx(plain.dx, abs=0.02 * RES) and mixed.dy == pytest.approx(plain.dy, abs=0.02 * RES)
    assert mixed.dx == pytest.approx(1.5, abs=0.015 * RES) and mixed.dy == pytest.approx(0.2, abs=0.015 * RES)


@pytest.mark.parametrize("heading", [0.0, 0.7])
def test_the_registration_figure_aligns_a_pair_rendered_at_its_headings(oxford_scan, heading) -> None:
    config = dataclasses.replace(refined_radar_config(), gyro_prior=True)
    front_end = RadarFrontEnd(config, RES)
    turn = np.radians(3.0)
    a = front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, -heading), 0.0, 0.0, rotation=False, heading=heading)
    b = front_end.prepare_image(render_moved(oxford_scan, 2.0, 0.5, -heading), 0.25, 0.25, rotation=False, heading=heading + turn)
    aligned = aligned_later_image(a, b, front_end.register(a, b, turn=turn), RES)
    yy, xx = np.mgrid[: a.image.shape[0], : a.image.shape[1]]
    inside = np.hypot(yy - a.image.shape[0] / 2, xx - a.image.shape[1] / 2) < 250
    unaligned_error = np.abs(b.image - a.image)[inside].mean()
    assert np.abs(aligned - a.image)[inside].mean() < 0.5 * unaligned_error


def test_without_a_turn_the_radar_measures_the_rotation_on_demand(oxford_scan) -> None:
    config = dataclasses.replace(refined_radar_config(), gyro_prior=True)
    front_end = RadarFrontEnd(config, RES)
    a = front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, 0.0), 0.0, 0.0, rotation=False)
    b = front_end.prepare_image(render_moved(oxford_scan, 1.0, 0.0, np.radians(0.6)), 0.25, 0.25, rotation=False)
    registration = front_end.register(a, b, turn=None)
    assert registration.rotation_source == "radar"
    assert np.degrees(registration.dyaw) == pytest.approx(0.6, abs=0.025)


def test_the_paper_configuration_ignores_the_gyro_turn(oxford_scan) -> None:
    front_end = RadarFrontEnd(FdrioConfig().radar, RES)
    a = front_end.prepare_image(render_moved(oxford_scan, 0.0, 0.0, 0.0), 0.0, 0.0)
    b = front_end.prepare_image(render_moved(oxford_scan, 1.0, 0.0, np.radians(12.0)), 0.25, 0.25)
    registration = front_end.register(a, b, turn=0.0)
    assert registration.rotation_source == "radar"
    assert np.degrees(registration.dyaw) == pytest.approx(12.0, abs=0.5)


# --- the filter ----------------------------------------------------------------------
def _accelerating_run(config: KalmanConfig, accel: float = 2.0, seconds: float = 6.0) -> FusionFilter:
    """Constant forward acceleration from rest; the radar reports each pair's
    true MEAN velocity (displacement / dt), as registration does."""
    kf = FusionFilter(config, t0=0.0)
    dt_imu, dt_radar = 0.005, 0.25
    per_scan = int(round(dt_radar / dt_imu))
    for k in range(1, int(seconds / dt_imu) + 1):
        t = k * dt_imu
        kf.process_imu(t, 0.0, accel, 0.0)
        if k % per_scan == 0:
            mean = accel * (t - 0.5 * dt_radar)
            kf.process_radar(t, mean, 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=dt_radar)
    return kf


def test_radar_velocity_as_the_pair_mean_removes_the_half_pair_lag() -> None:
    accel, seconds = 2.0, 6.0
    lagging = _accelerating_run(KalmanConfig(), accel, seconds)
    mean = _accelerating_run(KalmanConfig(radar_mean_velocity=True), accel, seconds)
    # taken as the velocity at the later scan, it lags by about a * dt / 2 = 0.25 m/s
    assert accel * seconds - lagging.state[0] > 0.1
    assert mean.state[0] == pytest.approx(accel * seconds, abs=0.01)


def test_gyro_turn_measurement_leaves_the_yaw_rate_to_the_gyro() -> None:
    kf = FusionFilter(KalmanConfig(), t0=0.0)
    kf.process_imu(0.0, 0.2, 0.0, 0.0)
    wz_before = kf.state[2]
    kf.process_radar(0.0, 5.0, 0.0, -3.0, quality=1.0, yaw_measured=False)
    assert kf.state[2] == pytest.approx(wz_before, abs=1e-12)  # a wz of -3 was not fused
    assert kf.state[0] > 4.0


def test_zero_rate_held_through_a_stop_learns_the_bias_as_the_mean_gyro() -> None:
    rng = np.random.default_rng(3)
    bias, noise = 0.004, 0.002
    config = KalmanConfig(estimate_gyro_bias=True, stationary_speed=0.05, stationary_hold=True, imu_noise=(noise, 0.3, 0.3))
    kf = FusionFilter(config, t0=0.0)
    gyro = bias + noise * rng.standard_normal(1200)  # a 6 s stop at 200 Hz
    for k, g in enumerate(gyro, start=1):
        t = k * 0.005
        kf.process_imu(t, g, 0.0, 0.0)
        if k % 50 == 0:
            kf.process_radar(t, 0.0, 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
    held = abs(kf.gyro_bias - gyro[50:].mean())
    only_at_scans = FusionFilter(dataclasses.replace(config, stationary_hold=False), t0=0.0)
    for k, g in enumerate(gyro, start=1):
        only_at_scans.process_imu(k * 0.005, g, 0.0, 0.0)
        if k % 50 == 0:
            only_at_scans.process_radar(k * 0.005, 0.0, 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
    assert held < 3 * noise / np.sqrt(1150)
    assert abs(only_at_scans.gyro_bias - bias) > held


def test_moving_radar_ends_the_held_zero_rate() -> None:
    kf = FusionFilter(KalmanConfig(estimate_gyro_bias=True, stationary_speed=0.05, stationary_hold=True), t0=0.0)
    kf.process_radar(0.0, 0.0, 0.0, 0.0, quality=1.0)
    assert kf.stationary
    kf.process_radar(0.25, 3.0, 0.0, 0.0, quality=1.0)
    assert not kf.stationary



def _stop(config: KalmanConfig, seconds: float, true_wz: float, speeds=None, seed: int = 8) -> FusionFilter:
    """A standing (or crawling) vehicle for ``seconds`` at 200 Hz, radar pairs
    every 0.25 s reporting ``speeds`` (default 0), gyro = true rate + bias + noise."""
    rng = np.random.default_rng(seed)
    kf = FusionFilter(config, t0=0.0)
    n_pairs = int(round(seconds / 0.25))
    speeds = [0.0] * n_pairs if speeds is None else speeds
    for k in range(1, n_pairs * 50 + 1):
        t = k * 0.005
        kf.process_imu(t, true_wz + 0.004 + 0.002 * rng.standard_normal(), 0.0, 0.0)
        if k % 50 == 0:
            kf.process_radar(t, speeds[k // 50 - 1], 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
    return kf


GATED = KalmanConfig(estimate_gyro_bias=True, stationary_speed=0.05, stationary_hold=True, imu_noise=(0.002, 0.3, 0.3),
                     stationary_hold_after_s=1.5)


def test_a_rolling_stop_shorter_than_the_gate_teaches_the_bias_nothing() -> None:
    """A car slowing to a crawl in a turn (still turning at 3 mrad/s) for 1 s:
    without the gate the held zero rate turns that rotation into bias; with it,
    the bias stays where it was and the gyro's turn is kept."""
    ungated = _stop(dataclasses.replace(GATED, stationary_hold_after_s=0.0), 1.0, true_wz=-0.003)
    gated = _stop(GATED, 1.0, true_wz=-0.003)
    # the gyro reads 4 - 3 = 1 mrad/s; the bias starts at 0
    assert ungated.gyro_bias == pytest.approx(0.001, abs=3e-4)  # the turn taken for bias
    assert abs(gated.gyro_bias) < 1e-4  # the stop never counted
    assert not gated.stationary


def test_a_stop_that_lasts_learns_its_mean_gyro_from_its_start() -> None:
    kf = _stop(GATED, 5.0, true_wz=0.0)
    assert kf.stationary
    assert kf.gyro_bias == pytest.approx(0.004, abs=3 * 0.002 / np.sqrt(900))


def test_a_standstill_at_the_start_of_the_data_counts_at_once_and_from_its_first_sample() -> None:
    """A drive that starts with a 1 s standstill, shorter than the 1.5 s gate
    (the issue's held-out drive stood 1.5 s): parked, the car cannot be
    rolling through a turn, so the stop counts at once and its bias is the
    mean gyro from the first sample on; without the rule it never counts."""
    parked = _stop(dataclasses.replace(GATED, stationary_hold_at_start=True), 1.0, true_wz=0.0)
    assert parked.stationary
    assert parked.gyro_bias == pytest.approx(0.004, abs=3 * 0.002 / np.sqrt(200))
    waited = _stop(GATED, 1.0, true_wz=0.0)
    assert not waited.stationary and abs(waited.gyro_bias) < 1e-4


def test_once_the_vehicle_has_moved_a_stop_waits_for_the_gate_again() -> None:
    """1 s of driving, then a 1 s crawl in a turn: not a parked start, so the
    gate keeps the turn out of the bias with the rule on too."""
    config = dataclasses.replace(GATED, stationary_hold_at_start=True)
    kf = _stop(config, 2.0, true_wz=-0.003, speeds=[5.0] * 4 + [0.0] * 4)
    assert not kf.stationary and abs(kf.gyro_bias) < 1e-4


def test_one_noisy_radar_pair_does_not_cut_a_stop_in_two() -> None:
    speeds = [0.0] * 20
    speeds[4] = 0.07  # above stationary_speed, below twice it
    kf = _stop(GATED, 5.0, true_wz=0.0, speeds=speeds)
    assert kf.stationary and kf.gyro_bias == pytest.approx(0.004, abs=3 * 0.002 / np.sqrt(900))
    kf.process_radar(5.25, 0.2, 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
    assert not kf.stationary  # clearly moving ends it


def _pull_away_in_a_turn(config: KalmanConfig, seed: int = 8) -> FusionFilter:
    """A 5 s stop, then a car pulling away in a right turn: a pair creeping
    at 0.04 m/s (still), then one at 0.09 m/s (held by the exit hysteresis)
    over which the yaw rate ramps from 0 to -8 mrad/s, the gyro staying
    within the stop's spread; the next pair reads 0.3 m/s."""
    rng = np.random.default_rng(seed)
    kf = _stop(config, 5.0, true_wz=0.0, seed=seed)
    speeds = (0.04, 0.09, 0.3)
    for k in range(1, 151):
        t = 5.0 + k * 0.005
        true_wz = -0.008 * float(np.clip((k - 50) / 50, 0.0, 1.0))
        kf.process_imu(t, true_wz + 0.004 + 0.002 * rng.standard_normal(), 0.0, 0.0)
        if k % 50 == 0:
            kf.process_radar(t, speeds[k // 50 - 1], 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
    return kf


def test_pulling_away_in_a_turn_teaches_the_bias_nothing_with_the_rollback() -> None:
    """The held zero rate reads the slow start of the turn as bias; the
    rollback takes the bias back to the end of the last still pair, so it
    stays at the stop's mean gyro (4 mrad/s, to its noise)."""
    held = _pull_away_in_a_turn(GATED)
    rolled = _pull_away_in_a_turn(dataclasses.replace(GATED, stationary_rollback=True))
    assert not held.stationary and not rolled.stationary
    tolerance = 3 * 0.002 / np.sqrt(900)
    assert held.gyro_bias < 0.004 - tolerance  # the turn taken for bias
    assert rolled.gyro_bias == pytest.approx(0.004, abs=tolerance)
    assert np.all(np.linalg.eigvalsh(rolled._kf.P) > 0)  # the dropped cross-covariances leave P positive


def test_the_rollback_changes_nothing_while_the_stop_goes_on() -> None:
    """Saving the bias at each still pair does not change the filter: a stop
    that has not ended is the same with and without the rollback."""
    held = _stop(GATED, 5.0, true_wz=0.0)
    rolled = _stop(dataclasses.replace(GATED, stationary_rollback=True), 5.0, true_wz=0.0)
    assert rolled.gyro_bias == held.gyro_bias and np.array_equal(rolled.state, held.state)


# --- integration -----------------------------------------------------------------------
def _fusion(**kalman: object) -> Fusion:
    config = FdrioConfig()
    config.kalman = dataclasses.replace(config.kalman, **kalman)
    return Fusion(config, 0.0, (0.0, 0.0, 0.0))


def test_trapezoid_integrates_a_ramping_yaw_rate_without_the_hold_lag() -> None:
    """A yaw rate ramping at 0.5 rad/s^2 for 2 s: the heading is 1 rad."""
    results = {}
    for mode in ("hold", "trapezoid"):
        fusion = _fusion(integration=mode, imu_noise=(1e-4, 0.3, 0.3), process_noise=(0.5, 0.5, 50.0, 2.0, 2.0))
        for k in range(1, 401):
            t = k * 0.005
            state = fusion.on_imu(ImuEvent(k, t, 0.5 * t, 0.0, 0.0, 0))
        results[mode] = state.pose[2]
    assert results["trapezoid"] == pytest.approx(1.0, abs=2e-4)
    assert abs(results["hold"] - 1.0) > 5 * abs(results["trapezoid"] - 1.0)


def _radar(t: float, vx: float) -> RadarMeasurement:
    return RadarMeasurement(t, t - 0.25, vx, 0.0, 0.0, 1.0, Registration(vx * 0.25, 0.0, 0.0, 1.0), True)


def test_radar_only_intervals_are_integrated_without_a_scan_of_lag() -> None:
    fusion = _fusion(use_imu=False, radar_noise=(1e-3, 1e-3, 1e-3))
    fusion.on_radar(0.0, None)
    for k in range(1, 9):
        state = fusion.on_radar(0.25 * k, _radar(0.25 * k, 4.0))
    assert state.pose[0] == pytest.approx(8 * 0.25 * 4.0, rel=1e-3)  # not 7 scans' worth


# --- the default preset without an IMU ----------------------------------------------------
def test_default_preset_without_imu_falls_back_to_the_radar_rotation_on_real_pairs(oxford_tiny: Path) -> None:
    """Oxford has no IMU: every pair's rotation must then come from the radar,
    at the front end's measured accuracy (median yaw error <= 0.1 deg,
    translation <= 3.5 % of the step)."""
    import csv

    from fdrio.datasets.oxford import frd_to_flu
    from fdrio.pipeline import run_offline
    from fdrio.presets import DEFAULT_PRESET, apply_preset

    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    assert config.radar.gyro_prior
    result = run_offline(OxfordReader(oxford_tiny), config, workers=1, progress=False)
    with open(oxford_tiny / "radar_odometry.csv") as f:
        truth = [frd_to_flu(float(r["x"]), float(r["y"]), float(r["yaw"])) for r in csv.DictReader(f)]
    assert len(result.measurements) == len(truth) == 5
    assert all(m.yaw_measured for m in result.measurements)
    yaw_err = [abs(np.degrees(m.registration.dyaw - dyaw)) for m, (_, _, dyaw) in zip(result.measurements, truth)]
    trans = [np.hypot(m.registration.dx - dx, m.registration.dy - dy) / np.hypot(dx, dy)
             for m, (dx, dy, _) in zip(result.measurements, truth)]
    assert np.median(yaw_err) <= 0.1
    assert np.median(trans) <= 0.035


def test_the_imu_ends_the_held_zero_rate_when_a_standing_car_pulls_away_turning() -> None:
    """Standing 4 s, then at t = 4.05 s (between radar scans) the car starts
    turning at 0.4 rad/s^2: the hold must end within a few IMU samples, not at
    the next scan, so the yaw rate is not held at zero into the turn and the
    bias estimate is not pulled by it."""
    rng = np.random.default_rng(5)
    bias, noise, start = 0.003, 0.002, 4.05
    config = KalmanConfig(estimate_gyro_bias=True, stationary_speed=0.05, stationary_hold=True, imu_noise=(noise, 0.05, 0.05))
    kf = FusionFilter(config, t0=0.0)
    for k in range(1, int(4.25 / 0.005) + 1):
        t = k * 0.005
        true_wz = 0.4 * max(0.0, t - start)
        kf.process_imu(t, true_wz + bias + noise * rng.standard_normal(), 0.0, 0.0)
        if k % 50 == 0 and t <= 4.0:
            kf.process_radar(t, 0.0, 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
        if t == pytest.approx(4.1):
            assert not kf.stationary  # 50 ms into the turn, before the scan at 4.25 s
    assert kf.state[2] == pytest.approx(0.4 * (4.25 - start), abs=0.01)
    assert kf.gyro_bias == pytest.approx(bias, abs=3e-4)
    # the next pair began before the start: it is not a stop, even if slow
    kf.process_radar(4.25, 0.01, 0.0, 0.0, quality=1.0, yaw_measured=False, pair_dt=0.25)
    assert not kf.stationary
