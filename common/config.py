"""One typed configuration for the whole system; its defaults are the paper's.

Why one place: the paper's settings (640 px images, angular upsampling x4, the
high-pass filter on, a hand-tuned gyro bias, no motion compensation) must be
reproducible exactly, while every refinement we add is a named switch that is
off in that configuration. A TOML file overrides any field; unknown keys are an
error so that a typo never silently runs the defaults.

Example ``fdrio.toml``::

    [radar]
    peak_refinement = "parabolic"
    [kalman]
    estimate_gyro_bias = true
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message names the key."""


@dataclass
class RadarConfig:
    """Phase-correlation radar odometry front end."""

    #: side of the square cartesian image, pixels (paper: 640)
    image_size: int = 640
    #: cartesian resolution in m/px; ``None`` takes the dataset's default
    #: (Boreas 0.2384 as its devkit, which at 640 px spans about +-76 m)
    resolution: float | None = None
    #: angle-axis upsampling of the polar-warped magnitudes (paper: 4)
    angular_upsample: int = 4
    #: high-pass filter both images before the rotation step (paper: on)
    high_pass: bool = True
    #: apodisation window before the FFTs: "none" (paper), "hann", or "disc"
    #: (a cosine-tapered disc: rotation invariant, so the square image border
    #: and the window do not correlate at zero rotation)
    window: str = "none"
    #: blank the cartesian image closer than this to the sensor, metres
    #: (near-range returns are fixed to the sensor; 0 = off, paper). Needs a
    #: window other than "none" to be tapered; with "none" it is a hard mask
    near_range_mask: float = 0.0
    #: fraction of the angular frequencies kept in the rotation phase
    #: correlation (1 = all, paper); the upsampled angle axis carries only
    #: interpolation images above 1 / angular_upsample, which lock the peak to
    #: whole base samples, and its highest ones hold the polar grid's pattern
    rotation_angular_cutoff: float = 1.0
    #: exponent of the normalisation of the rotation cross-power: 1 = phase
    #: only (paper), 0 = plain cross-correlation (the strong, scene-made
    #: spectral lines outweigh the noise-like rest; more robust on real scans)
    rotation_whitening: float = 1.0
    #: how the rotation step phase-correlates the polar images: "2d" (the
    #: paper: 2-D phase correlation over radius x angle, the radius shift
    #: ignored) or "radial_sum" (the cross-power summed over the radii
    #: first: a 1-D correlation along the angle, an inverse FFT of 2880
    #: points per pair instead of 319 x 2880: 3 ms instead of 40 here)
    rotation_correlation: str = "2d"
    #: refine the Fourier-Mellin angle: "none" (paper) or "translation_peak"
    #: (search the angle that maximises the translation correlation peak
    #: around the coarse one: the trap fix that uses the whole image)
    rotation_refinement: str = "none"
    #: interpolation when the later image is turned back: "linear" (paper's
    #: plain choice) or "cubic". Linear interpolation blurs by an amount that
    #: depends on the angle (none at exactly 0), which biases the angle search
    #: towards 0 on real scans; cubic blurs far less
    turn_interpolation: str = "linear"
    #: how the polar-to-cartesian warp interpolates the sweep's 8-bit levels:
    #: "float" (the Boreas devkit's way, as the paper: levels / 255 in float,
    #: then bilinear) or "8bit" (bilinear on the levels, rounded to a level:
    #: the data's own precision, and the warp's source a quarter the size, so
    #: it takes about 3 ms less per scan; the drift moved by under 0.001 % on
    #: five simulated drives, README "Speed")
    cartesian_levels: str = "float"
    #: half-width and step (degrees) of the "translation_peak" angle search
    rotation_search_span: float = 1.0
    rotation_search_step: float = 0.25
    #: downsampling factor of the images the coarse grid of that search
    #: correlates (1 = full size); the last three trials, which place the
    #: angle, always use the full images. 2 makes each grid trial a quarter
    #: of the cost (a 320 px correlation at 640 px)
    rotation_search_downsample: int = 1
    #: Gaussian weighting (sigma, cycles/px) of the translation cross-power
    #: spectrum: 0 = off (paper: pure phase correlation, every frequency equal,
    #: the noise-only high frequencies included)
    correlation_lowpass: float = 0.0
    #: threads per FFT (1: parallelism comes from worker processes)
    fft_threads: int = 1
    #: sub-pixel peak refinement: "none" (paper, integer argmax), "parabolic",
    #: or "gaussian" (a parabola through the log of the three samples: exact
    #: for the Gaussian peak that ``correlation_lowpass`` makes)
    peak_refinement: str = "none"
    #: reject a registration whose peak quality is below this (0 = never, paper)
    min_quality: float = 0.0
    #: use every n-th scan (paper: 2 on Boreas, 1 on MulRan)
    skip: int = 1
    #: register each pair on images de-skewed to their mid-sweep pose (see
    #: fdrio.radar.motion): every pixel moved by the sensor motion between
    #: its azimuth's time and the scan timestamp, at the velocity of the
    #: previous registration. Off in the paper: the sweep-time offset of
    #: the left and right sides otherwise reads as a speed-dependent yaw bias.
    #: Off in the refined preset too: on the simulated drives it removes that
    #: bias and nearly halves radar-only drift, but the fused drift got worse
    motion_compensation: bool = False
    #: where scans are de-skewed (``motion_compensation``, and the radar's own
    #: yaw of ``KalmanConfig.radar_yaw_until_stop``), also undo the FMCW
    #: Doppler range shift with this constant, seconds per m/s of closing
    #: speed. None: the scan's sensor's, which the readers set (Boreas and
    #: MulRan 0.049, Oxford none: ``fdrio.datasets.constants``); 0: do not
    doppler_beta: float | None = None
    #: take each pair's rotation from the IMU: the later image is turned back
    #: by the gyro's integrated turn over the pair (when the IMU covers it)
    #: instead of by a radar estimate, and the radar then measures the
    #: translation only. Off in the paper. Why: the gyro's turn over a
    #: quarter second is far more precise than any image estimate (its bias
    #: moves it by thousandths of a degree), it is not biased by the motion
    #: distortion, and it spares the whole rotation search
    gyro_prior: bool = False
    #: where the filter wants the radar's own de-skewed yaw beside a
    #: gyro-turned pair (``KalmanConfig.radar_yaw_until_stop``), measure it on
    #: the pairs ending at every this many scans (by index; 1: every pair).
    #: Why not every pair: it costs several times a gyro-turned pair, and its
    #: error is mostly systematic, so more pairs buy nothing: every fourth
    #: measured as well as every second and every one on ten simulated
    #: drives that start moving, and with the span of eight every second
    #: was ahead on twenty only within their scatter, a sixth slower (README, "Presets")
    own_yaw_every: int = 4
    #: ... and only where the gyro turns slower than this (rad/s, bias
    #: included: 0.02 leaves room for a bias of 0.01). Why: on a curve the
    #: scene looks alike turned about the curve's centre and shifted along
    #: it, so the radar trades turn for lateral shift: in one steady 0.03
    #: rad/s curve of a simulated drive it read 40 % too little turn for 8 s,
    #: and taught the bias twice its value
    own_yaw_max_rate: float = 0.02
    #: ... found by this many parabolas through three trials, each centred
    #: on the last one's vertex (the first on the gyro's turn). Why two: a
    #: parabola through trials centred off the correlation's top leans its
    #: vertex towards the centre trial, so one alone gave back part of the
    #: gyro bias the measurement must teach; a third moved nothing more
    #: (README, "Presets"). All but the last run their three trials on the
    #: half-size search images (``rotation_search_downsample``): they only
    #: have to land near the top, at a quarter of a full-size one's cost
    own_yaw_centrings: int = 2
    #: ... from the scan this many scans back to the pair's last (1: the
    #: pair's own two scans), around the gyro's turn over them; what the radar
    #: and the gyro disagree by over those scans then stands for the pair's
    #: (:meth:`fdrio.radar.deskewed_yaw.DeskewedYaw.measure`). Why: what
    #: leans the measurement is mostly fixed per registration, not per
    #: second, so a longer span divides it. Eight (two seconds at 4 Hz)
    #: measured better than one and two on ten held-out drives that start
    #: moving (README, "Presets")
    own_yaw_span: int = 8
    #: ... with each scan of the span de-skewed at its own velocity: the
    #: pair's for the later one, and for the earlier the one a constant
    #: acceleration gives from the pair's and the span's mean
    #: (:func:`fdrio.radar.deskewed_yaw.velocity_at_span_start`). Why: the
    #: two scans of a span were swept two seconds apart, and de-skewed at one
    #: velocity they differ by a shear that reads as a turn: -2e-3 rad/s per
    #: m/s^2 of speed-up on a simulated drive, where the bias to be taught is
    #: 4e-3 (README, "Presets"). False: both at the pair's velocity
    own_yaw_scan_velocities: bool = True


