"""Sensor geometry and conventions of each dataset: one place for each fact.

Values checked against the datasets' own tools (see the project README,
"Formats"). Readers, writers and the simulator all take them from here.
"""

from __future__ import annotations

import math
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
    #: the FMCW radar's range shift per m/s of closing speed, seconds: a
    #: reflector the sensor moves towards at v is measured doppler_beta * v
    #: nearer than it is (0: none known)
    doppler_beta: float = 0.0

    def bins_within(self, max_range: float | None) -> int:
        """Range bins to decode for a reader of ranges up to ``max_range`` m
        (None: all): bilinear interpolation reads bins floor(u) and
        floor(u) + 1, and one more covers rounding in the reader's own
        (float32) range map."""
        if max_range is None:
            return self.n_bins
        return min(self.n_bins, max(0, math.floor((max_range - self.range_offset) / self.range_resolution)) + 3)


#: Navtech encoder ticks per revolution (Boreas, Oxford): azimuth = enc / 5600 * 2 pi
NAVTECH_ENCODER_SIZE = 5600
#: metadata columns in front of the power in Boreas/Oxford PNG rows
NAVTECH_META_COLUMNS = 11

#: Boreas switched radar firmware on 2021-09-21: finer range bins after it.
#: Checked in pyboreas 2.0.0 (utils/radar.py load_radar, data/metadata_splits.py):
#: resolution 0.0596 m, 0.04381 m strictly after this second (by file-name time),
#: encoder 5600, valid byte 255, near range below 2.5 m zeroed; data/calib.py:
#: range offset -0.31 m. The devkit reads any width, so the bin counts below
#: (3360 ~ 200 m, 6848 ~ 300 m) are not confirmed by it; a reader that meets
#: another width says so, naming the file and both sizes.
BOREAS_RESOLUTION_SWITCH_UNIX = 1632182400
#: Doppler: 0.049 s for the Navtech CIR304-H, as Burnett et al. measured it
#: ("Do we need to compensate for motion distortion and Doppler effects in
#: spinning radar navigation?", RA-L 2021) and as their open-source radar
#: odometry uses it on every Boreas sequence, before and after the switch
BOREAS_OLD = RadarGeometry(400, 3360, 0.0596, -0.31, 0.25, 0.2384, doppler_beta=0.049)
BOREAS_NEW = RadarGeometry(400, 6848, 0.04381, -0.31, 0.25, 0.2384, doppler_beta=0.049)
#: the devkit zeroes bins closer than this (metres)
BOREAS_MIN_RANGE = 2.5
BOREAS_IMU_HZ = 200.0

#: Doppler: the MulRan CIR204-H with the same 0.049 s, as the open-source
#: MulRan port of that radar odometry takes it
MULRAN = RadarGeometry(400, 3360, 0.0595238, 0.0, 0.25, 0.2384, doppler_beta=0.049)
MULRAN_IMU_HZ = 100.0

#: Doppler: no published figure for the CTS350-X, so none is undone (set
#: ``radar.doppler_beta`` for a sensor whose figure you know)
OXFORD = RadarGeometry(400, 3768, 0.0432, 0.0, 0.25, 0.2384)

#: the radar frame (x forward, y right, z down) seen from the body frame
#: (x forward, y left, z up): a half turn about x
R_BODY_RADAR = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))

#: Boreas' raw IMU frame from the Applanix frame (x right, y forward, z up):
#: a quarter turn about z, then a half turn about y (utiasASRL/vtr3's Boreas
#: loader, ``T_imu_applanix``); ``imu_raw.csv`` is in this frame
BOREAS_R_IMU_APPLANIX = ((0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0))

#: the calibration the Boreas writer stores (4x4, row-major): nominal mounting
#: with the rotations as exact signed permutations, so the IMU written through
#: them reads back bit for bit. Lidar frame = body frame (FLU); the lidar sits
#: 0.32 m above the Applanix origin and 0.18 m above the radar.
BOREAS_NOMINAL_T_APPLANIX_LIDAR = (
    (0.0, -1.0, 0.0, 0.0),
    (1.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.32),
    (0.0, 0.0, 0.0, 1.0),
)
BOREAS_NOMINAL_T_RADAR_LIDAR = (
    (1.0, 0.0, 0.0, 0.0),
    (0.0, -1.0, 0.0, 0.0),
    (0.0, 0.0, -1.0, -0.18),
    (0.0, 0.0, 0.0, 1.0),
)

#: MulRan: stamp marks the END of the sweep; azimuths evenly spaced over the turn
MULRAN_AZIMUTH_PERIOD_NS = 625_000  # 0.25 s / 400 azimuths
#: MulRan extrinsics from the base frame (x forward, y left, z up): (x, y, z) m, yaw deg
MULRAN_BASE_RADAR = (1.50, -0.04, 1.97, 0.9)
MULRAN_BASE_IMU = (-0.07, 0.0, 1.70, 0.0)
#: standard gravity (m/s^2) removed from MulRan's raw Xsens accelerometer
GRAVITY = 9.80665
