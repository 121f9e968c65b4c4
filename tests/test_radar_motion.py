"""Motion-distortion compensation on synthetic sweeps of a point world.

The scans are rendered here, azimuth by azimuth: each point lands on the
azimuth whose beam sweeps over it, seen from the sensor pose of that
azimuth's time (a clockwise sweep of 0.25 s starting forward, as Boreas and
the simulator). Driving fast past points close to the road makes the
distortion's yaw bias large enough to measure on a single pair; without
distortion (every azimuth seen from the mid-sweep pose) the same world is a
snapshot, which the de-skewed image must reproduce.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
import pytest

from fdrio.config import RadarConfig
from fdrio.datasets.base import RadarScan
from fdrio.radar.motion import Deskewer, SweepTiming, pixel_time_offsets, source_maps
from fdrio.fusion.gyro import GyroIntegral
from fdrio.radar.deskewed_yaw import DeskewedYaw, span_start, span_turn, velocity_at_span_start
from fdrio.radar.odometry import RadarFrontEnd, RadarOdometry, refined_radar_config

N_AZ = 400
PERIOD = 0.25  # s per sweep
RANGE_RES = 0.1  # m per bin
N_BINS = 600
SIZE = 256
RES = 0.4  # m/px: +-51 m
SPEED = 20.0  # m/s: a 5 m step per scan
YAW_RATE = 0.1  # rad/s: a gentle left turn


def world(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Point reflectors on both sides of a 10 m wide corridor along x."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-50.0, 80.0, 900)
    y = rng.uniform(5.0, 45.0, 900) * rng.choice([-1.0, 1.0], 900)
    return x, y


def pose(t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World pose at constant body velocity (SPEED forward, YAW_RATE)."""
    t = np.asarray(t, dtype=np.float64)
    return SPEED / YAW_RATE * np.sin(YAW_RATE * t), SPEED / YAW_RATE * (1.0 - np.cos(YAW_RATE * t)), YAW_RATE * t


