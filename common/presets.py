"""Named configurations: the paper's exactly, and ours with the refinements on.

Why presets: the paper's configuration must stay reproducible with one word,
while a user wants the best measured configuration without learning a dozen
switches. A preset is applied first; a ``--config`` file then overrides it.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from .config import FdrioConfig
from .radar.odometry import refined_radar_config


#: (vx, vy m/s, wz rad/s): the robust std of the radar's pair velocity against
#: ground truth, median over five simulated drives (Boreas seeds 11-13, MulRan
#: seeds 21-22, 300 s each) as ``fdrio noise`` prints it (README, "Noise
#: figures"); the paper's defaults (0.1, 0.1, 0.2) put the yaw at 75x its error
MEASURED_RADAR_NOISE = (0.043, 0.051, 0.0026)


def _paper(config: FdrioConfig) -> FdrioConfig:
    return config


def _refined(config: FdrioConfig) -> FdrioConfig:
    """The best configuration measured (README, "Ablation"). Radar: the
    small-angle and sub-pixel fixes of the front end, the polar warp on the
    8-bit levels (as accurate, faster: README "Speed"), and each pair's
    rotation taken from the gyro where the IMU covers it (the radar then
    measures the translation; without an IMU it falls back to its own
    rotation). Filter: the gyro bias estimated on line (a 6th state), learned
    at every stop by the zero-rate update held through the stop (a stop
    counts once it has lasted 1.5 s: rolling stops teach nothing; a
    standstill the data begin with counts at once, ``stationary_hold_at_start``;
    what its last moments taught is taken back when it ends, see
    ``KalmanConfig.stationary_rollback``); until a stop has taught it,
    the radar's own de-skewed yaw over spans of eight scans, each scan at
    its own velocity, fused as a measurement of the bias
    (``KalmanConfig.radar_yaw_until_stop``, whose companions
    ``radar_yaw_as_bias`` and ``RadarConfig.own_yaw_scan_velocities`` are
    on by default: alone they do nothing); the radar
    velocity fused as the mean over its pair; the rotating-frame term; the
    trapezoid rule between events; the radar noise as ``fdrio noise``
    measures it (:data:`MEASURED_RADAR_NOISE`)."""
    config.radar = dataclasses.replace(refined_radar_config(config.radar), gyro_prior=True, cartesian_levels="8bit")
    config.kalman = dataclasses.replace(
        config.kalman,
        estimate_gyro_bias=True,
        stationary_speed=0.05,
        stationary_hold=True,
        stationary_hold_after_s=1.5,
        stationary_hold_at_start=True,
        stationary_rollback=True,
        radar_yaw_until_stop=True,
        rotating_frame=True,
        radar_mean_velocity=True,
        integration="trapezoid",
        radar_noise=MEASURED_RADAR_NOISE,
    )
    return config


PRESETS: dict[str, Callable[[FdrioConfig], FdrioConfig]] = {
    "paper": _paper,
    "refined": _refined,
}

#: what every command uses when no preset is named: the best measured one
#: (``paper`` reproduces the paper exactly)
DEFAULT_PRESET = "refined"


def apply_preset(config: FdrioConfig, name: str) -> FdrioConfig:
    """Switch ``config`` to the named preset (``paper`` changes nothing)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return PRESETS[name](config)
