"""The paper's 5-state linear Kalman filter fusing radar odometry and the IMU.

State ``x = [vx, vy, wz, ax, ay]`` in the body frame (x forward, y left, yaw
counter-clockwise), constant-acceleration process model, two measurement
models: ``H_radar`` picks (vx, vy, wz), ``H_imu`` picks (wz, ax, ay).

Timing (asynchronous fusion). The paper runs "update, then predict" on every
measurement. The horizon of that predict is the time to the *next*
measurement, which is unknown when the update runs, so this class does the
same arithmetic in the standard equivalent order: a measurement stamped ``t``
first predicts the state from :attr:`FusionFilter.time` to ``t``, then
applies the update. :attr:`state` is therefore always the posterior at
:attr:`time`, the time of the last measurement. The very first measurement
(or ``t0``) only sets the clock. Measurements must come in time order: an
older one raises ``ValueError`` rather than being silently mis-predicted.

Process noise. ``KalmanConfig.process_noise`` are continuous-time spectral
densities ``q`` of white noise driving each state's derivative (velocity
noise on vx, vy, wz; white jerk on ax, ay). ``Q`` is the exact integral
``int_0^dt Phi(s) Qc Phi(s)^T ds`` of that model, which for the
velocity/acceleration pairs is ``[[qv dt + qa dt^3/3, qa dt^2/2],
[qa dt^2/2, qa dt]]``. Why exact rather than ``Qc dt``: events are spaced
unevenly (200 Hz IMU, 4 Hz radar, dropped scans), and with the exact form the
covariance after two half steps equals the covariance after one full step, so
the filter does not depend on how the events happen to be spaced.

Gyro bias. The paper feeds the hand-tuned bias ``b`` as a constant control
input. Taken literally as ``x' = F x - B b`` on every predict, the amount
removed depends on the Kalman gain (at steady state the posterior yaw rate is
``z - b (1 - K) / K``), so the tuned number is not the sensor's bias. We apply
the same constant input where it removes exactly ``b``: on the gyro channel of
the IMU measurement (``z_wz - b``, the feed-through ``D u`` of the control
input). This is also exactly what the 6-state filter below reduces to when its
bias is known with certainty, so the two modes share one meaning of ``b``.

Beyond the paper (both off by default, so the paper's filter is unchanged):

* ``estimate_gyro_bias``: a 6th state ``b`` (random walk, density
  ``gyro_bias_noise``, start ``gyro_bias`` +- ``gyro_bias_initial_std``); the
  gyro measures ``wz + b``, the radar measures ``wz``. Chosen over a separate
  slow estimator (e.g. low-pass of radar wz - gyro wz) because the filter
  already knows how much to trust each yaw rate at each instant, and the bias
  becomes observable exactly when radar and gyro disagree consistently.
* ``adaptive_radar_noise``: the radar covariance is scaled by
  ``(q_mean / q)^2``, clipped to [1/4, 100], where ``q`` is this scan's
  correlation-peak quality and ``q_mean`` the mean quality of the earlier
  scans (the first scan keeps the configured noise). Scale-free (the mapping needs no knowledge of the quality's
  units): a typical scan keeps the configured noise, a scan with half the
  usual peak gets twice the standard deviation; the clip keeps one freak peak
  from freezing or ignoring the radar.
* ``stationary_speed`` (zero-rate update): a radar measurement slower than
  this also measures ``wz = 0`` with ``stationary_rate_noise``. A standing
  vehicle does not turn, whatever the gyro says; with ``estimate_gyro_bias``
  this makes the bias observable at every stop from the gyro alone, instead
  of from the moving radar's yaw, which motion distortion biases.
* ``radar_mean_velocity``: a registration measures the displacement over its
  pair, so its velocity is the pair's MEAN; under the constant-acceleration
  model that is the velocity half a pair before the later scan, ``v - a
  dt/2`` (``H`` gets ``-dt/2`` on the accelerations), in the mid-pair frame
  (the chord turned by half the pair's turn). Taken as the velocity at the
  later scan, as the paper does, every speed-up reads too slow and every
  braking too fast: a lag of ``dt/2`` that the KITTI segments see as drift.
* a pair turned by the gyro (``yaw_measured=False``) fuses only (vx, vy):
  its ``wz`` is the gyro's own turn and must not be counted twice.
* ``radar_yaw_as_bias``: the radar's own yaw beside such a pair
  (``radar_yaw_until_stop``) measures the bias directly, as ``wz - own_wz``
  with ``H`` on the bias alone, the way a stop's mean gyro does. Why: the
  pair's gyro rate and the radar's differ by the bias over the whole pair,
  while the filter's yaw rate follows each gyro sample (the process noise
  lets it), so fused as a rate it taught the bias only against one sample.
* ``stationary_hold``: the zero-rate update is held at every IMU sample for
  as long as the vehicle stands (from a radar pair that says so until the
  next that does not, or until the IMU itself sees the start, see
  :mod:`fdrio.fusion.stillness`), so the bias becomes the mean gyro of the
  whole stop rather than a few samples at the scan instants.
* ``stationary_rollback``: the bias is saved at the end of every pair that
  says "still" by ``stationary_speed`` itself; when the hold ends, the bias
  goes back to the last save (its cross-covariances dropped), so the samples
  after the last truly still pair teach nothing. Why: a car pulling away in
  a turn turns slowly for a few tenths of a second before its radar speed
  crosses the exit threshold or its gyro leaves the stop's spread, and the
  held zero rate read that turn as bias.
* ``rotating_frame``: the body-frame velocity obeys ``dv/dt = a - w x v``
  (``dvx/dt = ax + wz vy``, ``dvy/dt = ay - wz vx``); an accelerometer in a
  turn measures the centripetal acceleration, which the paper's model would
  integrate into a growing lateral velocity. The term uses the current yaw
  rate estimate, so ``F`` stays linear in the velocities.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray

from ..config import KalmanConfig
from ..geometry import turned
from .model import AX, AY, BIAS, VX, VY, WZ, process_noise, transition_matrix
from .stillness import StillnessWatch

FloatArray = NDArray[np.float64]

#: a stop under way ends at a radar speed of this many times ``stationary_speed``
STOP_EXIT_FACTOR = 2.0
#: bounds of the adaptive radar noise variance scale (1/2x .. 10x the std)
_QUALITY_SCALE_MIN = 0.25
_QUALITY_SCALE_MAX = 100.0


def _selector(rows: tuple[int, ...], dim_x: int) -> FloatArray:
    h = np.zeros((len(rows), dim_x))
    h[np.arange(len(rows)), rows] = 1.0
    return h


def kalman_filter_class() -> type:
    """filterpy's ``KalmanFilter``, imported at the first call, not with this
    module: ``filterpy.kalman`` imports scipy.stats (1.2 s of CPU), and most
    processes that import this module through fdrio.pipeline (the radar
    workers, the logger, the replay) never filter."""
    from filterpy.kalman import KalmanFilter

    return KalmanFilter


def imu_step() -> Callable[..., tuple[FloatArray, FloatArray]]:
    """The compiled IMU-rate step (:mod:`fdrio.fusion.kalman_step`), imported
    at the first call for the same reason: it imports numba."""
    from .kalman_step import compile_step

    return compile_step()


def warm_up() -> None:
    """Import filterpy and load the compiled step now: the fusion service
    calls this at start, so neither lands in the first event's latency."""
    kalman_filter_class()
    imu_step()


