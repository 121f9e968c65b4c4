"""Sensor geometry and conventions of each dataset: one place for each fact.

Values checked against the datasets' own tools (see the project README,
"Formats"). Readers, writers and the simulator all take them from here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RadarGeometry:
    """What a dataset's radar scan looks like on disk and in space."""

    n_azimuths: int
    n_bins: int
    range_resolution: float  # metres per range bin
    range_offset: float  # range of bin i is i * range_resolution + range_offset
    sweep_period: float  # seconds per revolution
    cart_resolution: float  # default m/px of the 640 px cartesian image


#: Navtech encoder ticks per revolution (Boreas, Oxford): azimuth = enc / 5600 * 2 pi
NAVTECH_ENCODER_SIZE = 5600
#: metadata columns in front of the power in Boreas/Oxford PNG rows
NAVTECH_META_COLUMNS = 11

#: Boreas switched radar firmware on 2021-09-21: finer range bins after it
BOREAS_RESOLUTION_SWITCH_UNIX = 1632182400
BOREAS_OLD = RadarGeometry(400, 3360, 0.0596, -0.31, 0.25, 0.2384)
BOREAS_NEW = RadarGeometry(400, 6848, 0.04381, -0.31, 0.25, 0.2384)
#: the devkit zeroes bins closer than this (metres)
BOREAS_MIN_RANGE = 2.5
BOREAS_IMU_HZ = 200.0

MULRAN = RadarGeometry(400, 3360, 0.0595238, 0.0, 0.25, 0.2384)
MULRAN_IMU_HZ = 100.0

OXFORD = RadarGeometry(400, 3768, 0.0432, 0.0, 0.25, 0.2384)