@dataclass
class KalmanConfig:
    """The 5-state linear Kalman filter [vx, vy, wz, ax, ay]."""

    #: run the filter at all; False integrates the raw radar registrations
    #: (the paper's "Radar Only" ablation, test #1)
    enabled: bool = True
    #: gyro bias subtracted from the yaw rate through the control input, rad/s
    #: (the paper's one per-dataset tuned parameter; 0 = no compensation)
    gyro_bias: float = 0.0
    #: estimate the gyro bias on line instead of using ``gyro_bias``
    estimate_gyro_bias: bool = False
    #: zero-rate update: when a radar measurement says the vehicle is slower
    #: than this (m/s), the yaw rate is also measured as exactly zero, which
    #: makes the gyro bias observable at every stop (0 = off, the paper)
    stationary_speed: float = 0.0
    #: standard deviation of that zero yaw-rate pseudo-measurement, rad/s
    stationary_rate_noise: float = 0.001
    #: scale the radar measurement noise by the correlation peak quality
    adaptive_radar_noise: bool = False
    #: fuse the radar velocity measurements (off for the IMU-only ablation)
    use_radar: bool = True
    #: fuse the IMU samples (off for the radar-only ablations)
    use_imu: bool = True
    #: process noise spectral densities for [vx, vy, wz, ax, ay]
    process_noise: tuple[float, float, float, float, float] = (0.5, 0.5, 0.05, 2.0, 2.0)
    #: radar measurement noise standard deviations for (vx, vy, wz)
    radar_noise: tuple[float, float, float] = (0.1, 0.1, 0.2)
    #: IMU measurement noise standard deviations for (wz, ax, ay)
    imu_noise: tuple[float, float, float] = (0.01, 0.3, 0.3)
    #: initial state standard deviations
    initial_std: tuple[float, float, float, float, float] = (1.0, 1.0, 0.1, 1.0, 1.0)
    #: with ``estimate_gyro_bias``: initial standard deviation of the bias, rad/s
    gyro_bias_initial_std: float = 0.01
    #: with ``estimate_gyro_bias``: random-walk spectral density of the bias, rad^2/s^3
    gyro_bias_noise: float = 1e-8
    #: body-frame kinematics dv/dt = a - w x v in the prediction (paper: off),
    #: so the centripetal acceleration of a turn is not integrated into vy
    rotating_frame: bool = False
    #: the radar velocity is the MEAN over its scan pair (displacement / dt),
    #: which under the constant-acceleration model is the velocity half a pair
    #: before the later scan: ``H`` gets ``-dt/2`` on the accelerations (and
    #: the chord is turned to the mid-pair heading). Off in the paper, which
    #: takes it as the velocity at the later scan: a lag of dt/2 that reads
    #: every speed-up as too slow and every braking as too fast
    radar_mean_velocity: bool = False
    #: hold the zero-rate update at every IMU sample for as long as the last
    #: radar measurement said "standing still", not only at the radar's own
    #: instants: the bias is then the mean gyro over the whole stop (0 = off)
    stationary_hold: bool = False
    #: the hold begins only once the radar has said "standing still" for this
    #: long (s, from the first still pair's start): a car that rolls to a near
    #: stop in a turn and goes on within a second still turns, slowly, and
    #: holding its yaw rate at zero then teaches the bias that turn
    stationary_hold_after_s: float = 0.0
    #: with ``stationary_hold_after_s``: a standstill that began with the data
    #: (the vehicle has not moved since the recording started) counts at once.
    #: Why: a car that has not moved yet is parked, not rolling through a turn,
    #: and a drive that starts with a standstill shorter than the wait (1.5 s,
    #: as in the issue's held-out drive) otherwise never learns the bias there
    stationary_hold_at_start: bool = False
    #: with ``stationary_hold`` and ``estimate_gyro_bias``: when a held stop
    #: ends, take back what the held updates taught the bias since the end
    #: of the last pair that said "still" by ``stationary_speed`` itself (not
    #: by the exit hysteresis). Why: a car pulling away in a turn turns
    #: slowly before the radar or the IMU can tell it moves, and the held zero
    #: rate reads that turn as bias (3e-4 rad/s in one 0.5 s pull-away)
    stationary_rollback: bool = False
    #: with ``estimate_gyro_bias``: until a stop has taught the bias, fuse the
    #: radar's own de-skewed yaw (``RadarMeasurement.own_wz``, which the
    #: pipeline then measures beside each gyro-turned pair:
    #: :mod:`fdrio.radar.deskewed_yaw`) on every moving pair; after it, never.
    #: Why: a drive that starts moving has no stop to learn the bias from, and
    #: every turn carries the whole unknown bias until its first one; the
    #: de-skewed radar yaw is good to a few 1e-4 rad/s on the mean, far better
    #: than that and worse than what a stop teaches (README, "Presets")
    radar_yaw_until_stop: bool = False
    #: with ``radar_yaw_until_stop``: fuse that yaw as a measurement of the
    #: gyro bias, what the pair's gyro rate exceeds it by (the gyro and the
    #: radar disagree over the span by the bias alone), with the standard
    #: deviation ``radar_yaw_noise``. Why not as the yaw rate: the filter's
    #: rate follows the gyro from sample to sample, so a rate measurement
    #: taught the bias only through one sample's noise (0.01 rad/s), and the
    #: bias's standard deviation stayed above 1e-3 rad/s for the whole of a
    #: drive that never stops (README, "Presets"). False: as the yaw rate,
    #: with ``radar_noise[2]``
    radar_yaw_as_bias: bool = True
    #: with ``radar_yaw_as_bias``: the standard deviation of the radar's own
    #: yaw over its spans, rad/s, as ``fdrio noise`` measures it on five
    #: simulated drives (README, "Noise figures": 0.00045). Its error follows
    #: the scene, so it is not white: 0.0026 (the pair's radar yaw noise)
    #: measured level with it on twenty moving-start drives, better on both
    #: numbers on 8 and worse on 6 (README, "Presets"), and the measured
    #: value stays, chosen on drives the comparison did not use
    radar_yaw_noise: float = 0.00045
    #: how the fused velocity is integrated between two events: "hold" (the
    #: velocity after the earlier event over the whole interval) or
    #: "trapezoid" (the mean of the velocities after both events: exact for a
    #: velocity that changes linearly, where "hold" lags by half an IMU period)
    integration: str = "hold"