class FusionFilter:
    """Linear KF, x = [vx, vy, wz, ax, ay] (plus the gyro bias when
    ``estimate_gyro_bias``), one update per measurement of either sensor,
    covariance update in Joseph form (filterpy's), the paper's printed
    ``P - K H x`` being a typo for ``(I - K H) P``."""

    def __init__(self, config: KalmanConfig, t0: float | None = None) -> None:
        self._config = config
        self._estimate_bias = config.estimate_gyro_bias
        dim_x = 6 if self._estimate_bias else 5
        self._kf = kalman_filter_class()(dim_x=dim_x, dim_z=3)
        self._kf.inv = small_inverse  # filterpy's hook; its default np.linalg.inv is 4x slower on these sizes
        std = list(config.initial_std)
        self._kf.x = np.zeros((dim_x, 1))
        if self._estimate_bias:
            std.append(config.gyro_bias_initial_std)
            self._kf.x[BIAS, 0] = config.gyro_bias
        self._kf.P = np.diag(np.square(std))
        self._q = np.array(config.process_noise, dtype=np.float64)
        self._h_radar = _selector((VX, VY, WZ), dim_x)
        self._h_imu = _selector((WZ, AX, AY), dim_x)
        if self._estimate_bias:
            self._h_imu[0, BIAS] = 1.0
        self._r_radar = np.diag(np.square(config.radar_noise))
        self._r_imu = np.diag(np.square(config.imu_noise))
        self._h_stationary = _selector((WZ,), dim_x)
        self._h_bias = _selector((BIAS,), dim_x) if self._estimate_bias else np.zeros((1, dim_x))
        self._r_stationary = np.array([[config.stationary_rate_noise**2]])
        self._time = t0
        self._quality_sum = 0.0
        self._quality_count = 0
        #: the last radar measurement said "standing still" (stationary_hold),
        #: and the IMU has not seen the vehicle start since
        self._stationary = False
        self._watch = StillnessWatch()
        #: when the IMU last saw a standing vehicle start (-inf: never)
        self._moved_at = float("-inf")
        #: start of the first pair of the current run of still radar pairs (None: moving)
        self._still_since: float | None = None
        #: the radar or the IMU has seen the vehicle move since the data began
        self._has_moved = False
        #: (bias, its variance) at the end of the last truly still pair of the held stop
        self._bias_save: tuple[float, float] | None = None
        #: a stop has taught the bias (its first such stop's time, None: not yet)
        self._learned_at: float | None = None
        #: the vehicle moved before any stop taught the bias (``radar_yaw_until_stop``)
        self._moved_unlearned = False
        self._q_terms = self._process_terms()
        self._h_imu_still = np.vstack((self._h_imu, self._h_stationary))
        self._r_imu_still = np.diag(np.square((*config.imu_noise, config.stationary_rate_noise)))
        self._imu_step = imu_step()

    # -- public API -----------------------------------------------------
    @property
    def state(self) -> FloatArray:
        """[vx, vy, wz, ax, ay], the posterior at :attr:`time`."""
        return self._kf.x[:5, 0].copy()

    @property
    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy, wz) of :attr:`state` as floats: what the integrator needs
        at every event, without an array copy."""
        vx, vy, wz = self._kf.x[:3, 0].tolist()
        return vx, vy, wz

    @property
    def covariance(self) -> FloatArray:
        """5x5 covariance of :attr:`state`."""
        return self._kf.P[:5, :5].copy()

    @property
    def time(self) -> float:
        """Time of the last measurement (``nan`` before the first one)."""
        return float("nan") if self._time is None else self._time

    @property
    def gyro_bias(self) -> float:
        """The bias removed from the gyro: estimated, or the configured one."""
        if self._estimate_bias:
            return float(self._kf.x[BIAS, 0])
        return self._config.gyro_bias

    @property
    def wants_radar_yaw(self) -> bool:
        """Whether a moving pair's de-skewed radar yaw would be fused now
        (``radar_yaw_until_stop``, and no stop has taught the bias yet): the
        odometry measures it only while this holds."""
        return self._config.radar_yaw_until_stop and self._estimate_bias and self._learned_at is None

    @property
    def bias_learned(self) -> bool:
        """Whether a stop has taught the bias (published in the state: a
        restarted fusion and the odometry go on from it)."""
        return self._learned_at is not None

    @property
    def radar_yaw_until(self) -> float | None:
        """With ``radar_yaw_until_stop``: the radar's own yaw was wanted from
        the data's start until this time, when the first stop taught the bias
        (``inf``: none did), and a moving pair came before it; None when it was
        never wanted (a drive that starts parked learns its bias first)."""
        if not (self._config.radar_yaw_until_stop and self._moved_unlearned):
            return None
        return self._learned_at if self._learned_at is not None else float("inf")

    @property
    def gyro_bias_variance(self) -> float:
        """The variance of :attr:`gyro_bias` (0 when the bias is not estimated)."""
        return float(self._kf.P[BIAS, BIAS]) if self._estimate_bias else 0.0

    @property
    def stationary(self) -> bool:
        """Whether the zero-rate update is being held (see ``stationary_hold``)."""
        return self._stationary

    def resume(self, t: float, state: FloatArray, covariance: FloatArray | None = None, gyro_bias: float | None = None,
               gyro_bias_variance: float | None = None, bias_learned: bool = False) -> None:
        """Continue from an estimate published earlier (a restarted fusion
        service): the five published states, and their 5x5 covariance when
        given, at time ``t``; and the published gyro-bias estimate and its
        variance (the initial one when not given; the bias's cross-covariances
        are not published and start at zero). Why the bias: while the car
        moves it is not observable, so a restart that forgot it would turn the
        rest of the drive by the whole bias until the next stop; why its
        variance: with the initial one the filter read part of every turn as
        bias; ``bias_learned``: a stop had taught it (the radar's own yaw is
        then no longer wanted, ``radar_yaw_until_stop``)."""
        self._kf.x[:5, 0] = np.asarray(state, dtype=np.float64)
        if covariance is not None:
            self._kf.P[:5, :5] = np.asarray(covariance, dtype=np.float64)
        if gyro_bias is not None and self._estimate_bias and np.isfinite(gyro_bias):
            self._kf.x[BIAS, 0] = float(gyro_bias)
        if gyro_bias_variance is not None and self._estimate_bias and np.isfinite(gyro_bias_variance) and gyro_bias_variance > 0:
            self._kf.P[BIAS, BIAS] = float(gyro_bias_variance)
        self._time = float(t)
        if bias_learned and self._learned_at is None:
            self._learned_at = float(t)
        self._has_moved = True  # a run under way: a stop now may be a rolling one

    def process_imu(self, t: float, wz: float, ax: float, ay: float) -> None:
        """Fuse one IMU sample (raw gyro z, accelerometer x and y, body frame);
        while the vehicle stands still (``stationary_hold``) the zero yaw rate
        is measured with it, until the radar or the IMU itself
        (:class:`~fdrio.fusion.stillness.StillnessWatch`) sees it move.

        The IMU's own test for a start comes first, so a hold that ends here
        rolls the bias back before the predict (the saved bias variance then
        grows by this sample's random walk, as the predict's does); the
        predict and the update are then one compiled call
        (:mod:`fdrio.fusion.kalman_step`)."""
        dt = self._elapsed(t)
        watched = self._still_since is not None or self._parked()  # a parked start is watched from the first sample
        if watched and self._config.stationary_hold and self._watch.moved(wz, ax, ay):
            self._end_hold()  # the IMU saw the start before the radar could
            self._still_since = None
            self._moved_at = float(t)
            self._has_moved = True
        gyro = wz if self._estimate_bias else wz - self._config.gyro_bias
        if self._stationary:
            z, h, r = np.array([[gyro], [ax], [ay], [0.0]]), self._h_imu_still, self._r_imu_still
        else:
            z, h, r = np.array([[gyro], [ax], [ay]]), self._h_imu, self._r_imu
        # dt = 0 (the first measurement, or a stamp repeated) predicts with F = I
        # and Q = 0: exactly no predict, as _predict_to skips it
        q1, q2, q3 = self._q_terms
        self._kf.x, self._kf.P = self._imu_step(self._kf.x, self._kf.P, dt, self._config.rotating_frame, q1, q2, q3, z, h, r)

    def process_radar(
        self, t: float, vx: float, vy: float, wz: float, quality: float, *, yaw_measured: bool = True, pair_dt: float = 0.0,
        own_wz: float | None = None,
    ) -> None:
        """Fuse one radar odometry velocity; ``quality`` is the correlation
        peak figure, used only with ``adaptive_radar_noise``.

        ``yaw_measured`` False: ``wz`` is the gyro's turn (the registration's
        rotation prior), not a radar measurement, so only (vx, vy) are fused;
        with ``radar_yaw_until_stop``, ``own_wz`` (the radar's own de-skewed
        yaw rate of that pair, when measured) is fused on a moving pair until
        a stop has taught the bias: with ``radar_yaw_as_bias`` as the bias,
        ``wz - own_wz``, else in the place of ``wz``.
        ``pair_dt``: the time between the pair's scans, for
        ``radar_mean_velocity`` (the velocity is the mean over that interval).
        """
        self._predict_to(t)
        speed = float(np.hypot(vx, vy))
        yaw, disagreement = wz, None
        if not yaw_measured and self.wants_radar_yaw and speed >= self._config.stationary_speed:
            self._moved_unlearned = True
            if own_wz is not None and self._config.radar_yaw_as_bias:
                disagreement = wz - own_wz  # the gyro's rate over the pair less the radar's: the bias
            elif own_wz is not None:
                yaw, yaw_measured = own_wz, True
        rows = [VX, VY, WZ] if yaw_measured else [VX, VY]
        z = np.array([[vx], [vy], [yaw]])[: len(rows)]
        h = self._h_radar[: len(rows)].copy()
        if self._config.radar_mean_velocity and pair_dt > 0.0:
            z[0, 0], z[1, 0] = turned(z[0, 0], z[1, 0], -0.5 * wz * pair_dt)  # the chord, in the mid-pair frame
            h[:2] = self._mean_velocity_rows(0.5 * pair_dt)
        r = self._radar_noise(quality)[np.ix_(range(len(rows)), range(len(rows)))]
        self._kf.update(z, R=r, H=h)
        if disagreement is not None:
            self._kf.update(np.array([[disagreement]]), R=np.array([[self._config.radar_yaw_noise**2]]), H=self._h_bias)
        # a pair that began before the IMU saw the vehicle start is not a stop
        still = self._still_pair(speed) and t - pair_dt >= self._moved_at
        if not still:
            self._still_since = None
            self._has_moved = True
        elif self._still_since is None:
            self._still_since = t - pair_dt
            if not self._parked():
                self._watch.reset()  # the stop's own statistics, from its start (a parked start's: from the data's)
        # a stop counts once it has lasted stationary_hold_after_s (0 for the
        # old refined preset: at once); a shorter one may be a rolling stop
        counts = still and (self._parked() or t - self._still_since >= self._config.stationary_hold_after_s)
        if self._config.stationary_hold:
            if counts and not self._stationary and self._config.stationary_hold_after_s > 0:
                self._learn_bias_from_stop()
            if self._stationary and not counts:
                self._end_hold()
            self._stationary = counts
        if counts:
            self._kf.update(np.zeros((1, 1)), R=self._r_stationary, H=self._h_stationary)
            if self._config.stationary_hold and speed < self._config.stationary_speed:
                self._save_bias()

    def _parked(self) -> bool:
        """With ``stationary_hold_at_start``: the vehicle has not moved since
        the data began, so a standstill now is no rolling stop."""
        return self._config.stationary_hold_at_start and not self._has_moved

    def _still_pair(self, speed: float) -> bool:
        """Whether a radar pair says "standing still": below ``stationary_speed``;
        with ``stationary_hold_after_s``, a stop already under way also goes on
        through a pair below twice that (hysteresis: the radar's speed noise
        at a standstill must not cut one stop into several short ones)."""
        limit = self._config.stationary_speed
        if self._still_since is not None and self._config.stationary_hold_after_s > 0:
            limit *= STOP_EXIT_FACTOR
        return speed < limit

    def _save_bias(self) -> None:
        """Keep the bias as it is at the end of a truly still pair."""
        if self._config.stationary_rollback and self._estimate_bias:
            self._bias_save = (float(self._kf.x[BIAS, 0]), float(self._kf.P[BIAS, BIAS]))

    def _end_hold(self) -> None:
        """The held stop ends: with ``stationary_rollback``, the bias goes back to
        the last save (see the module docstring); its cross-covariances are
        dropped, which keeps ``P`` positive semi-definite."""
        self._stationary = False
        if self._bias_save is None:
            return
        bias, variance = self._bias_save
        self._bias_save = None
        self._kf.x[BIAS, 0] = bias
        self._kf.P[BIAS, :] = 0.0
        self._kf.P[:, BIAS] = 0.0
        self._kf.P[BIAS, BIAS] = variance

    def _learn_bias_from_stop(self) -> None:
        """A stop has lasted long enough to count: its mean gyro reading so
        far is a measurement of the bias (the yaw rate of a standing car is
        zero), with the variance of a mean of that many readings; the held
        zero-rate update then goes on from here."""
        if not self._estimate_bias or self._watch.count == 0:
            return
        if self._learned_at is None:
            self._learned_at = self._time
        variance = self._config.imu_noise[0] ** 2 / self._watch.count + self._config.stationary_rate_noise**2
        self._kf.update(np.array([[self._watch.mean_rate]]), R=np.array([[variance]]), H=self._h_bias)

    def _mean_velocity_rows(self, half: float) -> FloatArray:
        """``H`` of the velocity ``half`` seconds before the filter time:
        ``v - half * dv/dt``, with ``dv/dt = a`` (plus ``-w x v`` in the
        rotating frame, linearised at the current yaw rate)."""
        h = np.zeros((2, self._kf.dim_x))
        h[0, VX] = h[1, VY] = 1.0
        h[0, AX] = h[1, AY] = -half
        if self._config.rotating_frame:
            wz = float(self._kf.x[WZ, 0])
            h[0, VY] = -half * wz
            h[1, VX] = half * wz
        return h

    # -- model ----------------------------------------------------------
    def transition(self, dt: float) -> FloatArray:
        """State transition over ``dt`` (:func:`fdrio.fusion.model.transition_matrix`,
        at the current yaw rate in the rotating frame)."""
        wz = float(self._kf.x[WZ, 0]) if self._config.rotating_frame else 0.0
        return transition_matrix(self._kf.dim_x, dt, wz)

    def process_covariance(self, dt: float) -> FloatArray:
        """Exact discrete process noise of the white-noise model over ``dt``:
        ``Q1 dt + Q2 dt^2 + Q3 dt^3`` with the coefficient matrices made once
        (the IMU's stamps jitter, so ``dt`` is rarely the previous one)."""
        return process_noise(*self._q_terms, dt)

    def _process_terms(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The matrices of ``dt``, ``dt^2`` and ``dt^3`` in the process noise:
        white noise on the rates, and on the accelerations integrated into
        the velocities (``q dt^3 / 3`` on a velocity, ``q dt^2 / 2`` between it
        and its acceleration, ``q dt`` on the acceleration)."""
        n = self._kf.dim_x
        q1, q2, q3 = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        for i in (VX, VY, WZ):
            q1[i, i] = self._q[i]
        for v, a in ((VX, AX), (VY, AY)):
            q3[v, v] = self._q[a] / 3.0
            q2[v, a] = q2[a, v] = self._q[a] / 2.0
            q1[a, a] = self._q[a]
        if self._estimate_bias:
            q1[BIAS, BIAS] = self._config.gyro_bias_noise
        return q1, q2, q3

    def _elapsed(self, t: float) -> float:
        """Seconds from the filter time to a measurement at ``t`` (0 for the
        first one, which only sets the clock), and the clock moved to ``t``."""
        if self._time is None:
            self._time = float(t)
            return 0.0
        dt = float(t) - self._time
        if dt < 0.0:
            raise ValueError(
                f"measurement at t={t:.6f} s is older than the filter time {self._time:.6f} s: "
                "feed measurements in time order"
            )
        self._time = float(t)
        return dt

    def _predict_to(self, t: float) -> None:
        dt = self._elapsed(t)
        if dt > 0.0:
            self._kf.predict(F=self.transition(dt), Q=self.process_covariance(dt))

    def _radar_noise(self, quality: float) -> FloatArray:
        if not self._config.adaptive_radar_noise:
            return self._r_radar
        quality = float(quality)
        typical = self._quality_sum / self._quality_count if self._quality_count else quality
        scale = quality_noise_scale(quality, typical)
        if quality > 0.0 and np.isfinite(quality):
            self._quality_sum += quality
            self._quality_count += 1
        return self._r_radar * scale


def small_inverse(m: FloatArray) -> FloatArray:
    """Inverse of a square matrix: in closed form up to 3 x 3 (the
    innovation covariances of this filter, inverted at every IMU sample;
    ``np.linalg.inv`` costs about 20 us a call on them), else numpy's."""
    n = m.shape[0]
    if n == 1:
        return 1.0 / m
    if n == 2:
        a, b, c, d = m.ravel().tolist()
        return np.array([[d, -b], [-c, a]]) / (a * d - b * c)
    if n == 3:
        a, b, c, d, e, f, g, h, i = m.ravel().tolist()
        co_a, co_b, co_c = e * i - f * h, f * g - d * i, d * h - e * g
        adjugate = [[co_a, c * h - b * i, b * f - c * e], [co_b, a * i - c * g, c * d - a * f], [co_c, b * g - a * h, a * e - b * d]]
        return np.array(adjugate) / (a * co_a + b * co_b + c * co_c)
    return np.linalg.inv(m)


def quality_noise_scale(quality: float, typical: float) -> float:
    """Factor on the radar noise *variance* for a scan of peak ``quality`` when
    the scans so far averaged ``typical``: ``(typical / quality)^2``, clipped
    to [1/4, 100]; a non-positive or non-finite quality gets the maximum."""
    if not (quality > 0.0 and np.isfinite(quality)) or not (typical > 0.0 and np.isfinite(typical)):
        return _QUALITY_SCALE_MAX
    return float(np.clip((typical / quality) ** 2, _QUALITY_SCALE_MIN, _QUALITY_SCALE_MAX))