def render(timestamp: float, distorted: bool = True, doppler_beta: float = 0.0, motion: Callable = pose) -> RadarScan:
    """One sweep whose middle azimuth (row N_AZ // 2 - 1) is at ``timestamp``;
    with ``doppler_beta`` (s) each range is read that much times the closing
    speed too short (an FMCW radar's Doppler shift), and the scan says so;
    ``motion``: the world pose at given times (default :func:`pose`; the
    Doppler shift takes the speed as ``SPEED``)."""
    azimuth_times = timestamp + (np.arange(N_AZ) - (N_AZ // 2 - 1)) * (PERIOD / N_AZ)
    step = 2.0 * np.pi / N_AZ
    wx, wy = world()
    row = np.full(wx.shape, N_AZ // 2 - 1.0)
    for _ in range(4):  # the azimuth whose beam meets the point, seen from that azimuth's pose
        t = timestamp + (row - (N_AZ // 2 - 1)) * (PERIOD / N_AZ) if distorted else np.full(wx.shape, timestamp)
        px, py, yaw = motion(t)
        dx, dy = wx - px, wy - py
        xs, ys = np.cos(yaw) * dx + np.sin(yaw) * dy, -np.sin(yaw) * dx + np.cos(yaw) * dy
        row = np.mod(np.arctan2(-ys, xs), 2.0 * np.pi) / step
    distance = np.hypot(xs, ys)
    closing = SPEED * xs / distance  # the sensor drives forward at SPEED
    rng_bin = (distance - doppler_beta * closing) / RANGE_RES
    power = np.zeros((N_AZ, N_BINS))
    rows = np.floor(row)[:, None, None] + np.arange(-3, 4)[None, :, None]
    bins = np.floor(rng_bin)[:, None, None] + np.arange(-9, 10)[None, None, :]
    value = np.exp(-0.5 * ((rows - row[:, None, None]) ** 2 + ((bins - rng_bin[:, None, None]) / 3.0) ** 2))
    rows, bins = np.broadcast_arrays(rows, bins)
    inside = (bins >= 0) & (bins < N_BINS)
    np.add.at(power, (np.mod(rows[inside], N_AZ).astype(int), bins[inside].astype(int)), value[inside])
    power = np.clip(power * 200.0, 0, 255).astype(np.uint8)
    return RadarScan(timestamp, azimuth_times, np.arange(N_AZ) * step, power, RANGE_RES, 0.0, f"synthetic@{timestamp:.2f}", doppler_beta)


CONFIG = refined_radar_config(RadarConfig(image_size=SIZE))
VELOCITY = (SPEED, 0.0, YAW_RATE)


def yaw_errors_deg(config: RadarConfig, n_scans: int = 4) -> list[float]:
    """Per-pair yaw error of RadarOdometry on consecutive distorted sweeps."""
    odometry = RadarOdometry(config, RES)
    errors = []
    for k in range(n_scans):
        m = odometry.push(odometry.front_end.prepare(render(k * PERIOD)))
        if m is not None:
            errors.append(float(np.degrees(m.registration.dyaw - YAW_RATE * PERIOD)))
    return errors


def test_off_by_default_and_no_timing_is_carried():
    assert RadarConfig().motion_compensation is False
    assert RadarFrontEnd(CONFIG, RES).prepare(render(0.0)).timing is None


def test_pixel_times_follow_the_clockwise_sweep():
    timing = SweepTiming.of_scan(render(10.0))
    step = 2.0 * np.pi / N_AZ
    angles = np.array([0.0, np.pi / 2, np.pi, 1.5 * np.pi, (N_AZ - 0.5) * step])
    tau = pixel_time_offsets(timing, angles)
    # forward is seen first, the right side early, the back mid-sweep, the left late
    np.testing.assert_allclose(tau[:4], (np.array([0, 100, 200, 300]) - (N_AZ // 2 - 1)) * PERIOD / N_AZ, atol=1e-6)
    assert tau[4] == pytest.approx(timing.offsets[-1])  # the seam gap takes the nearest end, no ramp back


def test_bad_sweep_timing_names_the_scan():
    scan = render(0.0)
    with pytest.raises(ValueError, match="synthetic@0.00"):
        SweepTiming.of_scan(dataclasses.replace(scan, azimuth_times=scan.azimuth_times[:-1]))
    with pytest.raises(ValueError, match="backwards"):
        SweepTiming.of_scan(dataclasses.replace(scan, azimuth_times=scan.azimuth_times[::-1]))


def test_deskewed_image_is_the_mid_sweep_snapshot():
    """De-skewing the distorted sweep at the true velocity gives (nearly) the
    image the sensor would have made standing at its mid-sweep pose."""
    front_end = RadarFrontEnd(CONFIG, RES)
    scan = render(1.0)
    distorted = front_end.cartesian(scan)
    snapshot = front_end.cartesian(render(1.0, distorted=False))
    deskewed = Deskewer(SIZE, RES, "cubic")(distorted, SweepTiming.of_scan(scan), VELOCITY)
    before = np.linalg.norm(distorted - snapshot)
    after = np.linalg.norm(deskewed - snapshot)
    assert after < 0.25 * before  # 0.17 measured; without the yaw rate term 0.31


def _maps(tau: np.ndarray, point: tuple[float, float], velocity: tuple[float, float, float], beta: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.empty_like(tau), np.empty_like(tau)
    x, y = (np.full_like(tau, v) for v in point)
    source_maps()(tau, float(np.abs(tau).max()), x, y, *velocity, beta, 1.0, 0.0, rows, cols)
    return -rows, -cols  # with resolution 1 and centre 0: the source point q itself


def test_a_pixel_takes_the_point_seen_from_the_pose_on_the_arc():
    """The source of a pixel seen at time tau is the point in the sensor frame
    of the pose after tau on the constant-velocity arc (here the world pose
    of the test, which starts at the origin): q = R(-yaw) (p - t)."""
    tau = np.array([[-0.125, 0.05, 0.125]], dtype=np.float32)
    point = (12.0, -7.0)
    x, y, yaw = pose(tau.astype(np.float64))
    expected_x = np.cos(yaw) * (point[0] - x) + np.sin(yaw) * (point[1] - y)
    expected_y = -np.sin(yaw) * (point[0] - x) + np.cos(yaw) * (point[1] - y)
    np.testing.assert_allclose(_maps(tau, point, VELOCITY), [expected_x, expected_y], atol=1e-4)
    np.testing.assert_allclose(_maps(tau, point, (3.0, -1.0, 0.0)), [point[0] - 3.0 * tau, point[1] + 1.0 * tau], atol=1e-5)


@pytest.mark.parametrize("wz", [0.01, 0.39, 0.41, 3.0])
def test_the_series_and_the_exact_pose_agree_either_side_of_where_the_maps_switch(wz: float) -> None:
    """The maps take the pose's sines and cosines from their series below
    SERIES_TURN over the sweep's half (0.4 rad/s for a quarter-second
    sweep), from math.cos and math.sin above: both give the arc's pose."""
    tau = np.linspace(-0.125, 0.125, 9, dtype=np.float32)[None, :]
    point, (vx, vy) = (30.0, -45.0), (14.0, 0.6)
    theta = tau.astype(np.float64) * wz
    tx = (np.sin(theta) * vx - (1.0 - np.cos(theta)) * vy) / wz
    ty = ((1.0 - np.cos(theta)) * vx + np.sin(theta) * vy) / wz
    expected_x = np.cos(theta) * (point[0] - tx) + np.sin(theta) * (point[1] - ty)
    expected_y = -np.sin(theta) * (point[0] - tx) + np.cos(theta) * (point[1] - ty)
    np.testing.assert_allclose(_maps(tau, point, (vx, vy, wz)), [expected_x, expected_y], atol=2e-5)


def test_a_pixel_takes_the_point_where_the_doppler_shift_put_it():
    """With a Doppler constant the source is that point moved towards the
    sensor by beta times the speed the sensor closes on it: ``q - beta (v . u) u``."""
    tau = np.zeros((1, 2), np.float32)
    point, velocity, beta = np.array([12.0, -7.0]), (3.0, -1.0, 0.0), 0.049
    unit = point / np.linalg.norm(point)
    closing = velocity[0] * unit[0] + velocity[1] * unit[1]
    expected = point - beta * closing * unit
    np.testing.assert_allclose(np.array(_maps(tau, tuple(point), velocity, beta))[:, 0, 0], expected, atol=1e-5)
    np.testing.assert_allclose(np.array(_maps(tau, tuple(point), (0.0, 0.0, 0.0), beta))[:, 0, 0], point, atol=1e-5)


def test_deskewing_also_undoes_the_doppler_shift_the_scan_declares():
    """A sweep read with a Doppler shift (0.98 m straight ahead at 20 m/s) and
    de-skewed with the constant it carries comes out as near the snapshot
    as a sweep without Doppler does (measured: 8.0 against 6.9); de-skewed
    without it, five times farther (39.2)."""
    front_end = RadarFrontEnd(CONFIG, RES)
    snapshot = front_end.cartesian(render(1.0, distorted=False))
    shifted, plain = render(1.0, doppler_beta=0.049), render(1.0)
    assert SweepTiming.of_scan(shifted).doppler_beta == 0.049

    def error(scan: RadarScan, deskewer: Deskewer) -> float:
        return float(np.linalg.norm(deskewer(front_end.cartesian(scan), SweepTiming.of_scan(scan), VELOCITY) - snapshot))

    undone, left_in = error(shifted, Deskewer(SIZE, RES, "cubic")), error(shifted, Deskewer(SIZE, RES, "cubic", doppler_beta=0.0))
    without_doppler = error(plain, Deskewer(SIZE, RES, "cubic"))
    assert undone < 1.25 * without_doppler
    assert left_in > 4.0 * undone


def test_zero_velocity_leaves_the_image_unchanged():
    front_end = RadarFrontEnd(CONFIG, RES)
    scan = render(0.0)
    image = front_end.cartesian(scan)
    np.testing.assert_allclose(Deskewer(SIZE, RES, "linear")(image, SweepTiming.of_scan(scan), (0.0, 0.0, 0.0)), image, atol=1e-5)


def test_compensation_removes_the_yaw_bias_of_the_distorted_sweeps():
    """Uncompensated, every pair turns too far by ~0.1 degree (the left and
    right sides' time offsets read as a turn); compensated (each pair
    de-skewed at the velocity its own first registration found), every pair,
    the first included, is as accurate as undistorted sweeps are."""
    plain = yaw_errors_deg(CONFIG)
    compensated = yaw_errors_deg(dataclasses.replace(CONFIG, motion_compensation=True))
    front_end = RadarFrontEnd(CONFIG, RES)
    snapshot = front_end.register(front_end.prepare(render(0.0, False)), front_end.prepare(render(PERIOD, False)))
    undistorted = abs(np.degrees(snapshot.dyaw - YAW_RATE * PERIOD))
    assert min(plain) > 0.08
    assert max(abs(e) for e in compensated) < max(0.03, 2.0 * undistorted)


def test_compensation_needs_the_timing():
    config = dataclasses.replace(CONFIG, motion_compensation=True)
    odometry = RadarOdometry(config, RES)
    for k in range(2):
        odometry.push(odometry.front_end.prepare(render(k * PERIOD)))
    bare = odometry.front_end.prepare_image(odometry.front_end.cartesian(render(2 * PERIOD)), 2 * PERIOD, 2 * PERIOD + 0.125, "bare.png")
    with pytest.raises(ValueError, match="bare.png.*sweep timing"):
        odometry.push(bare)


def test_the_deskewed_yaw_is_free_of_the_distortion_and_of_where_its_search_starts():
    """DeskewedYaw (the radar's own turn that the default's filter fuses
    before its first stop): on the distorted sweeps, whose plain turn is off
    by ~0.1 degree, it recovers the true turn as well as undistorted sweeps
    do, started from a gyro turn off by a bias of 0.004 or 0.01 rad/s times
    the pair, and ends nearly where it would from the true turn; and a pair's measurement carries it as ``own_wz`` where asked
    (this world's 0.1 rad/s turn is a curve by the default's rule, so the
    rule is widened here). The pair alone: a span of one scan."""
    front_end = RadarFrontEnd(dataclasses.replace(CONFIG, own_yaw_max_rate=1.0, own_yaw_span=1), RES)
    own = DeskewedYaw(front_end)
    earlier, later = render(0.0), render(PERIOD)
    true_turn = YAW_RATE * PERIOD
    snapshot = front_end.register(front_end.prepare(render(0.0, False)), front_end.prepare(render(PERIOD, False)))
    undistorted = abs(np.degrees(snapshot.dyaw - true_turn))
    turns = [own.turn(earlier, later, VELOCITY, true_turn + bias * PERIOD) for bias in (0.0, 0.004, -0.01)]
    assert max(abs(np.degrees(t - true_turn)) for t in turns) < max(0.03, 2.0 * undistorted)
    for pair in ((earlier, later), (render(1.0), render(1.0 + PERIOD))):
        # re-centred on its first (half-size) vertex, the search ends where
        # it would have from the true turn (measured: 0.0005 and 0.0010
        # degrees apart, 0.0001 and 0.0008 with both parabolas at full size;
        # one parabola alone, 0.002 and 0.007: the start leaked into it)
        starts = [own.turn(*pair, VELOCITY, true_turn + bias * PERIOD) for bias in (0.0, 0.004, -0.01, 0.01)]
        assert np.ptp(np.degrees(starts)) < 0.0015
    one_parabola = DeskewedYaw(RadarFrontEnd(dataclasses.replace(front_end.config, own_yaw_centrings=1), RES))
    starts = [one_parabola.turn(render(1.0), render(1.0 + PERIOD), VELOCITY, true_turn + bias * PERIOD) for bias in (0.0, 0.004, -0.01, 0.01)]
    assert np.ptp(np.degrees(starts)) > 0.004
    plain = RadarOdometry(dataclasses.replace(CONFIG, gyro_prior=True), RES)
    measurement = plain.register(plain.front_end.prepare(earlier), plain.front_end.prepare(later), turn=true_turn + 0.004 * PERIOD)
    assert measurement.own_wz is None and not measurement.yaw_measured
    measured = own.measure(measurement, earlier, later, index=8)
    assert abs(np.degrees(measured.own_wz * PERIOD - true_turn)) < max(0.03, 2.0 * undistorted) and measured.vx == measurement.vx
    assert own.measure(measurement, earlier, later, index=6).own_wz is None  # every fourth scan's pair only
    on_a_curve = DeskewedYaw(RadarFrontEnd(dataclasses.replace(CONFIG, own_yaw_span=1), RES))  # the default rate: 0.1 rad/s is above own_yaw_max_rate
    assert on_a_curve.measure(measurement, earlier, later, index=8).own_wz is None


def _biased_gyro(bias: float) -> GyroIntegral:
    """This world's gyro, off by ``bias`` (rad/s), from a second before the first sweep."""
    t = np.arange(-1.0, 3.0, 0.005)
    return GyroIntegral.of(t, np.full(t.shape, YAW_RATE + bias))


def test_a_span_measures_the_pairs_yaw_rate_free_of_the_gyro_bias():
    """With ``radar.own_yaw_span`` the turn is measured from the scan that
    many back, and the pair's rate is its gyro rate less what the radar and
    the gyro disagree by over the span: under a gyro off by 0.004 rad/s
    the pair's ``own_wz`` is the true rate, as the pair alone gives it; no
    measurement where the gyro does not cover the span, or the span turns
    faster than ``own_yaw_max_rate``."""
    bias, span = 0.004, 3
    config = dataclasses.replace(CONFIG, own_yaw_max_rate=1.0, own_yaw_span=span)
    own = DeskewedYaw(RadarFrontEnd(config, RES))
    gyro = _biased_gyro(bias)
    plain = RadarOdometry(dataclasses.replace(config, gyro_prior=True), RES)
    partner, later = render((span - 1) * PERIOD), render(span * PERIOD)
    measurement = plain.register(plain.front_end.prepare(partner), plain.front_end.prepare(later), turn=gyro.turn(partner.timestamp, later.timestamp))
    assert abs(measurement.registration.dyaw / PERIOD - YAW_RATE - bias) < 1e-9  # the gyro's, bias and all
    measured = own.measure(measurement, render(0.0), later, index=8, gyro=gyro)
    assert abs(measured.own_wz - YAW_RATE) < 0.25 * bias
    assert own.measure(measurement, render(0.0), later, index=8, gyro=None).own_wz is None
    short = GyroIntegral.of(np.arange(0.3, 3.0, 0.005), np.full(540, YAW_RATE + bias))
    assert own.measure(measurement, render(0.0), later, index=8, gyro=short).own_wz is None
    straight_only = DeskewedYaw(RadarFrontEnd(dataclasses.replace(config, own_yaw_max_rate=YAW_RATE + 2 * bias), RES))
    t = np.arange(-1.0, 3.0, 0.005)
    curving = GyroIntegral.of(t, np.where(t < 0.2, 0.5, YAW_RATE + bias))  # the pair turns as slowly as before, the span faster
    assert straight_only.measure(measurement, render(0.0), later, index=8, gyro=_biased_gyro(bias)).own_wz is not None
    assert straight_only.measure(measurement, render(0.0), later, index=8, gyro=curving).own_wz is None


def test_a_spans_rate_is_the_pairs_gyro_rate_corrected_by_the_span_disagreement(monkeypatch: pytest.MonkeyPatch) -> None:
    """The pair's own yaw rate is its gyro rate plus the radar's turn over
    the span less the gyro's, per second of the span: on a span whose rate
    changes, the pair keeps its own rate, not the span's mean."""
    config = dataclasses.replace(CONFIG, own_yaw_max_rate=1.0, own_yaw_span=4)
    own = DeskewedYaw(RadarFrontEnd(config, RES))
    t = np.arange(-1.0, 3.0, 0.005)
    gyro = GyroIntegral.of(t, np.where(t > 0.5, 0.08, 0.0))  # a turn that starts mid-span
    partner, later = render(3 * PERIOD), render(4 * PERIOD)
    plain = RadarOdometry(dataclasses.replace(config, gyro_prior=True), RES)
    pair_turn = gyro.turn(partner.timestamp, later.timestamp)
    measurement = plain.register(plain.front_end.prepare(partner), plain.front_end.prepare(later), turn=pair_turn)
    around = gyro.turn(0.0, later.timestamp)
    monkeypatch.setattr(own, "turn", lambda earlier, later, velocity, around_, pair_dt=None: around_ + 0.002)  # the radar reads 0.002 rad more
    measured = own.measure(measurement, render(0.0), later, index=8, gyro=gyro)
    assert measured.own_wz == pytest.approx(pair_turn / PERIOD + 0.002 / (4 * PERIOD), abs=1e-12)
    assert abs(pair_turn / PERIOD - around / (4 * PERIOD)) > 0.01  # the span's mean rate is another


SPEED_UP = 3.0  # m/s^2


def _speeding_up(t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World pose on a straight road, from 8 m/s at t = 0 speeding up at SPEED_UP."""
    t = np.asarray(t, dtype=np.float64)
    return 8.0 * t + 0.5 * SPEED_UP * t * t, np.zeros_like(t), np.zeros_like(t)


def test_a_span_speeding_up_measures_no_turn_with_each_scan_at_its_own_velocity():
    """A car speeding up at 3 m/s^2 on a straight road, a span of four scans
    (3 m/s faster at its end), a gyro without bias: with both scans
    de-skewed at the pair's velocity, the shear between them read as a turn
    of -4.4e-3 rad/s on all three spans (measured); each at its own
    (``radar.own_yaw_scan_velocities``) they read within 2.5e-4 of none, as
    the same spans do at a constant 8 m/s (1.5e-4 to 2.2e-4)."""
    span = 4
    t = np.arange(-1.0, 3.0, 0.005)
    gyro = GyroIntegral.of(t, np.zeros_like(t))
    own_yaw = {}
    for own_velocities in (True, False):
        config = dataclasses.replace(CONFIG, own_yaw_max_rate=1.0, own_yaw_span=span, own_yaw_scan_velocities=own_velocities)
        own = DeskewedYaw(RadarFrontEnd(config, RES))
        plain = RadarOdometry(dataclasses.replace(config, gyro_prior=True), RES)
        own_yaw[own_velocities] = []
        for start in (0.0, PERIOD, 2 * PERIOD):
            partner, later = render(start + (span - 1) * PERIOD, motion=_speeding_up), render(start + span * PERIOD, motion=_speeding_up)
            measurement = plain.register(plain.front_end.prepare(partner), plain.front_end.prepare(later), turn=0.0)
            own_yaw[own_velocities].append(own.measure(measurement, render(start, motion=_speeding_up), later, index=8, gyro=gyro).own_wz)
    assert max(abs(w) for w in own_yaw[True]) < 3e-4
    assert max(own_yaw[False]) < -3e-3


def test_the_velocity_at_a_spans_start_is_the_one_a_constant_acceleration_gives():
    """:func:`velocity_at_span_start`: from 8 m/s speeding up at 3 m/s^2 over
    a 2 s span, the pair's mean velocity (its last quarter second) and the
    span's chord give the velocity a half pair before the span's start,
    exactly; at a constant speed on a circle, the chord turned to the
    mid-span heading gives the speed again (to the arc's sagitta)."""
    span_dt, pair_dt, v0, a = 2.0, 0.25, 8.0, 3.0
    pair = (v0 + a * (span_dt - pair_dt / 2), 0.0, 0.01)
    start = velocity_at_span_start(pair, (v0 * span_dt + a * span_dt**2 / 2, 0.0), 0.0, span_dt, pair_dt)
    assert start == pytest.approx((v0 - a * pair_dt / 2, 0.0, 0.01), abs=1e-12)
    turn, speed = 0.04, 10.0
    radius = speed * span_dt / turn
    chord = (radius * np.sin(turn), radius * (1.0 - np.cos(turn)))
    vx, vy, _ = velocity_at_span_start((speed, 0.0, turn / span_dt), chord, turn, span_dt, pair_dt)
    assert vx == pytest.approx(speed, rel=1e-3) and abs(vy) < 1e-9


def test_a_span_starts_at_the_partner_or_that_many_scans_back():
    single = dataclasses.replace(CONFIG, own_yaw_span=1)
    assert span_start(single, 9, 8) == 8 and span_start(single, 9, 7) == 7  # a span of one: the pair's partner, whichever it is
    spanned = dataclasses.replace(CONFIG, own_yaw_span=8)
    assert span_start(spanned, 9, 8) == 1 and span_start(spanned, 8, 7) == 0 and span_start(spanned, 7, 6) is None


def test_the_deskewed_yaw_of_doppler_shifted_sweeps_is_that_of_sweeps_without():
    """The turn DeskewedYaw measures on sweeps read with a Doppler shift:
    with the scans' constant undone it stays near the turn of the same pairs
    rendered without Doppler (measured: 0.003 to 0.008 degrees away); left
    in, it moves away by about 0.02 degrees a pair, all the same way."""
    config = dataclasses.replace(CONFIG, own_yaw_max_rate=1.0)
    undone, left_in = DeskewedYaw(RadarFrontEnd(config, RES)), DeskewedYaw(RadarFrontEnd(dataclasses.replace(config, doppler_beta=0.0), RES))
    true_turn = YAW_RATE * PERIOD
    away_undone, away_left_in = [], []
    for t in (0.0, 1.0, 2.0):
        shifted = render(t, doppler_beta=0.049), render(t + PERIOD, doppler_beta=0.049)
        without = undone.turn(render(t), render(t + PERIOD), VELOCITY, true_turn)
        away_undone.append(np.degrees(undone.turn(*shifted, VELOCITY, true_turn) - without))
        away_left_in.append(np.degrees(left_in.turn(*shifted, VELOCITY, true_turn) - without))
    assert np.mean(np.abs(away_undone)) < 0.5 * np.mean(np.abs(away_left_in))  # measured 0.3
    assert np.all(np.array(away_left_in) < 0.0)