@dataclass
class StreamConfig:
    """How the services talk over Zenoh."""

    #: key-expression namespace: keys are ``fdrio/<vehicle>/...``
    vehicle: str = "demo"
    #: "lossless" (evaluation: reliable, blocking, nothing dropped) or
    #: "live" (real sensors: newest scan wins, drops counted)
    mode: str = "lossless"
    #: replay speed: 1.0 real time, k for k x real time, 0 = as fast as the
    #: pipeline takes it
    rate: float = 0.0
    #: parallel scan-processing worker processes in radar_odometry
    workers: int = 2
    #: lossless mode: runs of 8 scans per worker that the replay may have sent
    #: and the odometry not yet answered (the window is ``credit_runs x workers
    #: x 8`` scans, about 1 MB each, queued at the odometry). Each run costs
    #: memory; with 2 a core of the 2-core machine idled part of the time
    #: (README "Speed")
    credit_runs: int = 4
    #: live mode: longest wall-clock wait (s) of the fusion service for the
    #: radar output an IMU sample should follow before it goes on without it
    live_hold_s: float = 1.0
    #: test hook: extra seconds radar_odometry spends per scan, to overload it
    #: on purpose (0 = off, the only sensible value outside tests)
    debug_delay_s: float = 0.0
    #: lossless mode: how long a service waits for one it depends on whose
    #: liveliness token went away (a crashed upstream, for the replay a
    #: consumer) before it ends cleanly with its end of stream; enough for a
    #: supervisor's restart (fdrio up, compose, systemd: a few seconds).
    #: 0 = wait for ever. Live mode always waits (sensors come back)
    peer_timeout_s: float = 30.0
    #: the logger closes its open MCAP chunk and fsyncs the file at least this
    #: often (wall clock, seconds), so a power cut loses at most this much of
    #: the log; 0 = only when a chunk fills (1 MB or 1 s of sensor time)
    fsync_seconds: float = 2.0
    #: MCAP chunk compression: "auto", "lz4", "zstd" or "none". "auto" is none in
    #: lossless mode, where the scans are logged as their PNGs, which no chunk
    #: compression shrinks (lz4 takes 5 % off such a log for about 2 ms of the
    #: logger's CPU per scan), and zstd in live mode, where the scans are
    #: decoded sweeps that zstd packs into 40 % fewer bytes than lz4
    mcap_compression: str = "auto"
    #: the logger writes the fused state and pose to the viewer channels (ROS 2
    #: /tf and /fdrio/odom, Foxglove /fdrio/pose and /fdrio/state) at every
    #: radar update and at most this often between (Hz of sensor time; 0 = at
    #: every IMU sample). The raw state and pose channels always hold every one
    view_hz: float = 20.0

    @property
    def log_compression(self) -> str:
        """The compression the logger uses (``mcap_compression`` with "auto" resolved)."""
        if self.mcap_compression != "auto":
            return self.mcap_compression
        return "none" if self.mode == "lossless" else "zstd"


