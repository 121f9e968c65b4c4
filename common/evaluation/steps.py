"""The steps from the first ``refined`` preset to today's default, each
scored on one sequence (``fdrio ablation --steps``).

Why a table of steps: every switch of the default was adopted because it
measured better on several drives; this table lets anyone re-measure each
one's effect on their own data, in the order they were added:

1. the refined front end, radar yaw fused, the gyro bias estimated at stops
   (the zero-rate update once per still radar pair);
2. + the gyro's turn as each pair's rotation (the radar measures only the
   translation);
3. + the zero-rate update held at every IMU sample through a stop;
4. + the radar velocity fused as the mean over its pair;
5. + the trapezoid rule between events;
6. + the radar noise as ``fdrio noise`` measures it;
7. + a stop counts once it has lasted 1.5 s (its gyro mean since its start
   is then the bias; shorter ones may be rolling stops in a turn);
8. + what a stop's last moments taught the bias is taken back when it ends
   (a pull-away in a turn starts turning before it reads as moving);
9. + a standstill the data begin with counts at once (a parked car is not
   rolling);
10. + the radar's own de-skewed yaw fused until a stop has taught the bias
    (a drive that starts moving has no stop to learn it from);
11. + each scan of that yaw's span de-skewed at its own velocity (a car
    speeding up was swept faster at the span's end than at its start);
12. + that yaw fused as a measurement of the gyro bias rather than of the
    yaw rate: the default preset.

The radar front end runs twice (with and without the gyro's turn); the filter
variants re-fuse those outputs.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Callable

from ..config import FdrioConfig
from ..datasets.base import SequenceReader
from ..presets import DEFAULT_PRESET, MEASURED_RADAR_NOISE, apply_preset
from .ablation import AblationRow, RadarPasses, scored_row

Change = Callable[[FdrioConfig], None]


def _first_refined(config: FdrioConfig) -> None:
    config.radar = dataclasses.replace(config.radar, gyro_prior=False)
    config.kalman = dataclasses.replace(
        config.kalman, stationary_hold=False, stationary_hold_after_s=0.0, stationary_rollback=False, stationary_hold_at_start=False,
        radar_yaw_until_stop=False, radar_mean_velocity=False, integration="hold", radar_noise=FdrioConfig().kalman.radar_noise,
        radar_yaw_as_bias=False,
    )
    config.radar = dataclasses.replace(config.radar, own_yaw_scan_velocities=False)


def _set(section: str, **changes: object) -> Change:
    def apply(config: FdrioConfig) -> None:
        setattr(config, section, dataclasses.replace(getattr(config, section), **changes))

    return apply


#: (name, change on top of the previous step)
STEPS: tuple[tuple[str, Change], ...] = (
    ("first refined preset (radar yaw, bias at stops)", _first_refined),
    ("+ gyro turn per pair", _set("radar", gyro_prior=True)),
    ("+ zero-rate held through stops", _set("kalman", stationary_hold=True)),
    ("+ radar velocity as the pair mean", _set("kalman", radar_mean_velocity=True)),
    ("+ trapezoid integration", _set("kalman", integration="trapezoid")),
    ("+ measured radar noise", _set("kalman", radar_noise=MEASURED_RADAR_NOISE)),
    ("+ a stop counts after 1.5 s", _set("kalman", stationary_hold_after_s=1.5)),
    ("+ the stop's end rolled back", _set("kalman", stationary_rollback=True)),
    ("+ a standstill at the start counts at once", _set("kalman", stationary_hold_at_start=True)),
    ("+ the radar's own yaw until the first stop", _set("kalman", radar_yaw_until_stop=True)),
    ("+ each scan of its span at its own velocity", _set("radar", own_yaw_scan_velocities=True)),
    (f"+ that yaw as a measurement of the bias (= {DEFAULT_PRESET})", _set("kalman", radar_yaw_as_bias=True)),
)


def step_configs() -> list[tuple[str, FdrioConfig]]:
    """The cumulative configurations, first to last (the last is the default preset)."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    _first_refined(config)
    out = []
    for name, change in STEPS:
        change(config)
        out.append((name, copy.deepcopy(config)))
    return out


def run_steps(reader: SequenceReader, *, step: int, workers: int | None = None, progress: bool = True,
              first_number: int = 1) -> list[AblationRow]:
    """Each step's KITTI drift on ``reader`` (numbered from ``first_number``)."""
    gt = reader.ground_truth()
    if gt is None:
        raise ValueError(f"{reader.root}: the steps need ground truth")
    passes = RadarPasses(reader, workers, progress)
    rows = [scored_row(number, name, gt, passes.fused(config), step)
            for number, (name, config) in enumerate(step_configs(), start=first_number)]
    return rows