@dataclass
class FdrioConfig:
    """Everything the method and the services read."""

    radar: RadarConfig = field(default_factory=RadarConfig)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    stream: StreamConfig = field(default_factory=StreamConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class _Mismatch(Exception):
    """A value does not fit a type annotation (turned into a ConfigError naming the key)."""


def _describe(hint: Any) -> str:
    """A type annotation in the words a TOML user reads."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is type(None):
        return "none (leave the key out)"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list, each value {_describe(args[0])}"
        if len(set(args)) == 1:
            return f"a list of {len(args)} values, each {_describe(args[0])}"
        return "a list [" + ", ".join(_describe(a) for a in args) + "]"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(hint, str(hint))


def _coerce(value: Any, hint: Any) -> Any:
    """``value`` converted to the annotated type ``hint``, or :class:`_Mismatch`.

    Why from the annotations: every field of every section is checked the
    same way, including fields added later, with no per-field list. Rules: a
    bool is never a number; an int accepts a float only when it is integral;
    a float accepts an int; a string accepts only a string; ``X | None``
    accepts None; a tuple checks its length and every element.
    """
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is type(None):
        if value is None:
            return None
        raise _Mismatch
    if origin in (typing.Union, types.UnionType):
        for option in args:
            try:
                return _coerce(value, option)
            except _Mismatch:
                continue
        raise _Mismatch
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise _Mismatch
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0]) for v in value)
        if len(value) != len(args):
            raise _Mismatch
        return tuple(_coerce(v, a) for v, a in zip(value, args))
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _Mismatch
        if isinstance(value, float) and not value.is_integer():
            raise _Mismatch
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _Mismatch
        return float(value)
    if hint is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    raise TypeError(f"fdrio.config: no rule for the annotation {hint!r}; add one to _coerce")


@functools.cache
def _field_types(cls: type) -> dict[str, Any]:
    """The evaluated annotations of a section class (they are strings here)."""
    return typing.get_type_hints(cls)


def _typed(section: Any, key: str, value: Any, where: str) -> Any:
    """``value`` as ``section.key``'s annotated type; a :class:`ConfigError`
    naming the key and the expected type otherwise."""
    hint = _field_types(type(section))[key]
    try:
        return _coerce(value, hint)
    except _Mismatch:
        raise ConfigError(f"{where}.{key}: expected {_describe(hint)}, got {value!r}") from None


def _apply(section: Any, values: dict[str, Any], where: str) -> None:
    names = {f.name: f for f in dataclasses.fields(section)}
    for key, value in values.items():
        if key not in names:
            raise ConfigError(f"{where}: unknown key '{key}' (known: {', '.join(sorted(names))})")
        setattr(section, key, _typed(section, key, value, where))


def config_from_dict(data: dict[str, Any], where: str = "config", base: FdrioConfig | None = None) -> FdrioConfig:
    """Build a configuration from nested dicts (a parsed TOML file) over
    ``base`` (default: the paper's configuration).

    A top-level ``preset = "NAME"`` replaces ``base``: the file then starts
    from that preset over the plain defaults. Why not over ``base``: a file
    that names a preset describes a whole configuration, and applying, say,
    ``paper`` over a refined base would silently keep the refinements.
    """
    config = copy.deepcopy(base) if base is not None else FdrioConfig()
    data = dict(data)
    preset = data.pop("preset", None)
    if preset is not None:
        from .presets import apply_preset  # lazily: the presets import the radar front end

        if not isinstance(preset, str):
            raise ConfigError(f"{where}: preset: expected a string, got {preset!r}")
        try:
            config = apply_preset(FdrioConfig(), preset)
        except ValueError as err:
            raise ConfigError(f"{where}: {err}") from None
    sections = {f.name for f in dataclasses.fields(config)}
    for name, values in data.items():
        if name not in sections:
            raise ConfigError(f"{where}: unknown section [{name}] (known: {', '.join(sorted(sections))})")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: [{name}] must be a table")
        _apply(getattr(config, name), values, f"{where} [{name}]")
    validate(config)
    return config


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The parsed TOML of a configuration file (errors name the file)."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None


def load_config(path: str | Path | None, base: FdrioConfig | None = None) -> FdrioConfig:
    """Read a TOML configuration file over ``base`` (default: the paper's
    configuration; a ``preset`` named in the file replaces it); ``None``
    gives ``base`` itself."""
    if path is None:
        return copy.deepcopy(base) if base is not None else FdrioConfig()
    return config_from_dict(read_config_file(path), str(path), base)


def to_toml(config: FdrioConfig) -> str:
    """The whole configuration as a TOML file that :func:`load_config` reads
    back to the same values (saved beside a run, handed to the services)."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (tuple, list)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return repr(v)

    lines: list[str] = []
    for section in dataclasses.fields(config):
        lines.append(f"[{section.name}]")
        for f in dataclasses.fields(getattr(config, section.name)):
            v = getattr(getattr(config, section.name), f.name)
            if v is not None:
                lines.append(f"{f.name} = {value(v)}")
        lines.append("")
    return "\n".join(lines)


def validate(config: FdrioConfig) -> None:
    """Reject values the method cannot run with, naming the key: first any
    value that does not have its field's annotated type (a value set in code
    or from a command-line flag is checked as a file's would be)."""
    for section in dataclasses.fields(config):
        values = getattr(config, section.name)
        for f in dataclasses.fields(values):
            _typed(values, f.name, getattr(values, f.name), section.name)
    r = config.radar
    if r.image_size < 16 or r.image_size % 2:
        raise ConfigError(f"radar.image_size must be an even number >= 16, got {r.image_size}")
    if r.angular_upsample < 1:
        raise ConfigError(f"radar.angular_upsample must be >= 1, got {r.angular_upsample}")
    if r.window not in ("none", "hann", "disc"):
        raise ConfigError(f"radar.window must be 'none', 'hann' or 'disc', got {r.window!r}")
    if r.rotation_correlation not in ("2d", "radial_sum"):
        raise ConfigError(f"radar.rotation_correlation must be '2d' or 'radial_sum', got {r.rotation_correlation!r}")
    if r.rotation_refinement not in ("none", "translation_peak"):
        raise ConfigError(f"radar.rotation_refinement must be 'none' or 'translation_peak', got {r.rotation_refinement!r}")
    if not 0.0 < r.rotation_angular_cutoff <= 1.0:
        raise ConfigError(f"radar.rotation_angular_cutoff must be in (0, 1], got {r.rotation_angular_cutoff}")
    if r.rotation_search_step <= 0 or r.rotation_search_span < r.rotation_search_step:
        raise ConfigError(
            f"radar.rotation_search_step must be positive and not above rotation_search_span, got {r.rotation_search_step}, {r.rotation_search_span}"
        )
    if r.rotation_search_downsample < 1 or r.image_size % r.rotation_search_downsample:
        raise ConfigError(f"radar.rotation_search_downsample must be >= 1 and divide image_size, got {r.rotation_search_downsample}")
    if r.cartesian_levels not in ("float", "8bit"):
        raise ConfigError(f"radar.cartesian_levels must be 'float' or '8bit', got {r.cartesian_levels!r}")
    if r.turn_interpolation not in ("linear", "cubic"):
        raise ConfigError(f"radar.turn_interpolation must be 'linear' or 'cubic', got {r.turn_interpolation!r}")
    if not 0.0 <= r.rotation_whitening <= 1.0:
        raise ConfigError(f"radar.rotation_whitening must be in [0, 1], got {r.rotation_whitening}")
    if r.near_range_mask < 0 or r.correlation_lowpass < 0 or r.fft_threads < 1:
        raise ConfigError("radar.near_range_mask and radar.correlation_lowpass must be >= 0 and radar.fft_threads >= 1")
    if r.peak_refinement not in ("none", "parabolic", "gaussian"):
        raise ConfigError(f"radar.peak_refinement must be 'none', 'parabolic' or 'gaussian', got {r.peak_refinement!r}")
    if r.skip < 1:
        raise ConfigError(f"radar.skip must be >= 1, got {r.skip}")
    if r.resolution is not None and r.resolution <= 0:
        raise ConfigError(f"radar.resolution must be positive, got {r.resolution}")
    if r.doppler_beta is not None and not 0.0 <= r.doppler_beta < 1.0:
        raise ConfigError(f"radar.doppler_beta must be in [0, 1) seconds, got {r.doppler_beta}")
    if config.kalman.stationary_hold_after_s < 0:
        raise ConfigError(f"kalman.stationary_hold_after_s must be >= 0, got {config.kalman.stationary_hold_after_s}")
    if r.own_yaw_every < 1:
        raise ConfigError(f"radar.own_yaw_every must be at least 1, got {r.own_yaw_every}")
    if r.own_yaw_centrings < 1:
        raise ConfigError(f"radar.own_yaw_centrings must be at least 1, got {r.own_yaw_centrings}")
    if r.own_yaw_span < 1:
        raise ConfigError(f"radar.own_yaw_span must be at least 1, got {r.own_yaw_span}")
    if r.own_yaw_max_rate <= 0:
        raise ConfigError(f"radar.own_yaw_max_rate must be positive, got {r.own_yaw_max_rate}")
    if not config.kalman.radar_yaw_noise > 0:
        raise ConfigError(f"kalman.radar_yaw_noise must be positive, got {config.kalman.radar_yaw_noise}")
    if config.kalman.integration not in ("hold", "trapezoid"):
        raise ConfigError(f"kalman.integration must be 'hold' or 'trapezoid', got {config.kalman.integration!r}")
    if config.stream.mode not in ("lossless", "live"):
        raise ConfigError(f"stream.mode must be 'lossless' or 'live', got {config.stream.mode!r}")
    if config.stream.rate < 0:
        raise ConfigError(f"stream.rate must be >= 0, got {config.stream.rate}")
    if config.stream.credit_runs < 1:
        raise ConfigError(f"stream.credit_runs must be >= 1, got {config.stream.credit_runs}")
    if config.stream.peer_timeout_s < 0 or config.stream.fsync_seconds < 0:
        raise ConfigError("stream.peer_timeout_s and stream.fsync_seconds must be >= 0")
    if not config.stream.view_hz >= 0:
        raise ConfigError(f"stream.view_hz must be >= 0, got {config.stream.view_hz!r}")
    if config.stream.mcap_compression not in ("auto", "zstd", "lz4", "none"):
        raise ConfigError(
            f"stream.mcap_compression must be 'auto', 'zstd', 'lz4' or 'none', got {config.stream.mcap_compression!r}"
        )
